"""Passivity observer / controller blocks: one-step recursions, structure, errors.

Hand-computed sequences use the period ``T = 2⁻¹⁰ s`` and dyadic samples,
so every product and sum in the recursions is exact in binary floating
point: those tests assert equality, not a tolerance. The recursions are
Hannaford & Ryu (2002) for the one-port and Ryu, Artigas & Preusche (2010)
for the TDPN port (module docstring of :mod:`teleop_drake.systems.passivity_energy`).
"""

import importlib
import inspect
import math

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from teleop_drake.systems.passivity import (
    AddPassivityController,
    AddPassivityObserver,
    PassivityController,
    PassivityObserver,
)
from teleop_drake.systems.passivity_energy import (
    PassivityControllerConfig,
    PassivityObserverConfig,
    TwoPortPassivityControllerConfig,
    run_passivity_controller,
    run_passivity_observer,
    run_two_port_passivity_controller,
)
from teleop_drake.systems.two_port_passivity import (
    AddTwoPortPassivityControl,
    TwoPortPassivityController,
)

T = 2.0**-10  # s; dyadic, so the hand-computed recursions are exact
EPS = 2.0**-53  # unit round-off


def _inputs(block):
    ports = {
        "force": block.get_force_input_port(),
        "velocity": block.get_velocity_input_port(),
    }
    try:
        ports["position"] = block.get_position_input_port()
    except ValueError:
        pass  # sampled accounting: no position input
    if isinstance(block, TwoPortPassivityController):
        ports["remote_input_energy"] = block.get_remote_input_energy_input_port()
    return ports


def step_block(block, samples):
    """Run ``block`` tick by tick with ``EvalUniquePeriodicDiscreteUpdate``.

    ``samples`` maps input names to sequences. Returns, per tick, the
    context *after* the update (outputs then show that tick's values) and
    the feedthrough outputs evaluated *before* it (what a consumer samples
    at ``t_n``).
    """
    context = block.CreateDefaultContext()
    ports = _inputs(block)
    n = len(next(iter(samples.values())))
    after, before = [], []
    for k in range(n):
        for name, port in ports.items():
            port.FixValue(context, [float(samples[name][k])])
        seen = {}
        for i in range(block.num_output_ports()):
            port = block.get_output_port(i)
            seen[port.get_name()] = port.Eval(context).copy()
        before.append(seen)
        update = block.EvalUniquePeriodicDiscreteUpdate(context)
        context.SetDiscreteState(update)
        after.append(
            {
                block.get_output_port(i).get_name(): block.get_output_port(i)
                .Eval(context)
                .copy()
                for i in range(block.num_output_ports())
            }
        )
    return after, before


def series(records, name, index=0):
    return np.array([r[name][index] for r in records])


# ------------------------------------------------------------------ structure
def test_observer_ports_and_state_only_output():
    po = PassivityObserver(PassivityObserverConfig(time_step=T))
    assert [po.get_input_port(i).get_name() for i in range(po.num_input_ports())] == [
        "force",
        "velocity",
    ], "sampled accounting has no position input"
    assert po.get_observed_energy_output_port().get_name() == "observed_energy"
    assert not po.HasAnyDirectFeedthrough(), "the PO output must be state only"
    with pytest.raises(ValueError, match="zoh_exact"):
        po.get_position_input_port()
    exact = PassivityObserver(
        PassivityObserverConfig(time_step=T, accounting="zoh_exact")
    )
    assert exact.get_position_input_port().get_name() == "position"


def test_controller_held_output_has_no_feedthrough():
    pc = PassivityController(
        PassivityControllerConfig(time_step=T, accounting="zoh_exact")
    )
    names = [pc.get_output_port(i).get_name() for i in range(pc.num_output_ports())]
    assert names == ["modified_force", "observed_energy", "dissipation_coefficient"]
    assert not pc.HasAnyDirectFeedthrough(), "held PC outputs must be state only"


def test_controller_feedthrough_output_is_declared():
    pc = PassivityController(PassivityControllerConfig(time_step=T, held_output=False))
    out = pc.get_modified_output_port().get_index()
    for name in ("force", "velocity"):
        assert pc.HasDirectFeedthrough(pc.GetInputPort(name).get_index(), out)
    for name in ("observed_energy", "dissipation_coefficient"):
        assert not pc.HasDirectFeedthrough(pc.GetOutputPort(name).get_index())


