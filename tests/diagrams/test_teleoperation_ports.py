"""Named ports, user systems, any FourChannel, the continuous loop with a hand, bad input."""

import numpy as np
import pytest
from pydrake.systems.framework import (
    BasicVector,
    Diagram,
    InputPortSelection,
    LeafSystem,
)
from pydrake.systems.primitives import Linearize
from scipy.signal import cont2discrete

from teleop_drake.diagrams.graphviz import WriteDiagramGraphviz
from teleop_drake.diagrams.registry import DIAGRAMS
from teleop_drake.diagrams.simulation import simulate
from teleop_drake.diagrams.teleoperation import (
    ARCHITECTURES,
    EnvironmentConfig,
    IntentConfig,
    MakeTeleoperationDiagram,
    TeleoperationConfig,
    four_channel_architecture,
)
from teleop_drake.manipulator_models import (
    ManipulatorConfig,
    OperatorConfig,
    master_coefficients,
)
from teleop_drake.systems.controllers import controller_state_space
from teleop_drake.systems.ports import unnamed_ports
from teleop_drake.twoport import four_channel_network
from teleop_drake.twoport import fourchannel as fc

TF = fc.TransferFunction
PACKING = ("Multiplexer", "Demultiplexer", "MatrixGain")


def _configs():
    yield "wave_variable", TeleoperationConfig(architecture="wave_variable", delay=0.01)
    yield (
        "continuous",
        TeleoperationConfig(
            continuous_controller=True,
            environment=EnvironmentConfig(kind="linear", stiffness=100.0, damping=1.0),
        ),
    )
    yield (
        "hunt_crossley_python",
        TeleoperationConfig(
            delay=0.01,
            environment=EnvironmentConfig(
                kind="hunt_crossley",
                stiffness=1e3,
                damping=1e4,
                implementation="python",
            ),
        ),
    )


@pytest.mark.parametrize(
    "name",
    [n for n in DIAGRAMS if "teleoperation" in n]
    + ["two_port_toc"]
    + [n for n, _ in _configs()],
)
def test_no_default_port_names_and_no_packed_wiring(name):
    """Every block of the teleoperation diagram has named ports and none packs by index."""
    cfg = dict(_configs()).get(name)
    d, _ = (
        DIAGRAMS[name]() if cfg is None else MakeTeleoperationDiagram(cfg, duration=1.0)
    )
    for system in d.GetSystems():
        assert unnamed_ports(system) == [], (
            f"{system.get_name()}: {unnamed_ports(system)}"
        )
        kind = type(system).__name__
        assert not kind.startswith(PACKING), (
            f"{system.get_name()} is a {kind} at the top level"
        )
    assert unnamed_ports(d) == []  # the root's exported ports


def test_contact_graph_reads_like_the_signal_flow_sketch():
    """Operator → master → channel → slave controller → slave ↔ environment, by port name."""
    d, _ = DIAGRAMS["teleoperation_contact"]()
    edges = set()
    for system in d.GetSystems():
        for i in range(system.num_input_ports()):
            port = system.get_input_port(i)
            src = d.connection_map()[(system, port.get_index())]
            src_sys, src_port = src
            name = src_sys.get_output_port(src_port).get_name()
            edges.add(
                (
                    f"{src_sys.get_name()}.{name}",
                    f"{system.get_name()}.{port.get_name()}",
                )
            )
    for edge in [
        ("operator.intent", "master.intent"),
        ("master.hand_force", "delay_master_to_slave_force.u"),
        ("delay_master_to_slave_force.delayed_u", "slave_controller.remote_force"),
        ("slave_controller.command", "slave.command"),
        ("slave.position", "environment.position"),
        ("environment.force", "slave.environment_force"),
        ("slave.contact_force", "delay_slave_to_master_force.u"),
        (
            "delay_slave_to_master_position.delayed_u",
            "master_controller.remote_position",
        ),
        ("master_controller.command", "master.command"),
    ]:
        assert edge in edges, edge


def _run(cfg, duration=2.0, **systems):
    d, h = MakeTeleoperationDiagram(cfg, duration=duration, **systems)
    return simulate(d, h, duration), h


CONTACT = EnvironmentConfig(
    kind="kelvin_voigt", stiffness=2000.0, damping=5.0, wall_position=0.018
)


