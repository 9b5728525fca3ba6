"""Model files that cannot run code when loaded: skops with an explicit trusted-types list.

A pickle (or joblib) file can execute arbitrary code while it is read, so semgraph never unpickles a model
file unless the caller says the file is trusted (``allow_pickle=True``).  Models are written with
`skops.io <https://skops.readthedocs.io>`_: a zip of a JSON schema plus numpy arrays, read back by building
only objects of types the loader was told to trust.

Types trusted when reading (everything else is refused with :class:`ModelFileError` listing the types):

* the types ``skops`` trusts by default (builtins, numpy, scipy, scikit-learn estimators);
* classes (not functions) defined in ``sklearn`` (e.g. ``sklearn.calibration._CalibratedClassifier``) --
  constructing them only sets their state;
* semgraph property-model classes (subclasses of :class:`~semgraph.properties.base.PropertyModel` defined in
  ``semgraph``), the helper classes in :data:`SEMGRAPH_HELPER_TYPES`, and every class registered with
  :func:`~semgraph.properties.base.register_property_model` (a user's own models);
* the names passed in ``trusted`` (``"module.QualName"`` strings).

Files are written atomically (temporary file in the same folder, fsync, rename).
"""

from __future__ import annotations

import importlib
import zipfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from semgraph.atomicio import atomic_write_bytes
from semgraph.properties.registry import _REGISTRY, PropertyModelError

__all__ = ["ModelFileError", "SEMGRAPH_HELPER_TYPES", "read_model_file", "untrusted_types",
           "write_model_file"]

#: semgraph classes (not property models) that property models hold as fitted attributes.
SEMGRAPH_HELPER_TYPES = (
    "semgraph.properties.appearance.AppearanceDescriptor",
    "semgraph.properties.appearance.ORBVocabulary",
    "semgraph.properties.room_extent.RoomExtentModel",
    "semgraph.properties.room_extent.RoomCategoryModel",
)


class ModelFileError(PropertyModelError):
    """A model file cannot be read safely (corrupt, a pickle without ``allow_pickle=True``, untrusted types)."""


def write_model_file(payload: Any, path: str | Path) -> Path:
    """Serialise ``payload`` (dicts, lists, strings, numbers, numpy arrays, estimators) with skops to ``path``."""
    import skops.io as sio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, sio.dumps(payload))
    return path


def _resolve_class(name: str):
    module, _, attr = name.rpartition(".")
    if not module:
        return None
    try:
        obj = getattr(importlib.import_module(module), attr)
    except Exception:  # noqa: BLE001 - an unknown name is simply not trusted
        return None
    return obj if isinstance(obj, type) else None


def _is_trusted(name: str, extra: set[str]) -> bool:
    if name in extra:
        return True
    if any(f"{c.__module__}.{c.__qualname__}" == name for c in _REGISTRY.values()):
        return True
    top = name.split(".", 1)[0]
    if top == "sklearn":  # only installed scikit-learn modules are imported here
        return _resolve_class(name) is not None
    if top == "semgraph":
        if name in SEMGRAPH_HELPER_TYPES:
            return True
        cls = _resolve_class(name)
        # a PropertyModel subclass (the base class sets the marker; importing it here would be a circle)
        return cls is not None and getattr(cls, "_semgraph_property_model", False) is True
    return False


def untrusted_types(data: bytes, trusted: Iterable[str] = ()) -> list[str]:
    """Types in the skops bytes ``data`` that the loader would refuse (see the module docstring)."""
    import skops.io as sio

    extra = set(trusted)
    return [t for t in sio.get_untrusted_types(data=data) if not _is_trusted(t, extra)]


def read_model_file(path: str | Path, *, trusted: Iterable[str] = (), allow_pickle: bool = False) -> Any:
    """Read a file written by :func:`write_model_file`; never runs code from the file.

    ``trusted``: extra ``"module.QualName"`` types to accept.  ``allow_pickle=True`` also reads pickle /
    joblib files (older semgraph versions wrote those) -- only for files you made yourself: unpickling a
    crafted file runs arbitrary code.  Raises :class:`FileNotFoundError` or :class:`ModelFileError`.
    """
    import skops.io as sio

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"model file {path} does not exist")
    if not zipfile.is_zipfile(path):
        if not allow_pickle:
            raise ModelFileError(
                f"{path}: not a skops model file (a pickle / joblib file, or corrupt); pickles are not loaded because "
                "they can run code -- pass allow_pickle=True only for a file you made yourself"
            )
        import joblib

        try:
            return joblib.load(path)
        except Exception as exc:  # noqa: BLE001 - any unpickling failure is a bad file
            raise ModelFileError(f"{path}: cannot be read as a pickle / joblib file ({exc})") from exc
    data = path.read_bytes()
    try:
        all_types = sio.get_untrusted_types(data=data)
    except Exception as exc:  # noqa: BLE001 - corrupt zip / schema
        raise ModelFileError(f"{path}: cannot be read as a skops model file ({exc})") from exc
    bad = untrusted_types(data, trusted)
    if bad:
        raise ModelFileError(
            f"{path}: refusing to load untrusted types {', '.join(bad)}; if you trust this file, pass "
            f"trusted={bad!r} (or register your model class with register_property_model)"
        )
    try:
        return sio.loads(data, trusted=all_types)
    except Exception as exc:  # noqa: BLE001
        raise ModelFileError(f"{path}: cannot be read as a skops model file ({exc})") from exc
