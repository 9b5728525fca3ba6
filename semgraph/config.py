"""Project-wide settings: where the shared real-world data and the ontology files live.

The data root is the one configurable setting that tests, benchmarks and evaluation scripts use
to find the external data sets (UAI 2014, libDAI, CogX, COLD, floor plans, ipa, pose graphs,
CARMEN logs).  It is read from the environment variable ``SEMGRAPH_DATA``; when unset it defaults
to ``../shared/data`` relative to the project root (the folder holding ``pyproject.toml``), then
to ``../shared/data`` relative to the current directory, then to the folder ``semgraph data fetch``
downloads into by default (:func:`default_fetch_dir`, ``~/.local/share/semgraph/data``).

Ontologies: the bundled YAML files are package data (``semgraph/data/ontology/``), so they are found
after a normal ``pip install .`` or from a wheel.  Users keep their own ontologies in folders listed in
``SEMGRAPH_ONTOLOGY_PATH`` (``os.pathsep``-separated, searched before the bundled folder, so a user
``office.yaml`` there overrides the bundled one) or pass a YAML path directly.
"""

from __future__ import annotations

import os
from pathlib import Path

DATA_ENV = "SEMGRAPH_DATA"
ONTOLOGY_ENV = "SEMGRAPH_ONTOLOGY_PATH"

#: Folder of the package itself (``.../semgraph``); bundled files live in its ``data/`` sub-folder.
PACKAGE_DIR = Path(__file__).resolve().parent

#: Root of a source checkout (the folder that holds ``pyproject.toml`` and ``semgraph/``).
PROJECT_ROOT = Path(__file__).resolve().parent.parent


def data_root() -> Path | None:
    """Return the shared data folder, or ``None`` when it cannot be found.

    ``SEMGRAPH_DATA`` wins when set (even if the folder does not exist, so that a typo is noticed:
    the returned path is then checked by :func:`require_data`).
    """
    env = os.environ.get(DATA_ENV)
    if env:
        return Path(env).expanduser().resolve()
    for candidate in (PROJECT_ROOT.parent / "shared" / "data", Path.cwd().parent / "shared" / "data", default_fetch_dir()):
        if candidate.is_dir():
            return candidate.resolve()
    return None


class DataNotFoundError(FileNotFoundError):
    """Raised when a shared data file is requested but the data root (or the file) is absent."""


def require_data(*parts: str) -> Path:
    """Path of a file or folder under the data root; raises :class:`DataNotFoundError` if missing.

    >>> require_data("uai2014", "Grids_11.uai")   # doctest: +SKIP
    """
    root = data_root()
    if root is None:
        raise DataNotFoundError(
            f"shared data folder not found: set {DATA_ENV} to the folder that holds "
            "uai2014/, libdai/, cogx/, cold/, ... (see README.md, section 'Data')"
        )
    path = root.joinpath(*parts)
    if not path.exists():
        raise DataNotFoundError(f"{path} does not exist (data root {root} from {DATA_ENV} or default)")
    return path


def default_fetch_dir() -> Path:
    """Where ``semgraph data fetch`` puts the data when neither ``--dest`` nor ``SEMGRAPH_DATA`` is given.

    ``$XDG_DATA_HOME/semgraph/data`` (default ``~/.local/share/semgraph/data``).
    """
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base).expanduser() / "semgraph" / "data"


def bundled_ontology_dir() -> Path:
    """Folder of the ontology YAML files shipped inside the package (``office.yaml``, ``home.yaml``)."""
    return PACKAGE_DIR / "data" / "ontology"


def ontology_dir() -> Path:
    """Folder holding the bundled ontology YAML files (alias of :func:`bundled_ontology_dir`)."""
    return bundled_ontology_dir()


def ontology_search_path() -> list[Path]:
    """Folders searched for an ontology given by name: ``SEMGRAPH_ONTOLOGY_PATH`` entries, then the bundled one."""
    env = os.environ.get(ONTOLOGY_ENV, "")
    user = [Path(p).expanduser() for p in env.split(os.pathsep) if p.strip()]
    return [*user, bundled_ontology_dir()]
