"""Pinned numerics: the same seed gives the same bits on any x86-64 CPU with AVX2.

A float result depends on which kernel computed it. torch picks its ATen kernels by CPU capability
(AVX-512 or AVX2), MKL picks its BLAS code path by CPU model and vendor, NumPy dispatches its own
loops, and a thread count changes a reduction's order. Each choice is read from the environment
when the library loads, so ``apply()`` runs first thing when ``gsd_bench`` is imported and fixes
all of them (``PINNED``) unless ``GSD_BENCH_NUMERICS=native``:

- ATen: ``ATEN_CPU_CAPABILITY=avx2``; oneDNN capped at AVX2 too.
- MKL: ``MKL_CBWR=COMPATIBLE``. The AVX2 branch is Intel's only: on a non-Intel CPU MKL runs its
  AUTO branch instead (Intel's oneMKL guide, *Getting Started with Conditional Numerical
  Reproducibility*; ``mkl_serv_cbwr_get`` reads AUTO under ``MKL_CBWR=AVX2`` on an AMD EPYC here).
  COMPATIBLE (SSE2 without the vendor-specific ``rcpps``/``rsqrtps``) is the branch that is the
  same on every vendor's CPU.
- NumPy: the AVX-512 groups switched off (``NPY_DISABLE_CPU_FEATURES``), so it dispatches to AVX2;
  its bundled OpenBLAS (matrix products, ``linalg``: the table-tennis expert's inverse kinematics)
  held at its Haswell kernels (``OPENBLAS_CORETYPE``), which every AVX2 CPU runs.
- threads: one for torch, MKL and OpenMP. A simulator's own thread pool (``GSD_BENCH_SIM_THREADS``)
  is not pinned: each environment copy steps on its own, so its thread count changes no number.

``provenance()`` says what was *in effect* — read back from torch and MKL, not from the request.
A record claims ``mode: pinned`` only when every part held; else ``unpinned`` with the reasons
(e.g. torch was imported before ``gsd_bench``, so its kernels were already chosen). Child
processes (sweep workers, a local Ray instance) inherit the pin through the environment;
``child_env()`` is what a remote Ray worker is given.

This module imports only the standard library at load: it must run before NumPy or torch load.
"""

from __future__ import annotations

import ctypes
import os
import re
import sys
from typing import Any

MODE_ENV = "GSD_BENCH_NUMERICS"
MODES = ("pinned", "native")

THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
PINNED = {
    "ATEN_CPU_CAPABILITY": "avx2",
    "MKL_CBWR": "COMPATIBLE",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
    # NumPy 2.x groups (X86_V4 = AVX-512 SKX) and the older single names, so either NumPy caps at AVX2
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR AVX512F AVX512CD AVX512_KNL AVX512_KNM "
                                "AVX512_SKX AVX512_CLX AVX512_CNL",
    # NumPy's and SciPy's bundled OpenBLAS picks kernels per CPU model (SkylakeX on AVX-512, Haswell
    # on AVX2 machines, AMD's included); Haswell's run on every AVX2 CPU
    "OPENBLAS_CORETYPE": "Haswell",
    **{var: "1" for var in THREAD_VARS},
}
"""The environment of a pinned run, set before torch and NumPy load."""

_CBWR_NAMES = {0: "OFF", 1: "BRANCH_OFF", 2: "AUTO", 3: "COMPATIBLE", 4: "SSE2", 6: "SSSE3", 7: "SSE4_1",
               8: "SSE4_2", 9: "AVX", 10: "AVX2", 11: "AVX512_MIC", 12: "AVX512", 13: "AVX512_MIC_E1",
               14: "AVX512_E1"}
"""MKL's ``MKL_CBWR_*`` branch codes (``mkl_cbwr.h``)."""

_state: dict[str, Any] = {"requested": None, "loaded_first": [], "original": {}}


class NumericsError(ValueError):
    """An unknown numerics mode."""


def check_mode(mode: str) -> str:
    if mode not in MODES:
        raise NumericsError(f"unknown numerics mode {mode!r}; choose one of {', '.join(MODES)} "
                            f"(e.g. --numerics native, or {MODE_ENV}=native)")
    return mode


def apply() -> str:
    """Fix this process's numerics per ``GSD_BENCH_NUMERICS`` (default ``pinned``), once; returns
    the requested mode. Libraries already loaded keep the kernels they chose (``provenance``
    says so)."""
    if _state["requested"] is not None:
        return _state["requested"]
    mode = os.environ.get(MODE_ENV, "pinned") or "pinned"
    if mode not in MODES:  # a bad value must not silently run another mode; the CLI reports it
        print(f"gsd-bench: warning: {MODE_ENV}={mode!r} is not one of {', '.join(MODES)}; running pinned",
              file=sys.stderr)
        mode = "pinned"
    os.environ[MODE_ENV] = mode  # child processes follow the parent
    _state["requested"] = mode
    if mode == "pinned":
        _state["loaded_first"] = [m for m in ("torch", "numpy") if m in sys.modules]
        _state["original"] = {var: os.environ.get(var) for var in PINNED}
        os.environ.update(PINNED)
    return mode


def environment_for(mode: str) -> dict[str, str]:
    """This process's environment as a new process in ``mode`` should get it: the caller's own
    values of the pinned variables come back for ``native``."""
    env = dict(os.environ)
    if check_mode(mode) == "native":
        for var, value in _state["original"].items():
            if value is None:
                env.pop(var, None)
            else:
                env[var] = value
    env[MODE_ENV] = mode
    return env


