"""Trainers of learned experts (lazy ``module:attr`` strings, so SB3 imports only on use).

``TRAINERS[domain]`` is ``train(out_dir: Path, *, total_steps: int, seed: int, resume: bool) -> Path``
(what ``gsd-bench train-expert --domain <domain>`` calls); it returns the exported expert file.
Every expert, learned or scripted, lives in its domain's package; a scripted one needs no entry here.
"""

from __future__ import annotations

TRAINERS: dict[str, str] = {
    "halfcheetah": "gsd_bench.domains.halfcheetah.expert:train",
}
