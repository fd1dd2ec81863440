"""The FetchPickPlace MuJoCo model: gymnasium-robotics' pick-and-place MJCF, table widened in code.

The MJCF is read from the installed ``gymnasium-robotics`` package (``envs/assets/fetch/
pick_and_place.xml``, which includes ``robot.xml`` and ``shared.xml``); nothing is vendored.
``build_spec`` loads it into a ``mujoco.MjSpec`` and makes the authors' only physical change —
the table's half-size in y, 0.35 → 0.5 (half-size 0.25 × 0.5 × 0.2 at (1.3, 0.75, 0.2)) — and
hides the goal marker (``target0``, a visual-only site). ``load_model`` compiles it.

Why MjSpec and not ``model.geom_size[...] = ...``: the compiler derives collision data from a
geom's size — the bounding radius ``geom_rbound`` and box ``geom_aabb`` that the broad phase
uses to cull pairs — so an in-place edit leaves those at the narrow table's values and a block
out beyond y = 0.75 ± 0.35 + margin can fall through the widened part. Compiling from the spec
recomputes them (tests/test_fetchpickplace.py checks both the widened size and the bounds).

``reset_mocap_welds`` is the one model edit gymnasium-robotics makes at set-up (its
``mujoco_utils.reset_mocap_welds``): the weld's anchor and relative pose are zeroed, so the weld
pulls the gripper link's frame onto the mocap body's frame.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import mujoco
import numpy as np

if importlib.util.find_spec("gymnasium_robotics") is None:  # an optional domain: the registry skips it
    raise ImportError("FetchPickPlace needs gymnasium-robotics: pip install 'gsd-bench[fetch]'")

TABLE_BODY = "table0"
TABLE_HALF_SIZE = (0.25, 0.5, 0.2)
"""The authors' widened table (gymnasium-robotics: 0.25 × 0.35 × 0.2)."""
TARGET_SITE = "target0"


def asset_path() -> str:
    """The installed gymnasium-robotics ``pick_and_place.xml`` (raises ImportError without it)."""
    # find_spec locates the package without importing it (its import registers every
    # gymnasium-robotics env and prints deprecation notes).
    found = importlib.util.find_spec("gymnasium_robotics")
    if found is None or not found.submodule_search_locations:
        raise ImportError("FetchPickPlace needs gymnasium-robotics: pip install 'gsd-bench[fetch]'")
    root = Path(list(found.submodule_search_locations)[0])
    return str(root / "envs" / "assets" / "fetch" / "pick_and_place.xml")


def build_spec() -> mujoco.MjSpec:
    """gymnasium-robotics' pick-and-place spec with the table widened and the goal marker hidden."""
    spec = mujoco.MjSpec.from_file(asset_path())
    table = spec.body(TABLE_BODY)
    if table is None or len(table.geoms) != 1:
        raise RuntimeError(f"unexpected {TABLE_BODY!r} body in {asset_path()}")
    table.geoms[0].size = np.array(TABLE_HALF_SIZE, dtype=np.float64)
    target = spec.site(TARGET_SITE)
    if target is not None:
        target.rgba = np.array([1.0, 0.0, 0.0, 0.0])
    return spec


def reset_mocap_welds(model: mujoco.MjModel) -> None:
    """Zero every weld's anchor and relative position and set the quaternion's w to 1, as
    gymnasium-robotics does once at set-up (in place)."""
    for i in range(model.neq):
        if model.eq_type[i] == mujoco.mjtEq.mjEQ_WELD:
            model.eq_data[i, :7] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)


def load_model() -> mujoco.MjModel:
    """The compiled widened model, with the mocap welds reset (what the env steps)."""
    model = build_spec().compile()
    reset_mocap_welds(model)
    return model