@pytest.mark.parametrize(
    "preset, builder, td",
    [
        ("delay_robust_toc_nonideal", fc.delay_robust_toc_nonideal, 0.1),
        ("position_position", fc.position_position, 0.0),
        ("toc", lambda *z: fc.transparency_optimized(*z, acceleration=True), 0.005),
    ],
)
def test_four_channel_equal_to_a_preset_is_bit_identical(preset, builder, td):
    base = TeleoperationConfig(architecture=preset, delay=td, environment=CONTACT)
    blocks = (
        TF.mass_damper(0.28, 0.27),
        TF.mass_damper(0.29, 0.38),
        TF.pd(*base.cm_gains),
        TF.pd(*base.cs_gains),
    )
    custom = TeleoperationConfig(
        architecture=builder(*blocks), delay=td, environment=CONTACT
    )
    a, _ha = _run(base)
    b, _hb = _run(custom)
    for field in ("t", "master", "slave", "environment_force", "commands"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))  # bitwise
    assert a.status == b.status == "completed"
    assert np.ptp(a.slave[0]) > 1e-3  # the run moved: the comparison is not of zeros


def test_hand_built_four_channel_in_both_domains():
    """The issue's user: position–force, master 0.5 kg, slave 2 kg, own PD gains."""
    zm, zs = TF.mass_damper(0.5, 1.0), TF.mass_damper(2.0, 3.0)
    arch = fc.force_position(zm, zs, TF.pd(8.0, 60.0), TF.pd(20.0, 300.0))
    cfg = TeleoperationConfig(
        architecture=arch,
        master=ManipulatorConfig(0.5, 1.0),
        slave=ManipulatorConfig(2.0, 3.0),
        delay=0.01,
    )
    res, h = _run(cfg)
    assert res.status == "completed" and np.ptp(res.master[0]) > 1e-3
    filtered = four_channel_architecture(cfg)
    assert (
        filtered is not arch
        and h.architecture.c1.num.tolist() == filtered.c1.num.tolist()
    )
    assert np.all(np.isfinite(four_channel_network(np.logspace(-1, 2, 5), filtered).h))
    with pytest.raises(ValueError, match="architecture.zm"):
        MakeTeleoperationDiagram(TeleoperationConfig(architecture=arch), duration=1.0)
    with pytest.raises(ValueError, match="architecture.delay"):
        MakeTeleoperationDiagram(
            TeleoperationConfig(
                architecture=arch.with_delay(0.2),
                master=cfg.master,
                slave=cfg.slave,
                delay=0.01,
            )
        )


class PositionPosition(LeafSystem):
    """A user's sampled P–P law: ``command[k+1] = kp (remote_position − position)``."""

    def __init__(self, kp, time_step):
        super().__init__()
        self._kp = kp
        self._x = self.DeclareVectorInputPort("position", 1)
        self._xr = self.DeclareVectorInputPort("remote_position", 1)
        state = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(time_step, 0.0, self.Update)
        self.DeclareStateOutputPort("command", state)

    def Update(self, context, discrete_state):
        error = self._xr.Eval(context)[0] - self._x.Eval(context)[0]
        discrete_state.get_mutable_vector().SetAtIndex(0, self._kp * error)


class Spring(LeafSystem):
    """A user's environment, ``force = -K position``."""

    def __init__(self, stiffness):
        super().__init__()
        self._k = stiffness
        self._x = self.DeclareVectorInputPort("position", 1)
        self.DeclareVectorOutputPort("force", 1, self.CalcForce)

    def CalcForce(self, context, output):
        output.SetAtIndex(0, -self._k * self._x.Eval(context)[0])


class Hand(LeafSystem):
    """A user's massless operator, ``force = F0 - b velocity - k position``."""

    def __init__(self, force, damping, stiffness):
        super().__init__()
        self._p = (force, damping, stiffness)
        self._x = self.DeclareVectorInputPort("position", 1)
        self._v = self.DeclareVectorInputPort("velocity", 1)
        self.DeclareVectorOutputPort("force", BasicVector(1), self.CalcForce)

    def CalcForce(self, context, output):
        f, b, k = self._p
        output.SetAtIndex(
            0, f - b * self._v.Eval(context)[0] - k * self._x.Eval(context)[0]
        )


