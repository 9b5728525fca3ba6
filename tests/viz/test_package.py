"""``semgraph.viz``: lazy exports, and no matplotlib on ``import semgraph.viz``."""

from __future__ import annotations

import subprocess
import sys

import pytest

from semgraph import viz


def test_import_does_not_load_matplotlib():
    code = "import sys, semgraph.viz; assert 'matplotlib' not in sys.modules, 'matplotlib imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_every_export_resolves_and_unknown_names_raise():
    assert sorted(viz.__all__) == sorted(viz._WHERE)
    for name in viz.__all__:
        obj = getattr(viz, name)
        assert obj.__module__ == f"semgraph.viz.{viz._WHERE[name]}"
    with pytest.raises(AttributeError, match="no attribute 'figures'"):
        viz.figures  # noqa: B018 -- the old module is gone
