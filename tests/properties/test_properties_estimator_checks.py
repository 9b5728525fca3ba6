"""scikit-learn's estimator checks (``parametrize_with_checks``) over every property model of
:mod:`semgraph.properties`.

A check that cannot apply to a model is listed below with the reason (``expected_failed_checks``: the check
runs and is reported as an expected failure); nothing else is exempt.  The reasons are the property-model
protocol's own choices (:mod:`semgraph.properties.base`):

* the laser models take the fixed feature vector of :data:`semgraph.properties.laser_features.FEATURE_NAMES`
  and refuse any other width (the guard against passing raw ranges), while the checks' generic data has
  1-10 columns; those models still run the checks on unfitted use, sparse / complex / empty / NaN input,
  bad targets (None, continuous, one class), parameters and cloning;
* ``classes_`` are state names (``str``), so integer labels come back as strings;
* a ``(n, 1)`` ``y`` is refused with a clear error rather than ravelled with a warning.

:class:`~semgraph.properties.appearance.TemporalSceneModel` takes a list of ``(T, D)`` sequences, which the
data checks cannot generate (its ``__sklearn_tags__`` say so: ``input_tags.two_d_array = False``); it runs
the parameter and cloning checks.  :class:`~semgraph.properties.appearance.AppearanceClassifier` runs them on
descriptors (``precomputed=True``): the checks cannot generate its images.
"""

from __future__ import annotations

import importlib
import pkgutil

import pytest
from sklearn.utils import estimator_checks as ec
from sklearn.utils.estimator_checks import parametrize_with_checks

import semgraph.properties
from semgraph.properties.appearance import AppearanceClassifier, TemporalSceneModel
from semgraph.properties.base import PropertyModel
from semgraph.properties.doorway import DoorwayModel
from semgraph.properties.shape_size import LaserPropertyModel, ShapeModel, SizeModel

FIXED_FEATURES = ("the laser models take exactly the len(FEATURE_NAMES) laser features and refuse other widths; "
                  "this check fits on generic data with 1-10 columns")
STR_CLASSES = "classes_ are state names (str) by the property-model protocol: integer labels come back as strings"
Y_2D = "a (n, 1) y is refused with a clear error instead of being ravelled with a warning"

_LASER_FEATURE_CHECKS = (
    "check_classifier_data_not_an_array", "check_classifiers_classes", "check_classifiers_train",
    "check_dict_unchanged", "check_dont_overwrite_parameters", "check_dtype_object", "check_estimators_dtypes",
    "check_estimators_fit_returns_self", "check_estimators_nan_inf", "check_estimators_overwrite_params",
    "check_estimators_pickle", "check_f_contiguous_array_estimator", "check_fit2d_1feature", "check_fit2d_predict1d",
    "check_fit_check_is_fitted", "check_fit_idempotent", "check_fit_score_takes_y",
    "check_methods_sample_order_invariance", "check_methods_subset_invariance", "check_n_features_in",
    "check_n_features_in_after_fitting", "check_pipeline_consistency", "check_positive_only_tag_during_fit",
    "check_readonly_memmap_input", "check_supervised_y_2d",
)
_STR_CLASS_CHECKS = (
    "check_classifier_data_not_an_array", "check_classifiers_classes", "check_classifiers_train",
    "check_estimators_pickle", "check_fit_idempotent", "check_fit_score_takes_y",
    "check_methods_sample_order_invariance", "check_methods_subset_invariance", "check_pipeline_consistency",
)

MODELS = [ShapeModel(), SizeModel(), DoorwayModel(), AppearanceClassifier(precomputed=True, epochs=3, hidden=8)]


def _expected_failures(estimator) -> dict[str, str]:
    if isinstance(estimator, LaserPropertyModel):
        return dict.fromkeys(_LASER_FEATURE_CHECKS, FIXED_FEATURES)
    if isinstance(estimator, AppearanceClassifier):
        return {**dict.fromkeys(_STR_CLASS_CHECKS, STR_CLASSES), "check_supervised_y_2d": Y_2D}
    return {}


@parametrize_with_checks(MODELS, expected_failed_checks=_expected_failures)
def test_property_model_passes_sklearn_checks(estimator, check):
    check(estimator)


@pytest.mark.parametrize("check", [
    ec.check_parameters_default_constructible, ec.check_no_attributes_set_in_init, ec.check_get_params_invariance,
    ec.check_set_params, ec.check_estimator_cloneable, ec.check_estimator_repr, ec.check_valid_tag_types,
    ec.check_do_not_raise_errors_in_init_or_set_params, ec.check_mixin_order,
], ids=lambda c: c.__name__)
def test_sequence_model_passes_the_parameter_checks(check):
    check(type(TemporalSceneModel()).__name__, TemporalSceneModel())


def _all_property_models() -> set[type]:
    for info in pkgutil.iter_modules(semgraph.properties.__path__):
        importlib.import_module(f"semgraph.properties.{info.name}")
    out, todo = set(), [PropertyModel]
    while todo:
        for sub in todo.pop().__subclasses__():
            if sub.__module__.startswith("semgraph.properties.") and sub not in out:
                out.add(sub)
                todo.append(sub)
    return out


def test_every_property_model_is_checked():
    checked = {type(m) for m in MODELS} | {TemporalSceneModel}
    bases = {LaserPropertyModel}  # the shared implementation of the three laser models above
    assert _all_property_models() == checked | bases


def test_unfitted_use_is_a_not_fitted_error():
    from sklearn.exceptions import NotFittedError

    from semgraph.properties.base import PropertyModelError

    for model in MODELS:
        with pytest.raises(NotFittedError, match="not fitted") as err:
            model.predict_proba([[0.0] * 3])
        assert isinstance(err.value, PropertyModelError)  # still the project's error type
