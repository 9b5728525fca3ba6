"""Sub-commands of the ``semgraph`` command-line tool.

Each module here defines ``register(subparsers)`` which adds one sub-command whose handler
(``args.func``) returns a process exit code. Imports of the library happen inside the handlers, on
purpose: the CLI registers every sub-command on each start, so a top-level import here is paid by every
command (``semgraph query`` on a small map takes 0.35 s wall in all, measured by
``benchmarks/cli_startup.py``; importing scikit-learn, scipy.stats or gtsam at start-up costs seconds).
"""
