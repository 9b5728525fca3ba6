"""Categorical layer: per-place property models (shape, size, doorway, appearance, objects).

All models follow the protocol of :mod:`semgraph.properties.base` (scikit-learn ``fit`` /
``predict_proba`` / ``classes_``, ``save`` / ``load``) and are found by property name through the
registry (:func:`get_property_model`).  Per-viewpoint outputs are combined per place by
:class:`ViewpointAccumulator`.

Sub-modules with heavier dependencies (scikit-learn classifiers, opencv) are imported on first use.
"""

from __future__ import annotations

import importlib

from semgraph.properties.base import (
    PropertyModel,
    PropertyModelError,
    ViewpointAccumulator,
    available_property_models,
    check_proba,
    get_property_model,
    register_lazy_property_model,
    register_property_model,
    unregister_property_model,
)

_LAZY = {
    "laser_features": "semgraph.properties.laser_features",
    "room_geometry": "semgraph.properties.room_geometry",
    "shape_size": "semgraph.properties.shape_size",
    "doorway": "semgraph.properties.doorway",
    "LaserFeatureExtractor": "semgraph.properties.laser_features",
    "scan_features": "semgraph.properties.laser_features",
    "ShapeModel": "semgraph.properties.shape_size",
    "SizeModel": "semgraph.properties.shape_size",
    "DoorwayModel": "semgraph.properties.doorway",
    "shape_label": "semgraph.properties.room_geometry",
    "size_label": "semgraph.properties.room_geometry",
    "AppearanceClassifier": "semgraph.properties.appearance",
    "AppearanceDescriptor": "semgraph.properties.appearance",
    "TemporalSceneModel": "semgraph.properties.appearance",
    "SimulatedAppearanceSensor": "semgraph.properties.appearance_simulation",
    "Detection": "semgraph.properties.object_detections",
    "locate_with_laser": "semgraph.properties.object_detections",
    "locate_with_depth": "semgraph.properties.object_detections",
    "TemporalAssociator": "semgraph.properties.object_association",
    "SpatialAssociator": "semgraph.properties.object_association",
    "KalmanPosition": "semgraph.properties.object_association",
    "ObjectMapper": "semgraph.properties.objects",
    "ObjectObservation": "semgraph.properties.objects",
    "SceneGrid": "semgraph.properties.scene_grid",
    "calibrate_laser_camera": "semgraph.properties.calibration",
    "CameraIntrinsics": "semgraph.properties.calibration",
    "ScanStretch": "semgraph.properties.scan_stretch",
    "stretch_scans": "semgraph.properties.scan_stretch",
    "stretched_copies": "semgraph.properties.scan_stretch",
}


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'semgraph.properties' has no attribute {name!r}")
    mod = importlib.import_module(module)
    return mod if module.endswith("." + name) else getattr(mod, name)


__all__ = [
    "AppearanceClassifier",
    "AppearanceDescriptor",
    "CameraIntrinsics",
    "Detection",
    "KalmanPosition",
    "ObjectMapper",
    "ObjectObservation",
    "ScanStretch",
    "SceneGrid",
    "SimulatedAppearanceSensor",
    "SpatialAssociator",
    "TemporalAssociator",
    "TemporalSceneModel",
    "calibrate_laser_camera",
    "locate_with_depth",
    "locate_with_laser",
    "DoorwayModel",
    "LaserFeatureExtractor",
    "PropertyModel",
    "PropertyModelError",
    "ShapeModel",
    "SizeModel",
    "ViewpointAccumulator",
    "available_property_models",
    "check_proba",
    "doorway",
    "get_property_model",
    "laser_features",
    "register_lazy_property_model",
    "register_property_model",
    "room_geometry",
    "scan_features",
    "shape_label",
    "shape_size",
    "size_label",
    "stretch_scans",
    "stretched_copies",
    "unregister_property_model",
]
