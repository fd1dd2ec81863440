"""Export the shipped demonstration sets in other formats: ``gsd-bench demos export``.

::

    pip install 'gsd-bench[minari]'
    gsd-bench demos export --format minari                      # every domain -> ./minari-datasets
    gsd-bench demos export --domain pointmaze --out /data/minari

Each domain becomes one `Minari <https://minari.farama.org>`_ dataset (HDF5 storage) with the id
``gsd_bench/<domain>/demos-v0`` (namespace ``gsd_bench/<domain>``, name ``demos``, version 0),
written under ``--out`` (default ``minari-datasets`` in the current folder). Nothing is written to
``~/.minari`` unless you pass ``--out ~/.minari/datasets``. Load one by pointing Minari at the
folder::

    MINARI_DATASETS_PATH=minari-datasets python -c \\
        "import minari; print(minari.load_dataset('gsd_bench/pointmaze/demos-v0'))"

The shipped ``demos/<domain>/demos.npz`` files stay the canonical format; an export is a
bit-identical copy of their observations and actions. An existing dataset folder is never
overwritten (exit code 2: delete it or choose another ``--out``).

What is in a dataset:

* **Episodes**: the 25 demos in the ``.npz`` order (interval-major: 5 of I1, then I2, …), episode
  ``i`` is demo ``i``. ``observations`` (T+1, obs_dim) and ``actions`` (T, act_dim) are the
  float32 arrays as shipped. The demos store no rewards, so ``rewards`` are **zeros** (float64);
  ``terminations`` are all False and ``truncations`` True at the last step only (fixed-horizon
  episodes, as the Gymnasium envs report them).
* **Spaces**: ``observation_space`` is ``Box(-inf, inf, (obs_dim,), float32)`` and
  ``action_space`` is ``Box(action_low, action_high, float32)`` — the same spaces as the
  registered Gymnasium env (``gsd_bench.envs``). No environment was created to build the dataset,
  so the dataset has no ``env_spec``; the env id is in the dataset metadata (``gym_id``) and can
  be made with ``gymnasium.make("gsd_bench.envs:<gym_id>")``.
* **Per-episode metadata** (``dataset.storage.get_episode_metadata([i])``): ``demo_index``,
  ``omega_measured`` (the demo's factor ω as the protocol uses it), ``omega_target`` (the value
  the expert was commanded with), ``interval`` (0-based index of I1..I5), ``interval_name``
  (``"I1"``..``"I5"``), and ``split`` — ``{"interpolation": role, "extrapolation": role}`` with
  role ``"train"`` (the split trains on the demo's interval), ``"held_out"`` (a test interval of
  the split: these are the validation demos of ``DemoSet.split``) or ``"unused"`` (neither: I3
  under extrapolation).
* **Dataset metadata** (``dataset.storage.metadata``): ``gsd_bench_version``, ``domain``,
  ``gym_id``, ``factor_name``, ``factor_range``, ``intervals`` (the five [lo, hi] rows),
  ``splits`` (train / held-out interval indices per split), ``horizon``, ``return_range``,
  ``rewards_recorded`` (False), ``demo_seed``, ``source_file`` and ``source_sha256`` (the shipped
  ``.npz`` and its manifest checksum).
* **Reference scores**: ``ref_min_score`` / ``ref_max_score`` are the domain's ``return_range``,
  the raw task-return bounds ``DomainSpec.normalize_return`` normalises over
  ((R − lo) / (hi − lo); ``hi`` is what the oracle scores). So ``minari.get_normalized_score`` gives
  exactly gsd-bench's ``normalized_return``. They are not Minari's usual random-policy /
  expert-policy averages, and no rollouts are run to compute them.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import os
import shlex
import shutil
import warnings
from pathlib import Path
from typing import Iterator

import numpy as np

from gsd_bench.domains import domain_ids

FORMATS = ("minari",)
DEFAULT_OUT = "minari-datasets"
DATASET_VERSION = 0
INSTALL_HINT = "install it with pip install 'gsd-bench[minari]'"


class ExportError(ValueError):
    """Bad export input: an existing dataset folder, a missing optional dependency, …"""


def dataset_id(domain_id: str) -> str:
    """The Minari id of a domain's demos, e.g. ``gsd_bench/pointmaze/demos-v0``."""
    return f"gsd_bench/{domain_id}/demos-v{DATASET_VERSION}"


