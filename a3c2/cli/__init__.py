"""The command line: the one place that wires the packages together.

The click commands are in ``a3c2.cli.commands``; the runners they call (``local_training``,
``process_training``) are modules of their own, which tests, benchmarks and ``a3c2.api`` import
without loading click, Zenoh or the deploy package. ``main`` is therefore looked up lazily.
"""


def __getattr__(name):
    if name == "main":
        from a3c2.cli.commands import main

        return main
    raise AttributeError(f"module 'a3c2.cli' has no attribute {name!r}")
