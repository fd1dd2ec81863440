"""``gsd-bench plot``: the paper's figures from run records and checkpoints (matplotlib, Agg, PNG).

- ``plot recovery``  recovery error vs K with standard-error bands, one panel per
  (domain, split) × (average, worst) — paper Fig. 4 (the paper's numbers dashed where it has them);
- ``plot tradeoff``  recovery error at one K vs normalised return, with error bars — Fig. 5;
- ``plot latent``    a latent method's latent space coloured by the factor each latent produces,
  white where the task fails — Fig. 6 / Fig. 2 top; beside it ``<stem>.coverage.json``: the
  share of the map's cells (plain, and weighted by the prior) that succeed in each factor interval;
- ``plot pointmaze`` Fig. 2 for any latent method: the latent map on top, ~50 rolled-out paths
  coloured by their latent (hue = angle, saturation = radius) with the demos, start and goal below.

Figures of records use only what is in the records; latent figures load a checkpoint folder
(``…/seed<N>.ckpt``) and roll its behaviours out with the protocol's evaluator.

The rooms, each doing one job (records and checkpoints → figures → CLI; none imports
``gsd_bench.leaderboard``, which draws its figures through this package):

====================  ==========================================================================
``style``             matplotlib on Agg; a figure saved as PNG atomically
``names``             a checkpoint figure's file stem, made and parsed back
``from_records``      ``plot_recovery``, ``plot_tradeoff`` (Fig. 4, 5, 12) from run records
``from_checkpoints``  ``latent_grid``, ``latent_coverage``, ``plot_latent``, ``plot_pointmaze`` (Fig. 6, 2)
``cli``               ``add_parser`` and the ``cmd_*`` of each subcommand
====================  ==========================================================================
"""

from __future__ import annotations

from gsd_bench.plots.cli import (FIG12_METHODS, add_parser, cmd_latent, cmd_offline, cmd_pointmaze, cmd_recovery,
                                 cmd_tradeoff)
from gsd_bench.plots.from_checkpoints import (COLOR_RADIUS, LatentCoverage, latent_colors, latent_coverage, latent_grid,
                                              plot_latent, plot_pointmaze)
from gsd_bench.plots.from_records import (LOG_AXIS_RATIO, REFERENCE_GREYS, plot_metrics, plot_recovery,
                                          plot_tradeoff)
# re-exported: the tests check the curves' order and style and the log-axis rule through these
from gsd_bench.plots.from_records import _colors, _methods, _needs_log_axis, _reference_ranks  # noqa: F401
from gsd_bench.plots.names import CHECKPOINT_FIGURES, checkpoint_figure_stem, parse_checkpoint_figure
from gsd_bench.records import as_records  # re-exported: callers validate record dicts through plots
from gsd_bench.runner import load_checkpoint  # re-exported: callers load the model a latent figure draws

__all__ = [
    "CHECKPOINT_FIGURES", "COLOR_RADIUS", "FIG12_METHODS", "LatentCoverage", "LOG_AXIS_RATIO",
    "REFERENCE_GREYS", "add_parser", "as_records", "checkpoint_figure_stem", "cmd_latent", "cmd_offline",
    "cmd_pointmaze", "cmd_recovery", "cmd_tradeoff", "latent_colors", "latent_coverage", "latent_grid",
    "load_checkpoint", "parse_checkpoint_figure", "plot_latent", "plot_metrics", "plot_pointmaze",
    "plot_recovery", "plot_tradeoff",
]
