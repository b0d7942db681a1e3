"""The four-channel controller realisation: filtering, state space, discrete sampled output."""

import numpy as np
import pytest
from scipy.signal import cont2discrete

from teleop_drake.systems.controllers import (
    MakeFourChannelController,
    controller_state_space,
    filtered_architecture,
)
from teleop_drake.twoport import TransferFunction as T
from teleop_drake.twoport import delay_robust_toc_nonideal, transparency_optimized


@pytest.fixture
def toc():
    return transparency_optimized(
        T.mass_damper(0.7), T.mass_damper(0.5), T.pd(29.4, 630), T.pd(1300, 25000)
    )


def test_filtering_only_where_needed(toc):
    f = filtered_architecture(toc, 1e-3)
    s = 1j * np.logspace(-1, 3, 9)
    # PD on position (kd s + kp) is improper by one: one filter pole at -1/τ
    np.testing.assert_allclose(f.cm(s), toc.cm(s) / (1e-3 * s + 1), rtol=1e-12)
    # C1 = Zs + Cs = 0.5 s + 1300 + 25000/s: on position improper by two
    np.testing.assert_allclose(f.c1(s), toc.c1(s) / (1e-3 * s + 1) ** 2, rtol=1e-12)
    # C2 = 1 is a proper force gain: untouched
    np.testing.assert_allclose(f.c2(s), toc.c2(s), rtol=0)
    g = filtered_architecture(toc, 1e-3, force_tau=5e-3)
    np.testing.assert_allclose(g.c2(s), 1 / (5e-3 * s + 1), rtol=1e-12)


@pytest.mark.parametrize("side", ["master", "slave"])
def test_state_space_reproduces_the_blocks(toc, side):
    """Each input column of (A, B, C, D) is the signed block times s for positions."""
    f = filtered_architecture(toc, 2e-3)
    A, B, C, D = controller_state_space(f, side)
    s = 1j * np.logspace(-1, 3, 7)
    resp = np.array(
        [C @ np.linalg.solve(sk * np.eye(A.shape[0]) - A, B) + D for sk in s]
    )[:, 0]
    if side == "master":
        expected = [-f.cm(s) * s, f.c6(s), -f.c4(s) * s, -f.c2(s)]
    else:
        expected = [-f.cs(s) * s, -f.c5(s), f.c1(s) * s, f.c3(s)]
    for j, e in enumerate(expected):
        # a few hundred eps of |A| ~ 1/τ² amplified by the solve
        np.testing.assert_allclose(resp[:, j], e, rtol=1e-9, atol=1e-9)


def test_improper_blocks_are_rejected(toc):
    with pytest.raises(ValueError, match="improper"):
        controller_state_space(toc, "master")
    with pytest.raises(ValueError, match="tau"):
        filtered_architecture(toc, 0.0)
    with pytest.raises(ValueError, match="side"):
        controller_state_space(filtered_architecture(toc, 1e-3), "middle")


def test_discrete_controller_holds_the_sampled_output():
    """One step: y[k+1] = Cd x[k] + Dd u[k], x[k+1] = Ad x[k] + Bd u[k] (scipy's Tustin)."""
    arch = filtered_architecture(
        delay_robust_toc_nonideal(
            T.mass_damper(0.28, 0.27),
            T.mass_damper(0.29, 0.38),
            T.pd(3.65, 28.1),
            T.pd(3.72, 29.3),
        ),
        2e-3,
    )
    sys = MakeFourChannelController(arch, "slave", 1e-3)
    ctx = sys.CreateDefaultContext()
    rng = np.random.default_rng(7)
    x0 = rng.normal(size=ctx.get_discrete_state_vector().size())
    ctx.SetDiscreteState(x0)
    u = rng.normal(size=4)
    sys.get_input_port().FixValue(ctx, u)
    assert (
        sys.get_output_port().Eval(ctx)[0] == x0[-1]
    )  # output = held state, no feedthrough
    nxt = sys.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().CopyToVector()
    a, b, c, d, _ = cont2discrete(
        controller_state_space(arch, "slave"), 1e-3, method="bilinear"
    )
    np.testing.assert_allclose(nxt[:-1], a @ x0[:-1] + b @ u, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        nxt[-1], (c @ x0[:-1] + d @ u)[0], rtol=1e-12, atol=1e-12
    )
    assert not sys.HasAnyDirectFeedthrough()
