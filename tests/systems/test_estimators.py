"""OnlineEstimator: ports, one step, timing semantics, in-loop == offline, cost."""

import copy
import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from teleop_drake.estimation import EWRLS
from teleop_drake.estimation.contact import (
    KelvinVoigtContactEstimator,
    filtered_difference,
)
from teleop_drake.estimation.hunt_crossley import (
    HuntCrossleyDoubleStage,
    HuntCrossleySingleStage,
    thesis_forgetting_factor,
)
from teleop_drake.systems.estimators import OnlineEstimator

T = 1e-3  # s
KC, BC, N = 1000.0, 1000.0, 1.2


class _Probe(LeafSystem):
    """Test source: x(t) (three sines about 10 mm, §7.5.5), ẋ(t) and the HC force."""

    def __init__(self):
        super().__init__()
        self.x = self.DeclareVectorOutputPort("x", 1, self._x, {self.time_ticket()})
        self.v = self.DeclareVectorOutputPort("v", 1, self._v, {self.time_ticket()})
        self.f = self.DeclareVectorOutputPort("f", 1, self._f, {self.time_ticket()})

    @staticmethod
    def signals(t):
        a, w = np.array([1e-3, 1.8e-3, 1.8e-3]), np.array([4.0, 11.0, 15.0])
        x = 0.010 + float(a @ np.sin(w * t)) - 0.02 * (t < 0.05)  # out of contact first
        v = float(a @ (w * np.cos(w * t)))
        f = KC * x**N * (1 + BC / KC * v) if x > 0 else 0.0
        return x, v, f

    def _x(self, context, out):
        out.SetAtIndex(0, self.signals(context.get_time())[0])

    def _v(self, context, out):
        out.SetAtIndex(0, self.signals(context.get_time())[1])

    def _f(self, context, out):
        out.SetAtIndex(0, self.signals(context.get_time())[2])


def estimators():
    ff = thesis_forgetting_factor(T)
    return {
        "single": HuntCrossleySingleStage(0.1, 0.0, 1.0, forgetting_factor=ff),
        "double": HuntCrossleyDoubleStage(0.1, 0.0, 1.0, forgetting_factor=ff),
        "kv": KelvinVoigtContactEstimator(
            EWRLS(2, ff, 100.0, [0.0, 0.0]), 0.0, "reset"
        ),
    }


def build(estimator, velocity_source="input", cutoff=math.inf):
    b = DiagramBuilder()
    probe = b.AddNamedSystem("probe", _Probe())
    block = b.AddNamedSystem(
        "estimator",
        OnlineEstimator(
            estimator, T, velocity_source=velocity_source, velocity_cutoff=cutoff
        ),
    )
    b.Connect(probe.x, block.get_penetration_input_port())
    b.Connect(probe.f, block.get_force_input_port())
    if velocity_source == "input":
        b.Connect(probe.v, block.get_velocity_input_port())
    logs = {
        name: LogVectorOutput(port, b, publish_period=T)
        for name, port in [
            ("x", probe.x),
            ("v", probe.v),
            ("f", probe.f),
            ("estimate", block.get_estimate_output_port()),
            ("error", block.get_prediction_error_output_port()),
            ("valid", block.get_valid_output_port()),
            ("contact", block.get_contact_output_port()),
            ("speed", block.get_velocity_estimate_output_port()),
        ]
    }
    return b.Build(), block, logs


def test_ports_and_no_feedthrough():
    block = OnlineEstimator(estimators()["single"], T)
    names = [block.get_input_port(i).get_name() for i in range(block.num_input_ports())]
    assert names == ["penetration", "force", "velocity"]
    outputs = [
        block.get_output_port(i).get_name() for i in range(block.num_output_ports())
    ]
    assert outputs == [
        "estimate",
        "prediction_error",
        "valid",
        "contact",
        "velocity_estimate",
    ]
    assert block.get_estimate_output_port().size() == 3
    assert not block.HasAnyDirectFeedthrough(), "outputs must be state only"
    filtered = OnlineEstimator(
        estimators()["kv"], T, velocity_source="filtered_difference"
    )
    assert (
        filtered.num_input_ports() == 2 and filtered.get_velocity_input_port() is None
    )
    assert filtered.get_estimate_output_port().size() == 2
    assert filtered.param_names() == ("stiffness", "damping")