def test_user_controller_environment_and_operator_replace_the_built_in_blocks():
    """A user P–P, spring and hand reproduce the same law built in (round-off only).

    The built-in side: a FourChannel with ``Cm = Cs = kp/s`` (P on position),
    ``C1 = Cs``, ``C4 = -Cm``; a ``linear`` spring; the hand as
    ``OperatorConfig(0, b, k)`` with ``F_ext = F0``. Both integrate the same
    equations with the same steps, so 1e-9 relative bounds round-off.
    """
    kp, K, (F0, bh, kh), T = 150.0, 400.0, (0.8, 3.0, 50.0), 1e-3
    pd = TF([kp], [1.0, 0.0])
    arch = fc.FourChannel(
        TF.mass_damper(0.28, 0.27), TF.mass_damper(0.29, 0.38), pd, pd, c1=pd, c4=-pd
    )
    builtin = TeleoperationConfig(
        architecture=arch,
        delay=0.01,
        intent=None,
        external_force=F0,
        operator=OperatorConfig(0.0, bh, kh),
        discretisation="zoh",
        environment=EnvironmentConfig(kind="linear", stiffness=K),
    )
    ref, _ = _run(builtin)
    user, h = _run(
        TeleoperationConfig(delay=0.01),
        master_controller=PositionPosition(kp, T),
        slave_controller=PositionPosition(kp, T),
        environment=Spring(K),
        operator=Hand(F0, bh, kh),
    )
    assert h.architecture is None and h.operator.get_name() == "operator"
    scale = np.abs(ref.slave[0]).max()
    assert scale > 1e-3
    for a, b in (
        (ref.master[:2], user.master[:2]),
        (ref.slave, user.slave),
        (ref.commands, user.commands),
    ):
        assert np.max(np.abs(a - b)) < 1e-9 * max(scale, np.abs(a).max())


def test_user_systems_outside_the_contract_are_rejected():
    class Odd(PositionPosition):
        def __init__(self):
            super().__init__(1.0, 1e-3)
            self.DeclareVectorInputPort("acceleration", 1)

    cfg = TeleoperationConfig()
    with pytest.raises(ValueError, match="'acceleration'"):
        MakeTeleoperationDiagram(
            cfg, master_controller=Odd(), slave_controller=PositionPosition(1.0, 1e-3)
        )
    with pytest.raises(ValueError, match="both master_controller and slave_controller"):
        MakeTeleoperationDiagram(cfg, master_controller=PositionPosition(1.0, 1e-3))
    with pytest.raises(ValueError, match="output port 'force'"):
        MakeTeleoperationDiagram(cfg, environment=PositionPosition(1.0, 1e-3))


@pytest.mark.parametrize("arch", sorted(ARCHITECTURES))
def test_continuous_loop_with_a_holding_hand_matches_the_two_port(arch):
    """``Linearize`` of operator–master–slave–environment vs ``Vh/F_ext = 1/(Zh + Zin)``.

    ``Zin = h11 - h12 h21 Ze / (1 + h22 Ze)`` with ``Ze = B + K/s`` (eq. (2.8)
    terminated by the environment) and ``Zh = mh s + bh + kh/s`` (eq. (2.1)).
    Normalised residual 1e-6, as the two-port linearisation test (measured ≤ 3e-11).
    """
    K, B = 300.0, 2.0
    op = OperatorConfig(0.5, 5.0, 200.0)
    cfg = TeleoperationConfig(
        architecture=arch,
        continuous_controller=True,
        intent=None,
        operator=op,
        environment=EnvironmentConfig(kind="linear", stiffness=K, damping=B),
    )
    d, h = MakeTeleoperationDiagram(cfg, duration=1.0)
    ctx = d.CreateDefaultContext()
    lin = Linearize(
        d,
        ctx,
        input_port_index=InputPortSelection.kNoInput,
        output_port_index=d.GetOutputPort("master_state_and_force").get_index(),
    )
    # B column of F_ext: the loop is linear, so xdot(x = 0, F_ext = 1) is it exactly
    source = h.operator.GetSubsystemByName("external_force")
    source.get_mutable_source_value(
        source.GetMyMutableContextFromRoot(ctx)
    ).SetFromVector([1.0])
    b_col = d.EvalTimeDerivatives(ctx).CopyToVector()
    w = np.logspace(-1, 3, 41)
    n = lin.A().shape[0]
    vh = np.array(
        [lin.C()[1] @ np.linalg.solve(1j * wk * np.eye(n) - lin.A(), b_col) for wk in w]
    )
    H = four_channel_network(w, h.architecture).h
    s = 1j * w
    ze = B + K / s
    zin = H[:, 0, 0] - H[:, 0, 1] * H[:, 1, 0] * ze / (1 + H[:, 1, 1] * ze)
    zh = op.mass * s + op.damping + op.stiffness / s
    residual = np.abs(vh * (zh + zin) - 1) / (
        1 + np.abs(vh) * (np.abs(zh) + np.abs(zin))
    )
    assert np.max(residual) < 1e-6