def add_argument(parser) -> None:
    """``--numerics pinned|native`` on a subcommand that runs jobs (the CLI acts on it before
    anything loads: ``gsd_bench.cli.main``)."""
    parser.add_argument("--numerics", choices=MODES, default=None,
                        help="pinned (default): the same bits on any x86-64 CPU with AVX2; native: this "
                             "CPU's own kernels and threads, faster where it has AVX-512, recorded as such "
                             f"(or set {MODE_ENV})")


def requested() -> str:
    return apply()


def child_env() -> dict[str, str]:
    """The environment variables a process started elsewhere (a remote Ray worker) needs to run
    in this process's mode."""
    mode = requested()
    return {MODE_ENV: mode, **(PINNED if mode == "pinned" else {})}


def enforce() -> None:
    """Before a run's work: in pinned mode, one torch thread (a plug-in or a caller may have
    changed it since torch loaded)."""
    if requested() == "pinned":
        import torch

        torch.set_num_threads(1)


def sim_threads(threads: int) -> dict[str, str]:
    """The thread variables for a job given ``threads`` CPUs: all of them for the simulator; the
    learner's libraries keep one in pinned mode."""
    learner = "1" if requested() == "pinned" else str(threads)
    return {**{var: learner for var in THREAD_VARS}, "GSD_BENCH_SIM_THREADS": str(threads)}


def _mkl() -> dict[str, str]:
    """The BLAS torch uses, and for MKL its version and the code branch actually in effect."""
    import torch

    found = re.search(r"BLAS_INFO=(\w+)", torch.__config__.show())
    blas = found.group(1) if found else "unknown"
    out = {"blas": blas}
    if blas != "mkl":
        return out
    try:
        lib = ctypes.CDLL(os.path.join(os.path.dirname(torch.__file__), "lib", "libtorch_cpu.so"))
        get = lib.mkl_serv_cbwr_get
        get.restype, get.argtypes = ctypes.c_int, [ctypes.c_int]
        code = get(-1)  # MKL_CBWR_ALL: the branch and the STRICT flag
        out["mkl_cbwr"] = _CBWR_NAMES.get(code & 0xFFFF, str(code & 0xFFFF)) + (",STRICT" if code & 0x10000 else "")
        buf = ctypes.create_string_buffer(256)
        lib.MKL_Get_Version_String(buf, len(buf))
        out["mkl_version"] = buf.value.decode(errors="replace")
    except (OSError, AttributeError):  # another build of torch: the branch cannot be read back
        out["mkl_cbwr"] = "unreadable"
    return out


def _numpy_blas_core() -> str:
    """The kernels NumPy's bundled OpenBLAS chose (``Haswell``, ``SkylakeX``, …), or ``unknown``."""
    import glob

    import numpy

    for path in glob.glob(os.path.join(os.path.dirname(numpy.__file__), os.pardir, "numpy.libs", "*openblas*")):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename", "openblas_get_corename"):
            fn = getattr(lib, name, None)
            if fn is not None:
                fn.restype = ctypes.c_char_p
                return fn().decode(errors="replace")
    return "unknown"


def _numpy_dispatch() -> str:
    """The widest NumPy dispatch group enabled here (``X86_V4`` = AVX-512, ``X86_V3`` = AVX2)."""
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:  # NumPy 1.x
        from numpy.core._multiarray_umath import __cpu_features__ as features
    for group, names in (("X86_V4", ("X86_V4", "AVX512_SKX", "AVX512F")), ("X86_V3", ("X86_V3", "AVX2"))):
        if any(features.get(n) for n in names):
            return group
    return "baseline"


def provenance() -> dict[str, Any]:
    """What this process's numerics are, read back from the libraries: the record's ``numerics``."""
    import torch

    mode = requested()
    info: dict[str, Any] = {
        "requested": mode,
        "torch_capability": str(torch.backends.cpu.get_cpu_capability()),
        "torch_threads": torch.get_num_threads(),
        **_mkl(),
        "numpy_dispatch": _numpy_dispatch(),
        "numpy_blas_core": _numpy_blas_core(),
        "env": {var: os.environ.get(var) for var in PINNED},
    }
    if mode == "native":
        return {"mode": "native", **info}
    reasons = [f"{m} was imported before gsd_bench, so its kernels were chosen unpinned"
               for m in _state["loaded_first"]]
    if info["torch_capability"] != "AVX2":
        reasons.append(f"torch's kernels are {info['torch_capability']}, not AVX2 (this CPU has no AVX2?)")
    if info["torch_threads"] != 1:
        reasons.append(f"torch ran {info['torch_threads']} threads, not 1")
    if info["blas"] != "mkl":
        reasons.append(f"torch's BLAS is {info['blas']}, whose kernels follow the CPU")
    elif info.get("mkl_cbwr") not in ("COMPATIBLE", "COMPATIBLE,STRICT", "unreadable"):
        reasons.append(f"MKL ran its {info.get('mkl_cbwr')} branch, not COMPATIBLE")
    if info["numpy_dispatch"] == "X86_V4":
        reasons.append("NumPy dispatched AVX-512 loops")
    if info["numpy_blas_core"] not in ("Haswell", "unknown"):
        reasons.append(f"NumPy's OpenBLAS ran its {info['numpy_blas_core']} kernels, not Haswell")
    return {"mode": "unpinned" if reasons else "pinned", **({"reasons": reasons} if reasons else {}), **info}
