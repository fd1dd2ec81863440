"""Gymnasium registration of every domain's id, from data only (no simulator is imported).

Importing ``gsd_bench`` registers the ids, Gymnasium 1.x's convention for third-party packages::

    import gymnasium, gsd_bench
    gymnasium.register_envs(gsd_bench)          # a no-op that keeps linters from dropping the import
    env = gymnasium.make("gsd_bench/PointMaze-v0")

and the ``"module:env_id"`` form works too (``gymnasium.make("gsd_bench.envs:gsd_bench/PointMaze-v0")``).
Entry points are strings; a domain's simulator is imported when its env is first made.
"""

from __future__ import annotations


def register_envs() -> list[str]:
    """Register every domain with Gymnasium (idempotent); returns the registered ids."""
    import gymnasium as gym

    from gsd_bench.domains import GYM_IDS

    for domain, (gym_id, horizon) in GYM_IDS.items():
        if gym_id not in gym.registry:
            gym.register(id=gym_id, entry_point="gsd_bench.envs:DomainEnv",
                         vector_entry_point="gsd_bench.envs:DomainVectorEnv",
                         max_episode_steps=horizon, kwargs={"domain": domain})
    return [gym_id for gym_id, _ in GYM_IDS.values()]
