"""COLD category sets (``cold/categories/*.yaml``): codes grouped into classes.

Part of :mod:`semgraph.datasets.cold` (frames and file layout in its docstring).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from semgraph.config import DataNotFoundError, require_data
from semgraph.datasets import DatasetFormatError
from semgraph.datasets.cold.layout import CODE_NAMES

if TYPE_CHECKING:  # pragma: no cover
    pass


@dataclass(frozen=True)
class ColdCategories:
    """A COLD category table (``categories/<name>.yaml``).

    ``code_to_index`` (FW) maps place codes to class indices (several codes may share a class; ``OC`` is -1),
    ``index_to_code`` (BW) maps class indices to the class's representative code, ``colours`` (CL) maps
    indices to ``#rrggbb``.  ``extra`` keeps any other top-level keys (e.g. ``regular_swaps``).
    """

    name: str
    code_to_index: dict[str, int]
    index_to_code: dict[int, str]
    colours: dict[int, str]
    extra: dict = field(default_factory=dict)

    @property
    def n_classes(self) -> int:
        """Number of classes with index >= 0."""
        return len([i for i in self.index_to_code if i >= 0])

    @property
    def class_codes(self) -> list[str]:
        """Representative codes of classes ``0 .. n_classes-1`` in index order."""
        return [self.index_to_code[i] for i in sorted(i for i in self.index_to_code if i >= 0)]

    def index(self, code: str) -> int:
        """Class index of a place / room code (``"PRO"`` -> the ``2PO`` class in ``full``)."""
        try:
            return self.code_to_index[code]
        except KeyError:
            raise KeyError(f"category code {code!r} not in COLD table '{self.name}'") from None

    def code(self, index: int) -> str:
        try:
            return self.index_to_code[int(index)]
        except KeyError:
            raise KeyError(f"class index {index} not in COLD table '{self.name}'") from None

    def name_of(self, code_or_index: str | int) -> str:
        """Human-readable name: ``"KT"`` -> ``"kitchen"``; an index is mapped through ``index_to_code``."""
        code = self.code(code_or_index) if isinstance(code_or_index, (int, np.integer)) else str(code_or_index)
        return CODE_NAMES.get(code, code)


def load_categories(name_or_path: str | Path = "full") -> ColdCategories:
    """Load ``categories/<name>.yaml`` (``full``, ``simple``, ``binary``, ``six_stockholm``, ...) or a path."""
    import yaml

    p = Path(name_or_path)
    if p.suffix not in (".yaml", ".yml"):
        p = require_data("cold", "categories", f"{name_or_path}.yaml")
    try:
        data = yaml.safe_load(p.read_text())
    except FileNotFoundError as exc:
        raise DataNotFoundError(f"{p} does not exist") from exc
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise DatasetFormatError(f"invalid YAML: {exc}", p, mark.line + 1 if mark else None) from None
    if not isinstance(data, dict) or "FW" not in data:
        raise DatasetFormatError("expected a mapping with keys FW (codes -> index), BW, CL", p)

    def _map(key, kf, vf):
        raw = data.get(key, {}) or {}
        if not isinstance(raw, dict):
            raise DatasetFormatError(f"'{key}' must be a mapping", p)
        try:
            return {kf(k): vf(v) for k, v in raw.items()}
        except (TypeError, ValueError):
            raise DatasetFormatError(f"'{key}' has a malformed entry", p) from None

    fw = _map("FW", str, int)
    bw = _map("BW", int, str)
    if not bw:  # derive: first code per index
        for c, i in fw.items():
            bw.setdefault(i, c)
    for c, i in fw.items():
        if i not in bw:
            raise DatasetFormatError(f"FW maps {c!r} to {i}, which BW does not name", p)
    cl = _map("CL", int, str)
    extra = {k: v for k, v in data.items() if k not in ("FW", "BW", "CL")}
    return ColdCategories(p.stem, fw, bw, cl, extra)
