"""Contact environments: Kelvin–Voigt (7.16) and Hunt–Crossley (7.26), thesis ch. 7.

Structure (ports, feedthrough, parameters, scalar conversion), agreement of
the Python blocks, the plain functions and the C++ ``SymbolicVectorSystem``
on a grid of ``(x, v)``, sign conventions, the no-pulling clamp, validation,
``Linearize`` against the closed-form Jacobian, and stability of the
"steel" stand-in for a 0.29 kg slave at 1 kHz (eq. (5.24), §5.7.2).
"""

import numpy as np
import pytest
import scipy.linalg
from pydrake.systems.analysis import (
    ApplySimulatorConfig,
    DiscreteTimeApproximation,
    Simulator,
    SimulatorConfig,
)
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Linearize,
    LinearSystem,
    Multiplexer,
)

from teleop_drake.systems.environments import (
    HuntCrossleyConfig,
    HuntCrossleyEnvironment,
    KelvinVoigtConfig,
    KelvinVoigtEnvironment,
    MakeSymbolicHuntCrossleyEnvironment,
    MakeSymbolicKelvinVoigtEnvironment,
    SetSymbolicEnvironmentParameters,
    hunt_crossley_force,
    kelvin_voigt_force,
)

T = 1e-3  # s, the thesis's 1 kHz loop (§5.7.1)
SLAVE_MASS = 0.29  # kg, Zs = 0.29 s + 0.38 (eq. (5.24))
SLAVE_DAMPING = 0.38  # N·s/m

KV = KelvinVoigtConfig(stiffness=2.0e3, damping=15.0, wall_position=0.01)
HC = HuntCrossleyConfig(
    stiffness=3.0e3, damping=2.0e3, exponent=1.5, wall_position=0.01
)
LAWS = [
    (
        "kelvin_voigt",
        KelvinVoigtEnvironment,
        KV,
        kelvin_voigt_force,
        MakeSymbolicKelvinVoigtEnvironment,
    ),
    (
        "hunt_crossley",
        HuntCrossleyEnvironment,
        HC,
        hunt_crossley_force,
        MakeSymbolicHuntCrossleyEnvironment,
    ),
]
# Positions straddle the wall at 10 mm (including x = x_wall exactly);
# velocities include a fast retreat, where the unclamped laws pull.
GRID_X = np.array([-0.02, 0.0, 0.0099, 0.01, 0.0101, 0.012, 0.02, 0.05])
GRID_V = np.array([-5.0, -0.5, -1e-3, 0.0, 1e-3, 0.5, 5.0])


def _force(system, context, x, v):
    system.get_input_port(0).FixValue(context, [x, v])
    return system.get_output_port(0).Eval(context)[0]


@pytest.mark.parametrize("name, cls, params, func, make_symbolic", LAWS)
def test_structure(name, cls, params, func, make_symbolic):
    system = cls(params)
    assert system.num_input_ports() == 1 and system.num_output_ports() == 1
    assert system.get_state_input_port().get_name() == "state"
    assert system.get_state_input_port().size() == 2
    assert system.get_force_output_port().get_name() == "force"
    assert system.get_force_output_port().size() == 1
    assert system.HasDirectFeedthrough(0, 0), "force depends on the state input"
    assert system.num_continuous_states() == 0
    assert system.num_discrete_state_groups() == 0
    assert system.num_numeric_parameter_groups() == 1
    assert system.ToAutoDiffXd() is not None, "needed by Linearize"
    context = system.CreateDefaultContext()
    assert system.GetParameters(context) == params
    symbolic = make_symbolic()
    assert symbolic.num_continuous_states() == 1, "the documented dummy state"
    assert symbolic.HasDirectFeedthrough(0, 0)


