"""Writing a benchmark's results files: ``<stem>.json`` and ``<stem>.md`` in one folder, atomically."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def write_results(out_dir: str | Path, stem: str, report: Any, markdown: str, **json_options: Any) -> tuple[Path, Path]:
    """Write ``report`` as ``<stem>.json`` (``json.dumps(report, indent=1, **json_options)``) and
    ``markdown`` as ``<stem>.md`` into ``out_dir`` (created if missing), each atomically; returns both paths."""
    from semgraph.atomicio import atomic_write_text

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = (out / f"{stem}.json", out / f"{stem}.md")
    atomic_write_text(paths[0], json.dumps(report, indent=1, **json_options))
    atomic_write_text(paths[1], markdown)
    return paths