def test_admittance_controller_modifies_velocity():
    pc = PassivityController(
        PassivityControllerConfig(time_step=T, causality="admittance")
    )
    assert pc.get_modified_output_port().get_name() == "modified_velocity"


def test_two_port_input_energy_does_not_depend_on_remote():
    port = TwoPortPassivityController(
        TwoPortPassivityControllerConfig(time_step=T, accounting="zoh_exact")
    )
    energy = port.get_input_energy_output_port().get_index()
    remote = port.get_remote_input_energy_input_port().get_index()
    assert not port.HasDirectFeedthrough(remote, energy), (
        "E_in must not feed through from the remote energy (no loop for N = 0)"
    )
    for name in ("force", "velocity", "position"):
        assert port.HasDirectFeedthrough(port.GetInputPort(name).get_index(), energy)
    for name in (
        "modified_force",
        "energy_flows",
        "observed_energy",
        "dissipation_coefficient",
    ):
        assert not port.HasDirectFeedthrough(port.GetOutputPort(name).get_index()), name


# ------------------------------------------------- one-step, hand-computed
def test_observer_energy_is_the_hand_computed_sum():
    # E(n) = -T sum_{k<=n} F(k) v(k) (Hannaford & Ryu 2002, f = -F): exact here
    force, velocity = [1.0, -2.0, 3.0, 0.5], [0.5, 0.25, -1.0, 2.0]
    after, _ = step_block(
        PassivityObserver(PassivityObserverConfig(time_step=T)),
        {"force": force, "velocity": velocity},
    )
    expected = -T * np.cumsum(np.multiply(force, velocity))
    np.testing.assert_array_equal(series(after, "observed_energy"), expected)
    assert expected.tolist() == [-T / 2, 0.0, 3 * T, 2 * T]


def test_observer_zoh_exact_with_damping_credit():
    # S(n) = S(n-1) - F(n-1) dx + b dx^2/T; E(n) = S(n) - T F v + b T v^2
    b = 0.5
    force, velocity, position = [2.0, -1.0, 4.0], [1.0, -0.5, 0.25], [0.0, T, T / 2]
    after, _ = step_block(
        PassivityObserver(PassivityObserverConfig(T, "zoh_exact", b)),
        {"force": force, "velocity": velocity, "position": position},
    )
    s = [0.0]
    for k in (1, 2):
        dx = position[k] - position[k - 1]
        s.append(s[-1] - force[k - 1] * dx + b * dx * dx / T)
    expected = [
        s[k] - T * force[k] * velocity[k] + b * T * velocity[k] ** 2 for k in range(3)
    ]
    np.testing.assert_array_equal(series(after, "observed_energy"), expected)


def test_controller_cancels_the_deficit_exactly():
    # tick 0: W = -T -> alpha = 1, F2 = 0, E = 0; tick 1: W = T > 0, inactive;
    # tick 2: W = -T -> alpha = T / (T * 0.25) = 4, F2 = 4 - 4 * 0.5 = 2, E = 0
    pc = PassivityController(PassivityControllerConfig(time_step=T))
    after, _ = step_block(pc, {"force": [1.0, 2.0, 4.0], "velocity": [1.0, -0.5, 0.5]})
    np.testing.assert_array_equal(
        series(after, "dissipation_coefficient"), [1.0, 0.0, 4.0]
    )
    np.testing.assert_array_equal(series(after, "modified_force"), [0.0, 2.0, 2.0])
    np.testing.assert_array_equal(series(after, "observed_energy"), [0.0, T, 0.0])


def test_controller_cap_leaves_the_rest_of_the_deficit():
    pc = PassivityController(
        PassivityControllerConfig(time_step=T, max_dissipation_coefficient=2.0)
    )
    after, _ = step_block(pc, {"force": [1.0, 2.0, 4.0], "velocity": [1.0, -0.5, 0.5]})
    # tick 0: alpha = min(1, 2) = 1; tick 2: alpha = min(4, 2) = 2, F2 = 3,
    # E = W + 2 T v^2 = -T + T/2
    np.testing.assert_array_equal(
        series(after, "dissipation_coefficient"), [1.0, 0.0, 2.0]
    )
    np.testing.assert_array_equal(series(after, "modified_force"), [0.0, 2.0, 3.0])
    np.testing.assert_array_equal(series(after, "observed_energy"), [0.0, T, -T / 2])