@pytest.mark.parametrize("no_pulling", [False, True])
@pytest.mark.parametrize("name, cls, params, func, make_symbolic", LAWS)
def test_python_symbolic_and_function_agree_on_grid(
    name, cls, params, func, make_symbolic, no_pulling
):
    python_system = cls(params, no_pulling=no_pulling)
    python_context = python_system.CreateDefaultContext()
    symbolic = make_symbolic(no_pulling=no_pulling)
    symbolic_context = symbolic.CreateDefaultContext()
    SetSymbolicEnvironmentParameters(symbolic, symbolic_context, params)
    xx, vv = np.meshgrid(GRID_X, GRID_V, indexing="ij")
    expected = func(xx, vv, params, no_pulling=no_pulling)
    for (i, j), x in np.ndenumerate(xx):
        v = vv[i, j]
        # Same closed form in three codes; pow vs exp(n ln δ) differ by ULPs.
        f_py = _force(python_system, python_context, x, v)
        f_sym = _force(symbolic, symbolic_context, x, v)
        assert f_py == pytest.approx(expected[i, j], rel=1e-12, abs=1e-15)
        assert f_sym == pytest.approx(expected[i, j], rel=1e-12, abs=1e-15)


def test_kelvin_voigt_closed_form_and_signs():
    # (7.16): F_thesis = K δ + B δ̇ for δ > 0; the port gives −F_thesis.
    system = KelvinVoigtEnvironment(KV)
    context = system.CreateDefaultContext()
    delta, v = 2e-3, 0.1
    assert _force(system, context, KV.wall_position + delta, v) == pytest.approx(
        -(KV.stiffness * delta + KV.damping * v), rel=1e-14
    )
    assert _force(system, context, KV.wall_position + delta, 0.0) < 0, "pushes out"
    assert _force(system, context, KV.wall_position - 1e-3, 3.0) == 0.0
    assert _force(system, context, KV.wall_position, 3.0) == 0.0, "δ = 0 is free"
    # A fast retreat makes (7.16) as printed pull (F > 0 on the slave) ...
    assert _force(system, context, KV.wall_position + delta, -1.0) > 0
    # ... and the clamp removes exactly that.
    clamped = KelvinVoigtEnvironment(KV, no_pulling=True)
    clamped_context = clamped.CreateDefaultContext()
    assert _force(clamped, clamped_context, KV.wall_position + delta, -1.0) == 0.0
    assert _force(clamped, clamped_context, KV.wall_position + delta, v) == (
        _force(system, context, KV.wall_position + delta, v)
    )


def test_hunt_crossley_closed_form_and_signs():
    # (7.26): F_thesis = Kc δⁿ + Bc δⁿ δ̇ for δ > 0.
    system = HuntCrossleyEnvironment(HC)
    context = system.CreateDefaultContext()
    delta, v = 2e-3, 0.1
    expected = -(HC.stiffness + HC.damping * v) * delta**HC.exponent
    assert _force(system, context, HC.wall_position + delta, v) == pytest.approx(
        expected, rel=1e-14
    )
    # Continuous at first touch (n > 0), unlike Kelvin–Voigt.
    assert abs(_force(system, context, HC.wall_position + 1e-12, 1.0)) < 1e-12
    # Pulls only for δ̇ < −Kc/Bc = −1.5 m/s; the clamp removes it.
    assert _force(system, context, HC.wall_position + delta, -1.0) < 0
    assert _force(system, context, HC.wall_position + delta, -2.0) > 0
    clamped = HuntCrossleyEnvironment(HC, no_pulling=True)
    assert (
        _force(clamped, clamped.CreateDefaultContext(), HC.wall_position + delta, -2.0)
        == 0.0
    )


@pytest.mark.parametrize("name, cls, params, func, make_symbolic", LAWS)
def test_parameters_live_in_the_context(name, cls, params, func, make_symbolic):
    system = cls(params)
    context_a = system.CreateDefaultContext()
    context_b = system.CreateDefaultContext()
    stiffer = type(params)(
        **{**params.__dict__, "stiffness": 2 * params.stiffness, "damping": 0.0}
    )
    system.SetParameters(context_b, stiffer)
    x = params.wall_position + 1e-3
    f_a = _force(system, context_a, x, 0.0)
    f_b = _force(system, context_b, x, 0.0)
    # One system, two contexts: the stiffness doubles the static force.
    assert f_b == pytest.approx(2 * f_a, rel=1e-14)
    assert system.GetParameters(context_b) == stiffer
    # Moving the wall past the slave removes the contact.
    moved = type(params)(**{**params.__dict__, "wall_position": x + 1e-3})
    system.SetParameters(context_b, moved)
    assert _force(system, context_b, x, 0.0) == 0.0