def test_continuous_biproper_force_channel_with_a_hand_is_refused():
    cfg = TeleoperationConfig(continuous_controller=True, force_filter_tau=0.0)
    with pytest.raises(ValueError, match="strictly proper C6"):
        MakeTeleoperationDiagram(cfg, duration=1.0)


def _sampled_spectral_radius(cfg):
    """Spectral radius of the exact sampled loop at Td = 0, free motion, grasped handle.

    Plants by exact ZOH, controllers by ``cfg.discretisation`` with the
    sampled output, the hand force sensor reading the held command (the
    recursion of ``test_teleoperation.exact_recursion``).
    """
    arch, T = four_channel_architecture(cfg), cfg.time_step
    Am, Bm, row = master_coefficients(cfg.master, cfg.operator)
    Adm, Bdm, *_ = cont2discrete((Am, Bm, np.eye(2), np.zeros((2, 4))), T, "zoh")
    ms, bs = cfg.slave.mass, cfg.slave.damping
    Ads, Bds, *_ = cont2discrete(
        (
            np.array([[0, 1], [0, -bs / ms]]),
            np.array([[0], [1 / ms]]),
            np.eye(2),
            np.zeros((2, 1)),
        ),
        T,
        "zoh",
    )
    ctl = [
        cont2discrete(controller_state_space(arch, s), T, method=cfg.discretisation)[:4]
        for s in ("master", "slave")
    ]
    nm, ns = ctl[0][0].shape[0], ctl[1][0].shape[0]
    n = 6 + nm + ns
    ym, ys = n - 2, n - 1
    local_m, local_s = np.zeros((2, n)), np.zeros((2, n))
    local_m[0, 0], local_m[1, :2], local_m[1, ym] = 1.0, row[:2], row[2]
    local_s[0, 2] = 1.0
    Z = np.zeros((n, n))
    for (a, b, c, d), u, i0, k, y in (
        (ctl[0], np.vstack([local_m, local_s]), 4, nm, ym),
        (ctl[1], np.vstack([local_s, local_m]), 4 + nm, ns, ys),
    ):
        Z[y] = d[0] @ u
        Z[y, i0 : i0 + k] += c[0]
        Z[i0 : i0 + k] = b @ u
        Z[i0 : i0 + k, i0 : i0 + k] += a
    Z[:2] = np.outer(Bdm[:, 0], Z[ym])
    Z[:2, :2] += Adm
    Z[2:4] = np.outer(Bds[:, 0], Z[ys])
    Z[2:4, 2:4] += Ads
    return np.max(np.abs(np.linalg.eigvals(Z)))


def test_force_channels_are_strictly_proper_with_a_force_filter():
    """τf > 0: no force block keeps a high-frequency gain (the ideal law's C6 had mm/τf = 140)."""
    for name in ARCHITECTURES:
        arch = four_channel_architecture(TeleoperationConfig(architecture=name))
        for block in ("c2", "c3", "c5", "c6"):
            g = getattr(arch, block)
            assert not np.any(g.num) or g.num.size < g.den.size, (name, block)


