"""Master/slave plants and the hand-force sensor."""

import numpy as np
import pytest

from teleop_drake.systems.manipulators import (
    MakeHandForceSensor,
    MakeMasterPlant,
    MakeSlavePlant,
    ManipulatorConfig,
    OperatorConfig,
)


def derivatives(sys, x, u):
    ctx = sys.CreateDefaultContext()
    ctx.SetContinuousState(x)
    sys.get_input_port().FixValue(ctx, u)
    return sys.EvalTimeDerivatives(ctx).CopyToVector()


def test_master_with_hand_obeys_newton():
    m, op = ManipulatorConfig(0.28, 0.27), OperatorConfig(0.5, 5.0, 200.0, True)
    plant, sensor = MakeMasterPlant(m, op), MakeHandForceSensor(m, op)
    x, u = (
        np.array([0.01, -0.2]),
        np.array([1.5, 0.02, 0.1, 0.3]),
    )  # [um, x_ref, v_ref, F_ext]
    a = derivatives(plant, x, u)[1]
    ctx = sensor.CreateDefaultContext()
    sensor.get_input_port().FixValue(ctx, np.concatenate([x, u]))
    fh = sensor.get_output_port().Eval(ctx)[0]
    hand = (
        u[3] - op.mass * a - op.damping * (x[1] - u[2]) - op.stiffness * (x[0] - u[1])
    )
    # both laws, eq. (2.1) and (2.3), to round-off
    assert fh == pytest.approx(hand, rel=1e-12)
    assert m.mass * a == pytest.approx(fh + u[0] - m.damping * x[1], rel=1e-12)
    assert not plant.HasAnyDirectFeedthrough()


def test_released_hand_exerts_nothing():
    m = ManipulatorConfig(0.28, 0.27)
    sensor = MakeHandForceSensor(m, OperatorConfig(holding=False))
    ctx = sensor.CreateDefaultContext()
    x, u = np.array([0.01, -0.2]), np.array([1.5, 0.02, 0.1, 0.3])
    sensor.get_input_port().FixValue(ctx, np.concatenate([x, u]))
    assert sensor.get_output_port().Eval(ctx)[0] == pytest.approx(0.0, abs=1e-15)
    a = derivatives(MakeMasterPlant(m, None), x, u)[1]
    assert a == pytest.approx((u[0] - m.damping * x[1]) / m.mass, rel=1e-12)


def test_slave_plant():
    s = ManipulatorConfig(0.29, 0.38)
    xd = derivatives(MakeSlavePlant(s), np.array([0.0, 0.5]), np.array([2.0, -1.0]))
    assert xd[0] == 0.5 and xd[1] == pytest.approx(
        (2.0 - 1.0 - 0.38 * 0.5) / 0.29, rel=1e-12
    )


@pytest.mark.parametrize("kw", [{"mass": 0.0}, {"mass": np.nan}, {"damping": -1.0}])
def test_bad_parameters(kw):
    with pytest.raises(ValueError, match="master"):
        MakeMasterPlant(ManipulatorConfig(**{"mass": 1.0, "damping": 0.0, **kw}))
