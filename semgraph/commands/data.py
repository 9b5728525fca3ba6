"""``semgraph data fetch|list``: get the public data sets the tests, benchmarks and evaluation read.

``fetch`` downloads every file of the shipped manifest (``semgraph/data/datasets_manifest.json``: public
repository, commit, path, size and sha256 per file) from its public source, verifies it, resumes partial
downloads and lays the files out as ``SEMGRAPH_DATA`` expects (:mod:`semgraph.datasets.fetch`).
"""

from __future__ import annotations

import os


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "data",
        help="download (fetch) or list the public data sets used by tests, benchmarks and evaluation",
        description="Manage the data folder (SEMGRAPH_DATA): 'fetch' downloads the public data sets from their "
        "sources (GitHub repositories at fixed commits), verifies sha256 checksums and resumes partial downloads; "
        "'list' shows the data sets and what is present.",
    )
    sub = p.add_subparsers(dest="data_command", metavar="ACTION")
    f = sub.add_parser("fetch", help="download and verify data sets")
    f.add_argument("--only", nargs="+", metavar="NAME", help="only these data sets (see 'semgraph data list')")
    f.add_argument("--dest", help="data folder (default: $SEMGRAPH_DATA, else ~/.local/share/semgraph/data)")
    f.add_argument("--mirror", help="base URL of a mirror laid out as BASE/OWNER/REPO/COMMIT/PATH "
                   "(default: https://raw.githubusercontent.com; file:// works)")
    f.add_argument("--quiet", action="store_true", help="no progress bar")
    f.set_defaults(func=run_fetch)
    ls = sub.add_parser("list", help="list the data sets, their sources and what is present")
    ls.add_argument("--dest", help="data folder to check (default: as for fetch)")
    ls.set_defaults(func=run_list)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _dest(args):
    from pathlib import Path

    from semgraph.config import DATA_ENV, default_fetch_dir

    if args.dest:
        return Path(args.dest).expanduser()
    env = os.environ.get(DATA_ENV)
    return Path(env).expanduser() if env else default_fetch_dir()


def run_fetch(args) -> int:
    from semgraph.config import DATA_ENV, data_root
    from semgraph.datasets.fetch import DEFAULT_BASE_URL, fetch

    dest = _dest(args)
    rep = fetch(dest, args.only, base_url=args.mirror or DEFAULT_BASE_URL, progress=not args.quiet)
    for w in rep.warnings:
        print(f"warning: {w}")
    print(f"{len(rep.downloaded)} files downloaded ({rep.bytes / 1e6:.1f} MB, {len(rep.resumed)} resumed), "
          f"{len(rep.present)} already present and verified, in {rep.dest}")
    root = data_root()
    if root is None or root.resolve() != rep.dest.resolve():
        print(f"to use it: export {DATA_ENV}={rep.dest.resolve()}")
    return 0


def run_list(args) -> int:
    from semgraph.config import data_root
    from semgraph.datasets.fetch import load_manifest

    dest = _dest(args) if args.dest or data_root() is None else data_root()
    man = load_manifest()
    print(f"data folder: {dest}")
    print(f"{'data set':12s} {'files':>5s} {'MB':>6s} {'present':>7s}  source (repository@commit)")
    for name, d in man["datasets"].items():
        files = d["files"]
        present = sum(1 for e in files if (dest / e["path"]).is_file() and (dest / e["path"]).stat().st_size == e["size"])
        size = sum(e["size"] for e in files) / 1e6
        print(f"{name:12s} {len(files):5d} {size:6.1f} {present:7d}  {', '.join(s[:len(s) - 32] for s in d['sources'])}")
    return 0
