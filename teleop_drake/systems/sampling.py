"""The virtual wall of haptic rendering as a Drake block (thesis §6.3, figs. 6.1 and 6.4).

The wall's parameters, difference equations (the table of realisations of
``−H(z)``) and consistent initial state are plain numpy, in
:mod:`teleop_drake.haptics.wall`.

The Drake block (:func:`MakeVirtualWall`) is a discrete ``LinearSystem`` of
period ``T`` with offset 0. Like every Drake discrete system, it samples its
own input in its update at ``t_k = k T``, so no separate sampler block is
needed. By default its output is *held*: the state is ``[w; F]``, the update
at ``t_k`` writes ``F ← c w_k + d y(t_k)``, and the output is that state. Over
``[t_k, t_{k+1})`` the device therefore feels the force computed from the
sample taken at ``t_k``. That is an ideal ZOH with no extra delay and no
direct feedthrough, the same trick as the sampled-output controllers in
:mod:`teleop_drake.systems.controllers`. A discrete plant (Drake's
``DiscreteTimeApproximation``) needs the feedthrough form
(``held_output=False``), because it samples the force itself. Behind a held
output it would see ``F_{k−1}``, one sample late: a Drake discrete update at
``t_k`` reads the values from before every update at ``t_k``.
"""

import numpy as np
from pydrake.systems.primitives import LinearSystem

from teleop_drake.haptics.wall import wall_difference_equation, wall_initial_state
from teleop_drake.validation import check_real

__all__ = ["MakeVirtualWall"]


def MakeVirtualWall(
    params, *, held_output=True, initial_state=None, initial_offset=0.0
):
    """The virtual wall as a discrete Drake ``LinearSystem`` of period ``T``.

    Parameters
    ----------
    params : VirtualWallConfig
    held_output : bool
        ``True`` (default) gives the sampled-output form. The state is
        ``[w; F]`` and the output is the state ``F``, held over ``[t_k, t_{k+1})``:
        the ZOH, with no feedthrough, for a continuous device. ``False``
        gives the feedthrough form. The state is ``w`` and the output is
        ``F = c w + d y``, for a discrete device that samples the force itself.
    initial_state : (float, float) or None
        The device's ``(x_0 (m), v_0 (m/s))``. It sets the default state:
        ``w_0`` from :func:`wall_initial_state`, and in the held form
        ``F = c w_0 + d y_0``. The update at ``t = 0`` rewrites the force with
        that same value, so the output before the first update agrees with
        it. ``None``: zero state.
    initial_offset : float
        Added to ``w_0`` (m; all four walls' states are positions). A
        nonzero value puts the wall's estimate off the device's true value
        and excites every mode of the loop, for stability tests.

    Returns
    -------
    LinearSystem
        Input: the device state ``[x, v]`` (m, m/s); the wall samples the entry
        given by ``params.sampling``. Output: the force on the device ``F`` (N).

        Update at ``t_k`` (held form)::

            w ← a w + b y(t_k)
            F ← c w + d y(t_k)      (w before the update)

        Output: ``F`` (state), so ``F(t) = F_k`` for ``t_k ≤ t < t_{k+1}``.
    """
    a, b, c, d = wall_difference_equation(params)
    T = float(params.time_step)
    select = (
        np.array([[1.0, 0.0]])
        if params.sampling == "position"
        else np.array([[0.0, 1.0]])
    )
    w0 = check_real("initial_offset", initial_offset, unit="m")
    f0 = c * w0
    if initial_state is not None:
        x0, v0 = (float(s) for s in initial_state)
        w0 += wall_initial_state(params, x0, v0)
        f0 = c * w0 + d * (x0 if params.sampling == "position" else v0)
    if held_output:
        system = LinearSystem(
            A=np.array([[a, 0.0], [c, 0.0]]),
            B=np.vstack([b * select, d * select]),
            C=np.array([[0.0, 1.0]]),
            D=np.zeros((1, 2)),
            time_period=T,
        )
        system.configure_default_state(np.array([w0, f0]))
    else:
        system = LinearSystem(
            A=np.array([[a]]),
            B=b * select,
            C=np.array([[c]]),
            D=d * select,
            time_period=T,
        )
        system.configure_default_state(np.array([w0]))
    return system