def test_controller_with_zero_cap_is_the_observer():
    force, velocity = [1.0, 2.0, 4.0], [1.0, -0.5, 0.5]
    pc, _ = step_block(
        PassivityController(
            PassivityControllerConfig(time_step=T, max_dissipation_coefficient=0.0)
        ),
        {"force": force, "velocity": velocity},
    )
    po, _ = step_block(
        PassivityObserver(PassivityObserverConfig(time_step=T)),
        {"force": force, "velocity": velocity},
    )
    np.testing.assert_array_equal(
        series(pc, "observed_energy"), series(po, "observed_energy")
    )
    np.testing.assert_array_equal(series(pc, "modified_force"), force)


def test_controller_cannot_act_at_zero_velocity():
    # ZOH-exact: the held F2(0) = 3 and a displacement of T give S(1) = -3 T,
    # but v(1) = 0, so no damper can dissipate it: alpha = 0, E = S < 0.
    pc = PassivityController(
        PassivityControllerConfig(
            time_step=T, accounting="zoh_exact", max_dissipation_coefficient=0.0
        )
    )
    after, _ = step_block(
        pc, {"force": [3.0, 1.0], "velocity": [0.0, 0.0], "position": [0.0, T]}
    )
    assert series(after, "observed_energy").tolist() == [0.0, -3 * T]
    pc = PassivityController(
        PassivityControllerConfig(time_step=T, accounting="zoh_exact")
    )
    after, _ = step_block(
        pc, {"force": [3.0, 1.0], "velocity": [0.0, 0.0], "position": [0.0, T]}
    )
    assert series(after, "dissipation_coefficient").tolist() == [0.0, 0.0]
    assert series(after, "observed_energy").tolist() == [0.0, -3 * T]


def test_zoh_exact_controller_charges_the_held_force():
    # tick 0: W = -T*1*1 -> alpha = 1, F2(0) = 0. tick 1 settles the interval
    # with the *held* F2(0) = 0, so S(1) = 0, then W = -T*2*1 -> alpha = 2.
    pc = PassivityController(
        PassivityControllerConfig(time_step=T, accounting="zoh_exact")
    )
    after, _ = step_block(
        pc, {"force": [1.0, 2.0], "velocity": [1.0, 1.0], "position": [0.0, 5 * T]}
    )
    np.testing.assert_array_equal(series(after, "dissipation_coefficient"), [1.0, 2.0])
    np.testing.assert_array_equal(series(after, "modified_force"), [0.0, 0.0])
    np.testing.assert_array_equal(series(after, "observed_energy"), [0.0, 0.0])


def test_admittance_controller_is_the_parallel_pc():
    # W = E(n-1) - T F v1; beta = -W / (T F^2); v2 = v1 - beta F
    pc = PassivityController(
        PassivityControllerConfig(time_step=T, causality="admittance")
    )
    after, _ = step_block(pc, {"force": [2.0, -1.0], "velocity": [0.5, 0.25]})
    # tick 0: W = -T -> beta = 1/4, v2 = 0.5 - 0.5 = 0, E = 0
    # tick 1: W = 0 + T/4 > 0 -> inactive
    np.testing.assert_array_equal(series(after, "dissipation_coefficient"), [0.25, 0.0])
    np.testing.assert_array_equal(series(after, "modified_velocity"), [0.0, 0.25])
    np.testing.assert_array_equal(series(after, "observed_energy"), [0.0, T / 4])


def test_feedthrough_output_equals_the_stored_force(rng):
    params = PassivityControllerConfig(time_step=T, held_output=False)
    samples = {"force": rng.normal(size=50), "velocity": rng.normal(size=50)}
    _, before = step_block(PassivityController(params), samples)
    held, _ = step_block(
        PassivityController(PassivityControllerConfig(time_step=T)), samples
    )
    np.testing.assert_array_equal(
        series(before, "modified_force"), series(held, "modified_force")
    )


