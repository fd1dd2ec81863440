"""gsd-bench: an evaluation-first benchmark for factor-generalising imitation learning.

The ``benchmark/`` folder of the repository is the import package ``gsd_bench`` and ``methods/``
is ``gsd_bench.methods`` (setuptools ``package-dir``), so that no generic top-level name is taken.
"""

__version__ = "0.1.0"
