"""Estimators built from a config (teleop_drake.estimation.contact_config)."""

import pytest

from teleop_drake.estimation import (
    BLMF,
    HuntCrossleyDoubleStage,
    HuntCrossleySingleStage,
    KelvinVoigtContactEstimator,
)
from teleop_drake.estimation.contact_config import (
    ContactEstimatorConfig,
    default_estimators,
    make_contact_estimator,
)


def test_default_estimators_build_the_three_section_7_6_models():
    built = [make_contact_estimator(c, 1e-3) for c in default_estimators()]
    assert [type(e) for e in built] == [
        HuntCrossleySingleStage,
        HuntCrossleyDoubleStage,
        KelvinVoigtContactEstimator,
    ]


def test_block_core_for_kelvin_voigt():
    est = make_contact_estimator(
        ContactEstimatorConfig(name="kv", model="kelvin_voigt", core="blmf", window=50),
        1e-3,
    )
    assert isinstance(est, KelvinVoigtContactEstimator)
    assert isinstance(est.core, BLMF)


@pytest.mark.parametrize(
    "change, match",
    [
        ({"model": "maxwell"}, "hc_single_stage.model"),
        ({"core": "lms"}, "hc_single_stage.core"),
        ({"core": "bls"}, "single stage"),
        ({"model": "hunt_crossley_double_stage", "core": "sprls"}, "double stage"),
        ({"outside_contact": "freeze"}, "outside_contact"),
        ({"initial_covariance": 0.0}, "initial_covariance"),
        ({"forgetting_initial": 0.0}, "forgetting_initial"),
    ],
)
def test_errors_name_the_field(change, match):
    with pytest.raises(ValueError, match=match):
        make_contact_estimator(ContactEstimatorConfig(**change), 1e-3)
