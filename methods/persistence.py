"""A trained model's files and a run's resumable training state — written once for every method.

A checkpoint folder holds ``model.safetensors`` (tensors only: no pickle can run code on load),
``config.json`` (the effective config, read back through the method's typed config) and whatever
small JSON side files a method keeps (the online methods' diagnostics). A resumable training state
(``train_state.pt``) is a ``torch.save`` of plain state dicts and strings, read back with
``weights_only=True`` (README "Files").
"""

from __future__ import annotations

import io
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import nn

from gsd_bench.api import ResumeError, atomic_write_bytes, atomic_write_json

MODEL_FILE = "model.safetensors"
CONFIG_FILE = "config.json"
TRAIN_STATE = "train_state.pt"


def write_model(directory: Path, tensors: Mapping[str, torch.Tensor], config: dict,
                side_files: Mapping[str, Any] | None = None) -> None:
    """``tensors`` as safetensors, ``config`` as JSON, and each ``side_files`` name → JSON value."""
    from safetensors.torch import save

    directory = Path(directory)
    atomic_write_bytes(directory / MODEL_FILE, save({k: v.detach().contiguous() for k, v in tensors.items()}))
    atomic_write_json(directory / CONFIG_FILE, config)
    for name, value in (side_files or {}).items():
        atomic_write_json(directory / name, value)


def read_model(directory: Path) -> tuple[dict, dict[str, torch.Tensor]]:
    """(config, tensors) of a folder written by :func:`write_model`."""
    from safetensors.torch import load

    directory = Path(directory)
    config = json.loads((directory / CONFIG_FILE).read_text())
    if not isinstance(config, dict):
        raise ValueError(f"{directory / CONFIG_FILE}: expected a JSON object")
    return config, load((directory / MODEL_FILE).read_bytes())


def net_tensors(nets: Mapping[str, nn.Module]) -> dict[str, torch.Tensor]:
    """Every network's state as ``<name>.<key>`` tensors (copies, safe to keep)."""
    return {f"{name}.{k}": v.detach().clone() for name, net in nets.items() for k, v in net.state_dict().items()}


def load_net_tensors(nets: Mapping[str, nn.Module], tensors: Mapping[str, torch.Tensor]) -> None:
    """The inverse of :func:`net_tensors`, into already-built networks."""
    for name, net in nets.items():
        prefix = f"{name}."
        net.load_state_dict({k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)})


def write_train_state(path: Path, *, iteration: int, config: dict, nets: Mapping[str, nn.Module],
                      opts: Mapping[str, torch.optim.Optimizer], gen: torch.Generator, trace: Any) -> None:
    """Everything a run needs to continue after iteration ``iteration`` exactly as if never stopped."""
    state = {
        "iteration": iteration,
        "config": json.dumps(config, sort_keys=True),
        "nets": {k: v.state_dict() for k, v in nets.items()},
        "opts": {k: v.state_dict() for k, v in opts.items()},
        "generator": gen.get_state(),
        "trace": json.dumps(trace),
    }
    buf = io.BytesIO()
    torch.save(state, buf)
    atomic_write_bytes(Path(path), buf.getvalue())


def saved_iteration(path: Path) -> int | None:
    """The iteration the training state at ``path`` was saved after (None: no readable state) —
    read to plan a sweep, not to resume (``read_train_state`` checks the config and loads)."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        return int(torch.load(path, weights_only=True)["iteration"])
    except Exception:  # unreadable: resuming it will say so
        return None


def same_config(saved: Any, config: Mapping[str, Any], legacy: Mapping[str, Any] | None = None) -> bool:
    """Whether a state saved with ``saved`` (a config dict, or its JSON) was written by ``config``:
    equal, or equal once each key added since — absent from ``saved`` — is read at its
    ``legacy_config`` value (the setting every earlier run had). Adding an option leaves saved
    states resumable; changing a default does not."""
    mine = json.dumps(config, sort_keys=True, default=str)
    if isinstance(saved, str):
        if saved == mine:
            return True
        try:
            saved = json.loads(saved)
        except ValueError:
            return False
    if not isinstance(saved, dict):
        return False
    added = {k: v for k, v in (legacy or {}).items() if k in config and k not in saved}
    return json.dumps({**added, **saved}, sort_keys=True, default=str) == mine


def read_train_state(path: Path, *, config: dict, nets: Mapping[str, nn.Module],
                     opts: Mapping[str, torch.optim.Optimizer], gen: torch.Generator,
                     legacy: Mapping[str, Any] | None = None) -> tuple[int, Any] | None:
    """Load the state at ``path`` into ``nets``, ``opts`` and ``gen``; returns (iteration to continue
    from, the saved trace or None), or None when there is no state. A state written with another
    config, or one that cannot be read or does not fit, is a ``ResumeError`` saying what to do."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        state = torch.load(path, weights_only=True)
        saved_config = state["config"]
    except Exception as exc:  # truncated, not a torch file, or not ours
        raise ResumeError(f"{path} cannot be resumed: it is not a readable training state "
                          f"({type(exc).__name__}: {exc}); remove it to start from scratch") from exc
    if not same_config(saved_config, config, legacy):
        raise ResumeError(f"{path} was written with a different config; remove it or run with the same options")
    try:
        for k, net in nets.items():
            net.load_state_dict(state["nets"][k])
        for k, opt in opts.items():
            opt.load_state_dict(state["opts"][k])
        gen.set_state(state["generator"])
        trace = json.loads(state["trace"]) if "trace" in state else None
        return int(state["iteration"]), trace
    except Exception as exc:  # the right config but damaged contents (shapes, keys, types)
        raise ResumeError(f"{path} cannot be resumed: its contents do not fit this method "
                          f"({type(exc).__name__}: {exc}); remove it to start from scratch") from exc
