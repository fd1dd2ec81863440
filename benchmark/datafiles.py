"""The shipped data folder (``demos/`` in the repository, or ``$GSD_BENCH_DEMOS``) and its sha256
manifest: where a file lives, recording its checksum, and verifying it before use.

It sits below the domains and ``gsd_bench.demos``: a domain that ships a data file of its own (the
HalfCheetah expert) checks it here without importing the demo generator, which imports the domains.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from gsd_bench.io import atomic_write_json, sha256_file

MANIFEST = "manifest.json"


class DemoFileError(RuntimeError):
    """A demo file is missing, truncated or fails its checksum."""


def default_demos_dir() -> Path:
    env = os.environ.get("GSD_BENCH_DEMOS")
    if env:
        return Path(env)
    return Path(__file__).resolve().parent.parent / "demos"


def read_manifest(demos_dir: Path) -> dict:
    """The manifest (checksums and per-domain metadata), validated; ``DemoFileError`` if damaged."""
    path = Path(demos_dir) / MANIFEST
    if not path.exists():
        return {"files": {}, "domains": {}}
    try:
        manifest = json.loads(path.read_text())
        problem = _manifest_problem(manifest)
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        problem = f"not readable JSON: {exc}"
    if problem:
        raise DemoFileError(f"{path} is not a valid demo manifest ({problem}); restore it with "
                            f"`git checkout -- {path}`, or delete it and run `gsd-bench generate-demos`")
    return manifest


def _manifest_problem(manifest: object) -> str | None:
    if not isinstance(manifest, dict) or not isinstance(manifest.get("files"), dict) \
            or not isinstance(manifest.get("domains"), dict):
        return "expected an object with 'files' and 'domains' objects"
    for rel, entry in manifest["files"].items():
        if not (isinstance(entry, dict) and isinstance(entry.get("sha256"), str) and len(entry["sha256"]) == 64
                and isinstance(entry.get("bytes"), int) and not isinstance(entry["bytes"], bool)
                and entry["bytes"] >= 0):
            return f"entry {rel!r} needs a 64-character 'sha256' and a non-negative integer 'bytes'"
    for name, entry in manifest["domains"].items():
        if not isinstance(entry, dict):
            return f"domain entry {name!r} is not an object"
    return None


def register_file(demos_dir: Path, rel: str, domain_entry: tuple[str, dict] | None = None) -> None:
    """Record ``rel``'s checksum (and optionally a domain's metadata) in the manifest, atomically."""
    demos_dir = Path(demos_dir)
    manifest = read_manifest(demos_dir)
    path = demos_dir / rel
    manifest["files"][rel] = {"sha256": sha256_file(path), "bytes": path.stat().st_size}
    if domain_entry is not None:
        manifest["domains"][domain_entry[0]] = domain_entry[1]
    manifest["files"] = dict(sorted(manifest["files"].items()))
    manifest["domains"] = dict(sorted(manifest["domains"].items()))
    atomic_write_json(demos_dir / MANIFEST, manifest)


def _regenerate_hint(domain_id: str) -> str:
    return f"regenerate it with `gsd-bench generate-demos --domain {domain_id}`"


def verify_file(demos_dir: Path, rel: str, domain_id: str) -> Path:
    """Check that ``rel`` exists and matches its manifest checksum; raise ``DemoFileError``."""
    demos_dir = Path(demos_dir)
    path = demos_dir / rel
    expected = read_manifest(demos_dir)["files"].get(rel)
    if not path.exists():
        raise DemoFileError(f"demo file {path} is missing; {_regenerate_hint(domain_id)}")
    if expected is None:
        raise DemoFileError(f"demo file {path} is not in {demos_dir / MANIFEST}; {_regenerate_hint(domain_id)}")
    size = path.stat().st_size
    if size != expected["bytes"]:
        raise DemoFileError(
            f"demo file {path} is truncated or altered ({size} bytes, manifest says "
            f"{expected['bytes']}); {_regenerate_hint(domain_id)}"
        )
    if sha256_file(path) != expected["sha256"]:
        raise DemoFileError(f"demo file {path} fails its sha256 checksum; {_regenerate_hint(domain_id)}")
    return path
