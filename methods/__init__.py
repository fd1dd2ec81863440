"""Built-in methods. Each is a plug-in registered through the ``gsd_bench.methods`` entry-point
group in ``pyproject.toml``, exactly as a third-party method would be."""