def _import_minari():
    try:
        import h5py  # noqa: F401  (minari's HDF5 storage; the ``hdf5`` extra)
        import minari
    except ImportError as exc:
        raise ExportError(f"exporting to Minari needs minari[hdf5] ({exc}); {INSTALL_HINT}") from exc
    return minari


@contextlib.contextmanager
def _minari_datasets_path(root: Path) -> Iterator[None]:
    """Point Minari (which reads ``MINARI_DATASETS_PATH`` on every call) at ``root``, then restore."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def _spec(domain_id: str):
    from gsd_bench.domains import get_domain

    try:
        return get_domain(domain_id)
    except ImportError as exc:
        raise ExportError(
            f"domain {domain_id!r} needs an optional simulator that is not installed ({exc}); "
            "install it (see the README's extras) or pick another --domain"
        ) from exc


def _episode_metadata(demos, i: int) -> dict:
    from gsd_bench.splits import SPLITS

    interval = int(demos.interval[i])
    meta = {
        "demo_index": i,
        "omega_measured": float(demos.omega_measured[i]),
        "omega_target": float(demos.omega_target[i]),
        "interval": interval,
        "interval_name": f"I{interval + 1}",
    }
    for split, (train, held_out) in SPLITS.items():
        # Flat "a/b" keys: Minari's HDF5 storage reads them back as {"split": {split: ...}}.
        role = "train" if interval in train else "held_out" if interval in held_out else "unused"
        meta[f"split/{split}"] = role
    return meta


def _export_one(minari, domain_id: str, root: Path) -> Path:
    from gymnasium.spaces import Box
    from minari.data_collector import EpisodeBuffer
    from minari.namespace import create_namespace, list_local_namespaces

    from gsd_bench import demos as demos_mod
    from gsd_bench.splits import SPLITS, intervals

    spec = _spec(domain_id)
    demos = demos_mod.load(domain_id)
    manifest = demos_mod.read_manifest(demos_mod.default_demos_dir())
    rel = demos_mod.demo_file(domain_id)
    ds_id = dataset_id(domain_id)

    obs_space = Box(-np.inf, np.inf, shape=(spec.obs_dim,), dtype=np.float32)
    act_space = Box(np.asarray(spec.action_low, dtype=np.float32),
                    np.asarray(spec.action_high, dtype=np.float32), dtype=np.float32)
    buffers = []
    for i in range(len(demos.obs)):
        obs, acts = demos.obs[i], demos.acts[i]
        T = len(acts)
        truncations = np.zeros(T, dtype=bool)
        truncations[-1] = True
        buffers.append(EpisodeBuffer(
            id=i, observations=obs, actions=acts, rewards=np.zeros(T, dtype=np.float64),
            terminations=np.zeros(T, dtype=bool), truncations=truncations,
        ))

    lo, hi = (float(x) for x in spec.return_range)
    description = (
        f"gsd-bench {domain_id} demonstrations: {len(buffers)} expert episodes of {spec.horizon} steps, "
        f"5 per factor interval of {spec.factor_name} over [{spec.factor_range[0]:g}, {spec.factor_range[1]:g}]. "
        "The demos record no rewards: the rewards stored here are zeros. "
        "Per-episode metadata gives each demo's factor (omega_measured), its interval and whether the "
        "interpolation / extrapolation splits train on it or hold it out. ref_min_score / ref_max_score "
        "are the raw-return bounds gsd-bench normalises over, not random/expert policy averages. "
        f"Canonical source: demos/{rel} of gsd-bench."
    )
    path = root / ds_id
    namespace = ds_id.rsplit("/", 1)[0]
    try:
        if namespace not in list_local_namespaces():
            create_namespace(namespace, description=f"gsd-bench datasets of the {domain_id} domain")
        with warnings.catch_warnings():
            # No env, eval env, author or permalink on purpose; Minari warns about each.
            warnings.filterwarnings("ignore", category=UserWarning, module=r"minari(\.|$)")
            dataset = minari.create_dataset_from_buffers(
                dataset_id=ds_id, buffer=buffers, env=None,
                observation_space=obs_space, action_space=act_space,
                algorithm_name=f"gsd-bench {domain_id} expert", description=description,
                data_format="hdf5", jpeg_encoding=False,  # lossless, whatever the space
            )
        storage = dataset.storage
        storage.update_episode_metadata([_episode_metadata(demos, i) for i in range(len(buffers))],
                                        episode_indices=range(len(buffers)))
        # create_dataset_from_buffers keeps reference scores only when it can make an eval env
        # (it would roll out a random policy there), so they are set here, without any env.
        storage.update_metadata({
            "ref_min_score": lo,
            "ref_max_score": hi,
            "gsd_bench_version": importlib.metadata.version("gsd-bench"),
            "domain": domain_id,
            "gym_id": spec.gym_id,
            "factor_name": spec.factor_name,
            "factor_range": [float(x) for x in spec.factor_range],
            "intervals": intervals(spec.factor_range).tolist(),
            "splits": {name: {"train": list(tr), "held_out": list(te)} for name, (tr, te) in SPLITS.items()},
            "horizon": int(spec.horizon),
            "return_range": [lo, hi],
            "rewards_recorded": False,
            "demo_seed": int(manifest["domains"].get(domain_id, {}).get("seed", demos_mod.DEMO_SEED)),
            "source_file": rel,
            "source_sha256": manifest["files"][rel]["sha256"],
        })
    except BaseException:
        shutil.rmtree(path, ignore_errors=True)  # no half-written dataset blocks the next try
        raise
    return path


def export_minari(domains: list[str] | None = None, out: Path | str = DEFAULT_OUT) -> dict[str, Path]:
    """Export each domain's shipped demos as a Minari dataset under ``out``.

    Returns {dataset id: dataset folder}. Raises ``ExportError`` (before writing anything) when a
    dataset folder already exists or minari is not installed.
    """
    minari = _import_minari()
    targets = list(domains) if domains else domain_ids()
    root = Path(out).expanduser().resolve()
    for d in targets:
        _spec(d)  # unknown domain / missing simulator: fail before writing anything
        path = root / dataset_id(d)
        if path.exists():
            raise ExportError(
                f"{path} already exists and is not overwritten; delete it or choose another --out"
            )
    written = {}
    root.mkdir(parents=True, exist_ok=True)
    with _minari_datasets_path(root):
        for d in targets:
            written[dataset_id(d)] = _export_one(minari, d, root)
    return written


def cmd_export(args: argparse.Namespace) -> int:
    out = Path(args.out)
    written = export_minari([args.domain] if args.domain else None, out)
    for ds_id, path in written.items():
        print(f"wrote {ds_id} to {path}")
    print(f"load with: MINARI_DATASETS_PATH={shlex.quote(str(out))} python -c "
          f"\"import minari; print(minari.load_dataset('{next(iter(written))}'))\"")
    return 0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("demos", help="the shipped demonstration sets (export to other formats)")
    sub = p.add_subparsers(dest="demos_command", metavar="{export}", required=True)
    s = sub.add_parser("export", help="export the shipped demos as Minari datasets",
                       description="Export the shipped demos as one Minari dataset per domain, "
                                   "id gsd_bench/<domain>/demos-v0; the .npz files stay canonical.",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example:\n  gsd-bench demos export --format minari --domain pointmaze --out minari-datasets")
    s.add_argument("--format", default="minari", choices=FORMATS, help="output format (default: minari)")
    s.add_argument("--domain", choices=domain_ids(), help="one domain (default: all)")
    s.add_argument("--out", default=DEFAULT_OUT,
                   help=f"datasets folder, used as MINARI_DATASETS_PATH (default: ./{DEFAULT_OUT})")
    s.set_defaults(func=cmd_export)