@pytest.mark.parametrize(
    "params, field",
    [
        (KelvinVoigtConfig(stiffness=-1.0), "stiffness"),
        (KelvinVoigtConfig(damping=-0.1), "damping"),
        (KelvinVoigtConfig(wall_position=np.nan), "wall_position"),
        (KelvinVoigtConfig(stiffness=np.inf), "stiffness"),
        (HuntCrossleyConfig(exponent=0.0), "exponent"),
        (HuntCrossleyConfig(exponent=-1.0), "exponent"),
        (HuntCrossleyConfig(damping=-1.0), "damping"),
        (HuntCrossleyConfig(stiffness="1e3"), "stiffness"),
    ],
)
def test_validation_names_the_parameter(params, field):
    cls = (
        KelvinVoigtEnvironment
        if isinstance(params, KelvinVoigtConfig)
        else HuntCrossleyEnvironment
    )
    with pytest.raises(ValueError, match=field):
        cls(params)
    good = cls()
    with pytest.raises(ValueError, match=field):
        good.SetParameters(good.CreateDefaultContext(), params)


def test_wrong_params_type_is_rejected():
    with pytest.raises(TypeError, match="KelvinVoigtConfig"):
        KelvinVoigtEnvironment(HuntCrossleyConfig())
    system = HuntCrossleyEnvironment()
    with pytest.raises(TypeError, match="HuntCrossleyConfig"):
        system.SetParameters(system.CreateDefaultContext(), KelvinVoigtConfig())
    symbolic = MakeSymbolicKelvinVoigtEnvironment()
    with pytest.raises(ValueError, match="parameters"):
        SetSymbolicEnvironmentParameters(
            symbolic, symbolic.CreateDefaultContext(), HuntCrossleyConfig()
        )


@pytest.mark.parametrize(
    "make_symbolic",
    [MakeSymbolicKelvinVoigtEnvironment, MakeSymbolicHuntCrossleyEnvironment],
)
def test_symbolic_default_parameters_give_nan_force(make_symbolic):
    # Documented pitfall: SymbolicVectorSystem parameters default to NaN; the
    # law propagates NaN rather than a silent zero force (NaN > 0 is False).
    symbolic = make_symbolic()
    context = symbolic.CreateDefaultContext()
    assert np.isnan(context.get_numeric_parameter(0).CopyToVector()).all()
    for x in (-0.1, 0.1):
        assert np.isnan(_force(symbolic, context, x, 0.0))


def test_linearize_matches_closed_form_jacobian():
    # In contact, ∂F/∂[x, v] = [−K, −B] (7.16) and
    # [−n δ^(n−1)(Kc + Bc v), −Bc δⁿ] (7.26); ULP-level via AutoDiffXd.
    delta, v = 2e-3, 0.1
    for system, params, jacobian in [
        (KelvinVoigtEnvironment(KV), KV, [-KV.stiffness, -KV.damping]),
        (
            HuntCrossleyEnvironment(HC),
            HC,
            [
                -HC.exponent
                * delta ** (HC.exponent - 1)
                * (HC.stiffness + HC.damping * v),
                -HC.damping * delta**HC.exponent,
            ],
        ),
    ]:
        context = system.CreateDefaultContext()
        system.get_input_port(0).FixValue(context, [params.wall_position + delta, v])
        linear = Linearize(system, context, equilibrium_check_tolerance=np.inf)
        np.testing.assert_allclose(linear.D(), [jacobian], rtol=1e-12)


def _spectral_radius_sampled(stiffness, damping):
    """In-contact loop: exact-ZOH slave, wall [x, v] sampled at T (a discrete plant)."""
    a = np.array([[0.0, 1.0], [0.0, -SLAVE_DAMPING / SLAVE_MASS]])
    b = np.array([[0.0], [1.0 / SLAVE_MASS]])
    m = scipy.linalg.expm(np.block([[a, b], [np.zeros((1, 3))]]) * T)
    return max(abs(np.linalg.eigvals(m[:2, :2] - m[:2, 2:] @ [[stiffness, damping]])))


