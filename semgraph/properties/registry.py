"""The property-model registry: property name -> model class (built-ins imported on demand, third-party
models through the ``semgraph.property_models`` entry-point group), and the models' error type.

Kept apart from :mod:`semgraph.properties.base` so that the model-file reader
(:mod:`semgraph.properties.model_io`) can trust registered classes without importing the models.
"""

from __future__ import annotations

import importlib
import warnings

__all__ = ["ENTRY_POINT_GROUP", "PropertyModelError", "available_property_models", "get_property_model",
           "register_lazy_property_model", "register_property_model", "unregister_property_model"]


class PropertyModelError(ValueError):
    """Bad input to a property model, the registry or the accumulator (message says what and where)."""


# --------------------------------------------------------------------------------------------------
# registry
# --------------------------------------------------------------------------------------------------

_REGISTRY: dict[str, type] = {}

#: Built-in property name -> module that registers it on import (imported on demand).
_BUILTIN_MODULES: dict[str, str] = {
    "shape": "semgraph.properties.shape_size",
    "size": "semgraph.properties.shape_size",
    "doorway": "semgraph.properties.doorway",
    "appearance": "semgraph.properties.appearance",
}

ENTRY_POINT_GROUP = "semgraph.property_models"


def register_property_model(name: str, cls: type | None = None, *, overwrite: bool = False):
    """Register a model class under property ``name``.

    Usable as a decorator (``@register_property_model("shape")``) or a call
    (``register_property_model("shape", ShapeModel)``).  The class must be a
    :class:`PropertyModel` subclass or at least provide ``fit`` and ``predict_proba``.  Registering a
    different class under a taken name raises unless ``overwrite=True``.  Returns the class.
    """
    if not isinstance(name, str) or not name.strip():
        raise PropertyModelError(f"property model name must be a non-empty string, got {name!r}")

    def _register(klass: type) -> type:
        if not isinstance(klass, type):
            raise PropertyModelError(f"register_property_model({name!r}): expected a class, got {klass!r}")
        missing = [m for m in ("fit", "predict_proba") if not callable(getattr(klass, m, None))]
        if missing:
            raise PropertyModelError(
                f"register_property_model({name!r}): {klass.__name__} lacks {', '.join(missing)}"
            )
        old = _REGISTRY.get(name)
        if old is not None and old is not klass and not overwrite:
            same = f"{old.__module__}.{old.__qualname__}" == f"{klass.__module__}.{klass.__qualname__}"
            if not same:  # re-import of the same module (e.g. reload) is fine
                raise PropertyModelError(
                    f"property model {name!r} is already registered ({old.__module__}.{old.__qualname__}); "
                    "pass overwrite=True to replace it"
                )
        _REGISTRY[name] = klass
        return klass

    if cls is None:
        return _register
    return _register(cls)


def unregister_property_model(name: str) -> None:
    """Remove ``name`` from the registry (``KeyError`` naming it when absent)."""
    if name not in _REGISTRY:
        raise KeyError(f"property model {name!r} is not registered")
    del _REGISTRY[name]


def _load_entry_points(only: str | None = None) -> None:
    try:
        from importlib.metadata import entry_points

        eps = entry_points(group=ENTRY_POINT_GROUP)
    except Exception:  # noqa: BLE001 - no metadata support: nothing to load
        return
    for ep in eps:
        if (only is not None and ep.name != only) or ep.name in _REGISTRY:
            continue
        try:
            register_property_model(ep.name, ep.load())
        except Exception as exc:  # noqa: BLE001 - a broken plug-in must not break the others
            warnings.warn(f"property-model entry point {ep.name!r} ({ep.value}) failed to load: {exc}", stacklevel=3)


def get_property_model(name: str) -> type:
    """Model class registered under property ``name`` (built-ins are imported on demand).

    Raises ``KeyError`` listing the available names when ``name`` is unknown.
    """
    if name not in _REGISTRY and name in _BUILTIN_MODULES:
        importlib.import_module(_BUILTIN_MODULES[name])
    if name not in _REGISTRY:
        _load_entry_points(only=name)
    if name not in _REGISTRY:
        raise KeyError(f"no property model registered as {name!r}; available: {available_property_models()}")
    return _REGISTRY[name]


def available_property_models() -> list[str]:
    """Sorted names of all registered models (imports the built-ins and entry-point plug-ins)."""
    for module in sorted(set(_BUILTIN_MODULES.values())):
        try:
            importlib.import_module(module)
        except ImportError as exc:  # an optional dependency missing: list what works
            warnings.warn(f"built-in property models in {module} unavailable: {exc}", stacklevel=2)
    _load_entry_points()
    return sorted(_REGISTRY)


def register_lazy_property_model(name: str, module: str) -> None:
    """Declare that importing ``module`` registers the model ``name`` (imported on first request).

    Lets a package announce its models without importing heavy dependencies up front.
    """
    if not isinstance(name, str) or not name.strip() or not isinstance(module, str) or not module:
        raise PropertyModelError(f"register_lazy_property_model needs a name and a module path, got {name!r}, {module!r}")
    _BUILTIN_MODULES[name] = module