def test_one_step_equals_the_numpy_step():
    est = HuntCrossleySingleStage(1000.0, 800.0, 1.3)
    block = OnlineEstimator(est, T)
    context = block.CreateDefaultContext()
    np.testing.assert_array_equal(
        block.get_estimate_output_port().Eval(context), est.params
    )
    block.get_penetration_input_port().FixValue(context, [0.01])
    block.get_force_input_port().FixValue(context, [2.0])
    block.get_velocity_input_port().FixValue(context, [0.03])
    scratch = context.Clone()
    block.CalcForcedUnrestrictedUpdate(context, scratch.get_mutable_state())
    expected = copy.deepcopy(est)
    expected.step(0.01, 0.03, 2.0)
    np.testing.assert_array_equal(
        block.get_estimate_output_port().Eval(scratch), expected.params
    )
    assert (
        block.get_prediction_error_output_port().Eval(scratch)[0]
        == expected.last_prediction_error
    )
    assert block.get_valid_output_port().Eval(scratch)[0] == float(expected.valid)
    assert block.get_contact_output_port().Eval(scratch)[0] == 1.0
    assert block.get_velocity_estimate_output_port().Eval(scratch)[0] == 0.03
    # the source context and the caller's estimator are untouched
    np.testing.assert_array_equal(
        block.get_estimate_output_port().Eval(context), est.params
    )
    np.testing.assert_array_equal(block.GetEstimator(scratch).params, expected.params)
    assert math.isnan(est.last_prediction_error)


@pytest.mark.parametrize("name", ["single", "double", "kv"])
@pytest.mark.parametrize("velocity_source", ["input", "filtered_difference"])
def test_in_loop_equals_offline_run(name, velocity_source):
    # The estimate logged at t_{k+1} is sample k's (the update at t_k, logged
    # before the update at t_{k+1}); the logged inputs at t_k are what the
    # update read. Offline, the same estimator on the same samples must agree
    # bit for bit: the same float operations in the same order.
    cutoff = 2 * math.pi * 50.0
    diagram, _block, logs = build(estimators()[name], velocity_source, cutoff)
    sim = Simulator(diagram)
    # 0.6 s: 50 samples out of contact, then 550 in contact over which ẋ takes
    # both signs (asserted below), so the run passes every branch of the updates.
    sim.AdvanceTo(0.6)
    ctx = sim.get_context()
    data = {k: lg.FindLog(ctx).data() for k, lg in logs.items()}
    x, v, f = data["x"][0, :-1], data["v"][0, :-1], data["f"][0, :-1]
    assert (v[50:] < 0).any() and (v[50:] > 0).any()
    if velocity_source == "filtered_difference":
        v = filtered_difference(x, T, cutoff)
    offline = estimators()[name].run(x, v, f)
    np.testing.assert_array_equal(data["estimate"][:, 1:].T, offline.params)
    np.testing.assert_array_equal(data["error"][0, 1:], offline.prediction_error)
    np.testing.assert_array_equal(data["valid"][0, 1:] > 0.5, offline.valid)
    np.testing.assert_array_equal(data["contact"][0, 1:] > 0.5, offline.in_contact)
    np.testing.assert_array_equal(data["speed"][0, 1:], v)
    assert not offline.in_contact[:50].any() and offline.in_contact[50:].all()
    # the initial outputs (logged at t = 0) are the estimator's starting values
    np.testing.assert_array_equal(data["estimate"][:, 0], estimators()[name].params)
    assert data["valid"][0, 0] == 0.0 and data["contact"][0, 0] == 0.0


def test_contexts_are_independent():
    diagram, block, _ = build(estimators()["single"])
    sim = Simulator(diagram)
    sim.AdvanceTo(0.2)
    ctx = sim.get_context()
    snapshot = ctx.Clone()
    before = block.GetEstimator(block.GetMyContextFromRoot(snapshot)).params
    sim.AdvanceTo(0.4)
    after_clone = block.GetEstimator(block.GetMyContextFromRoot(snapshot)).params
    np.testing.assert_array_equal(before, after_clone)
    other = Simulator(diagram, snapshot)
    other.AdvanceTo(0.4)
    np.testing.assert_array_equal(
        block.get_estimate_output_port().Eval(block.GetMyContextFromRoot(ctx)),
        block.get_estimate_output_port().Eval(
            block.GetMyContextFromRoot(other.get_context())
        ),
    )


def test_constructor_errors():
    with pytest.raises(TypeError, match="ContactEstimator"):
        OnlineEstimator(EWRLS(2, 1.0, 1.0, [0.0, 0.0]), T)
    with pytest.raises(ValueError, match="time_step"):
        OnlineEstimator(estimators()["kv"], 0.0)
    with pytest.raises(ValueError, match="velocity_source"):
        OnlineEstimator(estimators()["kv"], T, velocity_source="true")
    with pytest.raises(ValueError, match="velocity_cutoff"):
        OnlineEstimator(
            estimators()["kv"],
            T,
            velocity_source="filtered_difference",
            velocity_cutoff=-1.0,
        )


def test_non_finite_input_raises_from_the_update():
    block = OnlineEstimator(estimators()["single"], T)
    context = block.CreateDefaultContext()
    block.get_penetration_input_port().FixValue(context, [math.nan])
    block.get_force_input_port().FixValue(context, [1.0])
    block.get_velocity_input_port().FixValue(context, [0.0])
    with pytest.raises(ValueError, match="x must be finite"):
        block.CalcForcedUnrestrictedUpdate(context, context.Clone().get_mutable_state())
