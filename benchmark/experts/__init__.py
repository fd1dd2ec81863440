"""Learned experts and their trainers (lazy ``module:attr`` strings, so SB3 imports only on use).

``TRAINERS[domain]`` is ``train(out_dir: Path, *, total_steps: int, seed: int, resume: bool) -> Path``
(what ``gsd-bench train-expert --domain <domain>`` calls); it returns the exported expert file.
Scripted experts live in their domain modules and need no entry here.
"""

from __future__ import annotations

TRAINERS: dict[str, str] = {
    "halfcheetah": "gsd_bench.experts.halfcheetah:train",
}
