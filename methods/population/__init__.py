"""Population training: P members of one online method (seeds, numeric options) as one batched
computation (docs/population.md).

- ``ensemble``: networks with a leading member axis, made from single-run networks;
- ``optim``: one Adam over stacked tensors, per-member gradient clipping, per-member streams;
- ``envs``: P × n environment copies as one batched environment;
- ``objectives``: the losses and update steps over member-batched tensors;
- ``rollout``: the member-axis rollout buffer, batch and rollout collection;
- ``loop``: ``PopulationOnline``, Algorithm 2 for a population;
- ``methods``: the per-method hooks (IG, IG+Con, IG+ConDist, GSD, IG+Lipz, IG+ConDist+Lipz) and
  ``population_class``.
"""

from gsd_bench.methods.population.loop import PER_MEMBER, PopulationError, PopulationOnline, check_compatible
from gsd_bench.methods.population.methods import POPULATION_CLASSES, population_class, supports

__all__ = ["PER_MEMBER", "POPULATION_CLASSES", "PopulationError", "PopulationOnline", "check_compatible",
           "population_class", "supports"]