def _spectral_radius_runge_kutta(stiffness, damping, order):
    """In-contact loop inside a continuous plant, explicit RK of ``order`` at h = T."""
    a = np.array(
        [[0.0, 1.0], [-stiffness / SLAVE_MASS, -(SLAVE_DAMPING + damping) / SLAVE_MASS]]
    )
    z = np.linalg.eigvals(a * T)
    amplification = sum(z**k / np.prod(np.arange(1, k + 1)) for k in range(order + 1))
    return max(abs(amplification))


def test_steel_is_stable_at_one_kilohertz_in_every_wiring():
    steel = KelvinVoigtConfig.steel()
    assert steel.stiffness == 1e5 and steel.wall_position == 0.018  # §5.7.2: 18 mm
    radii = [_spectral_radius_sampled(steel.stiffness, steel.damping)] + [
        _spectral_radius_runge_kutta(steel.stiffness, steel.damping, order)
        for order in (1, 2, 3)
    ]
    # The docstring's numbers, printed to 2 digits: 0.81, 0.91, 0.75, 0.77.
    np.testing.assert_allclose(radii, [0.81, 0.91, 0.75, 0.77], atol=0.006)
    # Without damping the sampled wall and explicit Euler are unstable.
    assert _spectral_radius_sampled(steel.stiffness, 0.0) > 1
    assert _spectral_radius_runge_kutta(steel.stiffness, 0.0, 1) > 1


@pytest.mark.parametrize(
    "wiring", ["continuous_rk3", "continuous_euler", "discrete_plant"]
)
def test_steel_contact_settles_under_a_steady_push(wiring):
    # Slave at rest at x = 0 pushed by 1 N into the steel at 18 mm. It hits at
    # ~0.36 m/s and must come to rest at δ = F/K = 10 µm. A spectral radius
    # ≤ 0.91 leaves after 1 s a residue below 0.91**800 ≈ 1e-33 of the impact
    # transient, so the tolerances are set by round-off.
    steel = KelvinVoigtConfig.steel()
    push = 1.0  # N
    a = [[0.0, 1.0], [0.0, -SLAVE_DAMPING / SLAVE_MASS]]
    b = [[0.0, 0.0], [1.0 / SLAVE_MASS, 1.0 / SLAVE_MASS]]
    slave = LinearSystem(a, b, np.eye(2), np.zeros((2, 2)))
    if wiring == "discrete_plant":
        slave = DiscreteTimeApproximation(slave, T)
    builder = DiagramBuilder()
    plant = builder.AddSystem(slave)
    environment = builder.AddSystem(KelvinVoigtEnvironment(steel, no_pulling=True))
    source = builder.AddSystem(ConstantVectorSource([push]))
    mux = builder.AddSystem(Multiplexer([1, 1]))
    builder.Connect(source.get_output_port(), mux.get_input_port(0))
    builder.Connect(environment.get_force_output_port(), mux.get_input_port(1))
    builder.Connect(mux.get_output_port(), plant.get_input_port())
    builder.Connect(plant.get_output_port(), environment.get_state_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    if wiring != "discrete_plant":
        scheme = "runge_kutta3" if wiring == "continuous_rk3" else "explicit_euler"
        ApplySimulatorConfig(
            SimulatorConfig(
                integration_scheme=scheme, max_step_size=T, use_error_control=False
            ),
            simulator,
        )
    simulator.AdvanceTo(1.2)
    context = plant.GetMyContextFromRoot(simulator.get_context())
    state = (
        context.get_discrete_state_vector()
        if wiring == "discrete_plant"
        else context.get_continuous_state_vector()
    ).CopyToVector()
    penetration = state[0] - steel.wall_position
    assert penetration == pytest.approx(push / steel.stiffness, rel=1e-6)
    assert abs(state[1]) < 1e-9
