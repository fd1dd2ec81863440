"""Where a record came from: the CPU kind, the package versions and the source commit — what
``gsd-bench verify`` compares when a record does not reproduce."""

from __future__ import annotations

import functools
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any


@functools.cache  # read once per process; callers copy it
def cpu_kind() -> dict[str, str]:
    """The CPU's vendor, model, widest vector instruction set (``isa``: AVX512, AVX2) and the one
    torch's kernels use here (AVX2 under pinned numerics): a record says which CPU it came from,
    so a difference can be traced to its machine."""
    import torch

    info = {"vendor": "", "model": platform.processor() or platform.machine(), "isa": "",
            "torch_capability": str(torch.backends.cpu.get_cpu_capability())}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                key = key.strip()
                if key == "vendor_id" and not info["vendor"]:
                    info["vendor"] = value.strip()
                elif key == "model name" and info["model"] == (platform.processor() or platform.machine()):
                    info["model"] = value.strip()
                elif key == "flags":
                    flags = set(value.split())
                    info["isa"] = "AVX512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "baseline"
                    break
    except OSError:  # not Linux: the platform's own description stays
        pass
    return info


def cpu_label(cpu: Any) -> str:
    """A CPU kind as records name it: model and widest vector ISA (``AMD EPYC (AVX512)``); the
    model name alone does not tell two EPYC generations apart. Records made before ``isa`` was
    kept name it by torch's kernel capability, which was the CPU's own then."""
    if not isinstance(cpu, dict):
        return "unrecorded"
    return f"{cpu.get('model') or '?'} ({cpu.get('isa') or cpu.get('torch_capability') or '?'})"


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for pkg in ("gsd-bench", "numpy", "torch", "gymnasium", "scipy", "mujoco", "highway-env",
                "gymnasium-robotics", "stable-baselines3", "ray", "pybullet"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    return out


SOURCE_PATHS = ("benchmark", "methods", "demos", "pyproject.toml")
"""What determines a run's numbers: uncommitted changes here mark a record's commit ``-dirty``
(records and leaderboards being written — e.g. by the sweep producing this record — do not)."""


def git_commit() -> str | None:
    repo = Path(__file__).resolve().parent.parent
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True, timeout=5)
        if sha.returncode != 0:
            return None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", *SOURCE_PATHS],
                               cwd=repo, capture_output=True, text=True, timeout=5).stdout.strip()
        return sha.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None