def test_two_port_hand_computed():
    # port power p = -T F v. tick 0: R = 0, p = -T (outflow) -> W- = -T,
    # alpha = T / T = 1, F2 = 0, E_out = 0. tick 1: p = +T/2 (inflow),
    # E_in = T/2. tick 2: R = 2T, p = -T -> W- = 2T - 0 - T = T >= 0, inactive.
    port = TwoPortPassivityController(TwoPortPassivityControllerConfig(time_step=T))
    after, before = step_block(
        port,
        {
            "force": [1.0, 1.0, 2.0],
            "velocity": [1.0, -0.5, 0.5],
            "remote_input_energy": [0.0, 0.0, 2 * T],
        },
    )
    np.testing.assert_array_equal(
        series(after, "dissipation_coefficient"), [1.0, 0.0, 0.0]
    )
    np.testing.assert_array_equal(series(after, "modified_force"), [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(series(after, "energy_flows", 0), [0.0, T / 2, T / 2])
    np.testing.assert_array_equal(series(after, "energy_flows", 1), [0.0, 0.0, T])
    np.testing.assert_array_equal(series(after, "observed_energy"), [0.0, 0.0, T])
    # the feedthrough E_in at t_n is tick n's value
    np.testing.assert_array_equal(series(before, "input_energy"), [0.0, T / 2, T / 2])


def test_two_port_pc_reduces_outflow_at_most_to_zero():
    # ZOH-exact: the settled outflow S_out(1) = 4T exceeds R = T; the port
    # lets out T at tick 1, so the PC can only remove that T (alpha = 1) and
    # W(1) = R - S_out = -3T remains.
    port = TwoPortPassivityController(
        TwoPortPassivityControllerConfig(
            time_step=T, accounting="zoh_exact", max_dissipation_coefficient=0.0
        )
    )
    after, _ = step_block(
        port,
        {
            "force": [4.0, 1.0],
            "velocity": [0.0, 1.0],
            "position": [0.0, T],
            "remote_input_energy": [0.0, T],
        },
    )
    assert series(after, "energy_flows", 1).tolist() == [0.0, 5 * T]
    port = TwoPortPassivityController(
        TwoPortPassivityControllerConfig(time_step=T, accounting="zoh_exact")
    )
    after, _ = step_block(
        port,
        {
            "force": [4.0, 1.0],
            "velocity": [0.0, 1.0],
            "position": [0.0, T],
            "remote_input_energy": [0.0, T],
        },
    )
    assert series(after, "dissipation_coefficient").tolist() == [0.0, 1.0]
    assert series(after, "energy_flows", 1).tolist() == [0.0, 4 * T]
    assert series(after, "observed_energy").tolist() == [0.0, -3 * T]


def test_two_port_damping_credit_counts_as_input():
    port = TwoPortPassivityController(
        TwoPortPassivityControllerConfig(time_step=T, device_damping=2.0)
    )
    after, _ = step_block(
        port, {"force": [1.0], "velocity": [1.0], "remote_input_energy": [0.0]}
    )
    # p = -T * 1 * 1 + 2 T * 1 = T: inflow, the PC stays off
    assert series(after, "energy_flows", 0).tolist() == [T]
    assert series(after, "dissipation_coefficient").tolist() == [0.0]


# ----------------------------------------------- blocks against the batch runs
@pytest.mark.parametrize("accounting", ["sampled", "zoh_exact"])
def test_blocks_match_the_batch_recursions(rng, accounting):
    n = 300
    samples = {"force": rng.normal(size=n), "velocity": rng.normal(size=n) * 0.1}
    if accounting == "zoh_exact":
        samples["position"] = np.cumsum(rng.normal(size=n)) * 1e-3
    position = samples.get("position")
    po_params = PassivityObserverConfig(T, accounting, 0.3)
    after, _ = step_block(PassivityObserver(po_params), samples)
    run = run_passivity_observer(
        po_params, samples["force"], samples["velocity"], position
    )
    np.testing.assert_array_equal(series(after, "observed_energy"), run.observed_energy)
    pc_params = PassivityControllerConfig(
        T, accounting=accounting, device_damping=0.3, max_dissipation_coefficient=50.0
    )
    after, _ = step_block(PassivityController(pc_params), samples)
    run = run_passivity_controller(
        pc_params, samples["force"], samples["velocity"], position
    )
    np.testing.assert_array_equal(series(after, "observed_energy"), run.observed_energy)
    np.testing.assert_array_equal(
        series(after, "dissipation_coefficient"), run.dissipation_coefficient
    )
    np.testing.assert_array_equal(series(after, "modified_force"), run.modified)
    remote = np.cumsum(np.abs(rng.normal(size=n))) * 1e-4
    tp_params = TwoPortPassivityControllerConfig(T, accounting, 0.3, 80.0)
    after, _ = step_block(
        TwoPortPassivityController(tp_params),
        {**samples, "remote_input_energy": remote},
    )
    run = run_two_port_passivity_controller(
        tp_params, samples["force"], samples["velocity"], remote, position
    )
    for name, expected in (
        ("observed_energy", run.observed_energy),
        ("dissipation_coefficient", run.dissipation_coefficient),
        ("modified_force", run.modified_force),
    ):
        np.testing.assert_array_equal(series(after, name), expected)
    np.testing.assert_array_equal(series(after, "energy_flows", 0), run.input_energy)
    np.testing.assert_array_equal(series(after, "energy_flows", 1), run.output_energy)


def test_sampled_pc_keeps_energy_nonnegative(rng):
    # W(n) = E(n-1) - T F1 v; E = 0 when active (|E| <= 2 eps |W|, module
    # docstring: the subtraction is exact by Sterbenz), E = W >= 0 otherwise.
    n, step = 5000, 1e-3
    velocity = rng.normal(size=n)
    force = 0.3 * velocity + 0.5 * rng.normal(size=n)  # active on average
    run = run_passivity_controller(
        PassivityControllerConfig(time_step=step), force, velocity
    )
    # (T v) F: the block's operation order, so inactive ticks compare exactly
    w = np.concatenate([[0.0], run.observed_energy[:-1]]) - step * velocity * force
    active = run.dissipation_coefficient > 0
    assert active.sum() > n // 10, "the sequence must exercise the PC"
    np.testing.assert_array_equal(active, w < 0)
    np.testing.assert_array_equal(run.observed_energy[~active], w[~active])
    assert np.all(np.abs(run.observed_energy[active]) <= 2 * EPS * np.abs(w[active]))
    assert np.all(run.observed_energy >= -2 * EPS * np.abs(w))


def test_sampled_tdpn_keeps_observed_energy_nonnegative(rng):
    # R non-decreasing and alpha_max = inf => W(n) >= 0 (Ryu, Artigas &
    # Preusche 2010); round-off of the running sums: 4 eps max(R, E_out).
    n = 5000
    remote = np.cumsum(np.abs(rng.normal(size=n))) * 2e-4
    run = run_two_port_passivity_controller(
        TwoPortPassivityControllerConfig(time_step=1e-3),
        rng.normal(size=n),
        rng.normal(size=n),
        remote,
    )
    assert np.sum(run.dissipation_coefficient > 0) > n // 10
    tolerance = 4 * EPS * np.maximum(remote, run.output_energy)
    assert np.all(run.observed_energy >= -tolerance)
    assert np.all(run.output_energy <= remote + tolerance)
    assert np.all(np.diff(run.input_energy) >= 0.0)


def test_nonfinite_input_raises():
    pc = PassivityController(PassivityControllerConfig(time_step=T))
    context = pc.CreateDefaultContext()
    pc.get_force_input_port().FixValue(context, [math.nan])
    pc.get_velocity_input_port().FixValue(context, [1.0])
    with pytest.raises(ValueError, match="finite"):
        pc.EvalUniquePeriodicDiscreteUpdate(context)


# -------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "field, value, match",
    [
        ("time_step", 0.0, "time_step"),
        ("time_step", math.inf, "time_step"),
        ("accounting", "exact", "accounting"),
        ("causality", "hybrid", "causality"),
        ("device_damping", -1.0, "device_damping"),
        ("max_dissipation_coefficient", -1.0, "max_dissipation_coefficient"),
        ("max_dissipation_coefficient", math.nan, "max_dissipation_coefficient"),
    ],
)
def test_controller_params_are_validated(field, value, match):
    params = PassivityControllerConfig()
    setattr(params, field, value)
    with pytest.raises(ValueError, match=match):
        PassivityController(params)


def test_admittance_restrictions():
    with pytest.raises(ValueError, match="accounting"):
        PassivityController(
            PassivityControllerConfig(causality="admittance", accounting="zoh_exact")
        )
    with pytest.raises(ValueError, match="device_damping"):
        PassivityController(
            PassivityControllerConfig(causality="admittance", device_damping=1.0)
        )
    with pytest.raises(TypeError, match="held_output"):
        PassivityController(PassivityControllerConfig(held_output="yes"))


def test_observer_and_two_port_params_are_validated():
    with pytest.raises(ValueError, match="accounting"):
        PassivityObserver(PassivityObserverConfig(accounting="x"))
    with pytest.raises(ValueError, match="max_dissipation_coefficient"):
        TwoPortPassivityController(
            TwoPortPassivityControllerConfig(max_dissipation_coefficient=-0.5)
        )


def test_batch_runs_validate_sequences():
    params = PassivityControllerConfig(accounting="zoh_exact")
    with pytest.raises(ValueError, match="position is required"):
        run_passivity_controller(params, [1.0], [1.0])
    with pytest.raises(ValueError, match="one length"):
        run_passivity_controller(params, [1.0, 2.0], [1.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="finite"):
        run_passivity_controller(params, [1.0], [math.inf], [0.0])
    with pytest.raises(ValueError, match="shape"):
        run_passivity_controller(params, [1.0], [1.0], [0.0, 1.0])


# -------------------------------------------------------------- builders
def test_add_helpers_name_and_wire():
    b = DiagramBuilder()
    po = AddPassivityObserver(b, PassivityObserverConfig(), name="po")
    pc = AddPassivityController(b, PassivityControllerConfig(), name="pc")
    control = AddTwoPortPassivityControl(
        b,
        TwoPortPassivityControllerConfig(),
        TwoPortPassivityControllerConfig(),
        0.005,
        name="tdpn",
    )
    assert (po.get_name(), pc.get_name()) == ("po", "pc")
    assert control.delay_steps == 5
    assert control.master.get_name() == "tdpn_master"
    assert control.master_to_slave.get_name() == "tdpn_energy_master_to_slave"


def test_two_port_helper_rejects_mismatched_periods_and_delays():
    with pytest.raises(ValueError, match="time_step"):
        AddTwoPortPassivityControl(
            DiagramBuilder(),
            TwoPortPassivityControllerConfig(time_step=1e-3),
            TwoPortPassivityControllerConfig(time_step=2e-3),
            0.0,
        )
    with pytest.raises(ValueError, match="multiple"):
        AddTwoPortPassivityControl(
            DiagramBuilder(),
            TwoPortPassivityControllerConfig(),
            TwoPortPassivityControllerConfig(),
            0.0015,
        )


# --------------------------------------------------------- docstrings
@pytest.mark.parametrize(
    "module",
    [
        "teleop_drake.systems.passivity",
        "teleop_drake.systems.passivity_energy",
        "teleop_drake.systems.two_port_passivity",
        "teleop_drake.diagrams.haptic_passivity",
        "teleop_drake.diagrams.teleoperation_passivity",
    ],
)
def test_every_public_parameter_is_documented(module):
    # tests/test_docstrings.py's rule, for the passivity modules
    mod = importlib.import_module(module)
    assert mod.__doc__
    for name in mod.__all__:
        obj = getattr(mod, name)
        doc = inspect.getdoc(obj) or ""
        assert len(doc) > 20, f"{name} lacks a docstring"
        if not (inspect.isfunction(obj) or inspect.isclass(obj)):
            continue
        target = obj.__init__ if inspect.isclass(obj) else obj
        try:
            params = inspect.signature(target).parameters
        except (TypeError, ValueError):
            continue
        missing = [
            p for p in params if p not in {"self", "args", "kwargs"} and p not in doc
        ]
        assert not missing, f"{name}: parameters {missing} are not described"