@pytest.mark.parametrize(
    "hand_mass, filter_tau, stable", [(0.5, 2e-3, False), (0.05, 2e-2, True)]
)
def test_ideal_delay_robust_toc_simulates_as_the_exact_sampled_loop_predicts(
    hand_mass, filter_tau, stable
):
    """The ideal law (5.9)+(5.14): Drake's verdict is the exact sampled loop's.

    With the default 0.5 kg hand the continuous loop is stable but the
    sampled one is not: the hand makes ``Fh`` respond to the held ``um``
    within one sample and the force channels' gain at the sampling rate
    exceeds 1 (see the report); with a 50 g hand and a 20 ms filter the
    sampled loop is stable (ρ = 1 only from the integrators of ``kp/s``), and
    so is the simulation. Margins: ρ is 13 vs 1 + 1e-9.
    """
    cfg = TeleoperationConfig(
        architecture="delay_robust_toc",
        filter_tau=filter_tau,
        operator=OperatorConfig(mass=hand_mass),
        intent=IntentConfig(0.025, 0.5),
    )
    rho = _sampled_spectral_radius(cfg)
    assert (rho < 1 + 1e-9) == stable
    res, _ = _run(cfg, duration=4.0)
    assert res.status == ("completed" if stable else "unstable")
    if stable:
        assert np.abs(res.master[0]).max() < 0.05


def test_bad_input_is_a_value_error_naming_the_parameter():
    bad = {
        "environment.stiffness": {
            "environment": EnvironmentConfig(kind="linear", stiffness=np.nan)
        },
        "environment.damping": {
            "environment": EnvironmentConfig(kind="linear", damping=np.nan)
        },
        "intent.amplitude": {"intent": IntentConfig(amplitude=np.nan)},
        "intent.operating_points": {
            "intent": IntentConfig(operating_points=[0.0, np.nan])
        },
        "external_force": {"external_force": np.nan},
        "cm_gains": {"cm_gains": (np.nan, 1.0)},
    }
    for name, kw in [
        *bad.items(),
        (
            "environment.damping",
            {"environment": EnvironmentConfig(kind="kelvin_voigt", damping=np.nan)},
        ),
        (
            "environment.stiffness",
            {
                "environment": EnvironmentConfig(
                    kind="hunt_crossley", stiffness=np.nan, implementation="python"
                )
            },
        ),
    ]:
        with pytest.raises(ValueError, match=name.replace(".", r"\.")):
            MakeTeleoperationDiagram(TeleoperationConfig(**kw), duration=1.0)
    for duration in (-1.0, 0.0, np.nan, np.inf):
        with pytest.raises(ValueError, match="duration"):
            MakeTeleoperationDiagram(TeleoperationConfig(), duration=duration)
    with pytest.raises(TypeError, match="cfg must be a TeleoperationConfig"):
        MakeTeleoperationDiagram(None)


def test_named_blocks_are_diagrams_with_the_contract_ports():
    _d, h = MakeTeleoperationDiagram(TeleoperationConfig(), duration=1.0)
    for system, inputs, outputs in (
        (
            h.master_controller,
            ["position", "force", "remote_position", "remote_force"],
            ["command"],
        ),
        (h.environment, ["position", "velocity"], ["force"]),
        (
            h.slave,
            ["command", "environment_force"],
            ["position", "velocity", "state", "contact_force"],
        ),
    ):
        assert isinstance(system, Diagram)
        assert [
            system.get_input_port(i).get_name() for i in range(system.num_input_ports())
        ] == inputs
        assert [
            system.get_output_port(i).get_name()
            for i in range(system.num_output_ports())
        ] == outputs


def test_graph_hides_loggers_and_what_only_fed_them(tmp_path):
    d, _ = DIAGRAMS["teleoperation_contact"]()
    (path,) = WriteDiagramGraphviz(d, tmp_path / "contact.dot")
    text = path.read_text()
    full = d.GetGraphvizString(max_depth=1)
    assert text.startswith("digraph") and "rankdir=LR" in text
    assert "<B>VectorLogSink</B>" in full and "<B>VectorLogSink</B>" not in text
    assert "name=commands" in full and "name=commands" not in text  # fed only a logger
    assert (
        text.count(" -> ") == full.count(" -> ") - 6
    )  # 4 into loggers, 2 into commands
    for name in (
        "operator",
        "master",
        "master_controller",
        "delay_master_to_slave_force",
        "slave_controller",
        "slave",
        "environment",
    ):
        assert f"name={name}\n" in text
    (path,) = WriteDiagramGraphviz(d, tmp_path / "all.dot", hide=())
    assert path.read_text() == full
