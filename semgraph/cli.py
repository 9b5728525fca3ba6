"""The ``semgraph`` command-line tool (console script entry point :func:`main`)."""

from __future__ import annotations

import argparse
import importlib
import sys

#: Modules under :mod:`semgraph.commands` that each register one sub-command.
COMMAND_MODULES: list[str] = [
    "demo",
    "infer",
    "query",
    "explain",
    "learn_ontology",
    "segment",
    "slam",
    "goto",
    "run",
    "evaluate",
    "data",
]


class CLIError(Exception):
    """An error the CLI reports as one clear line on stderr with exit code 2."""


def output_next_to(path, tag: str, suffix: str | None = None):
    """Default output file of a command: ``<input stem>_<tag><suffix>`` in the input's folder (a ``.gz``
    suffix of the input is dropped first; ``suffix`` defaults to the input's)."""
    from pathlib import Path

    p = Path(path)
    name = p.name[:-3] if p.name.endswith(".gz") else p.name
    stem, dot, ext = name.rpartition(".")
    if not dot:
        stem, ext = name, ""
    return p.with_name(f"{stem}_{tag}{suffix if suffix is not None else ('.' + ext if ext else '')}")


def fresh_folder(prefix: str):
    """A new folder ``<prefix>-YYYYmmdd-HHMMSS`` (``-2``, ``-3``, ... when taken) in the current directory."""
    import time
    from pathlib import Path

    base = f"{prefix}-{time.strftime('%Y%m%d-%H%M%S')}"
    path, i = Path(base), 1
    while path.exists():
        i += 1
        path = Path(f"{base}-{i}")
    return path


def build_parser() -> argparse.ArgumentParser:
    from semgraph import __version__

    parser = argparse.ArgumentParser(
        prog="semgraph",
        description="Semantic maps for indoor robots: inference engine, mapping pipeline and evaluation.",
    )
    parser.add_argument("--version", action="version", version=f"semgraph {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help="on an error, show the full Python traceback instead of a one-line message")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        module = importlib.import_module(f"semgraph.commands.{name}")
        module.register(sub)
    return parser


def _one_line(exc: BaseException) -> str:
    """``exc`` as one line: its message (first line), prefixed by the type unless it is a semgraph error
    whose message already says what and where (``FormatError``, ``OntologyError``, ...)."""
    text = str(exc).strip()
    if isinstance(exc, KeyError) and len(exc.args) == 1 and text == repr(exc.args[0]):
        text = f"missing key {exc.args[0]!r}"
    first = text.splitlines()[0] if text else ""
    if isinstance(exc, MemoryError):
        return "out of memory" + (f" ({first})" if first else "") + " -- the input is too large"
    if isinstance(exc, RecursionError):
        return "input nested too deeply (recursion limit reached)"
    own = type(exc).__module__.startswith("semgraph") or isinstance(exc, (CLIError, OSError))
    if own and first:
        return first
    mod = type(exc).__module__
    kind = type(exc).__name__ if mod == "builtins" else f"{mod}.{type(exc).__name__}"
    return f"{kind}: {first}" if first else kind


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"semgraph {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - every library error becomes one clear line (--debug: traceback)
        if args.debug:
            raise
        # FormatError, OntologyError, ... carry file/line context in their message.
        print(f"semgraph {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        if not isinstance(exc, (CLIError, OSError, ValueError)):
            print(f"(an unexpected error: run 'semgraph --debug {args.command} ...' for the traceback)", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
