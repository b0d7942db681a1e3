"""Needle presets: the beam a needle model discretises, gauges, re-discretisation.

The RP2R needle of :mod:`teleop_drake.systems.needle` discretises a beam of
flexural rigidity ``EI`` with pseudo-joint springs ``kb = EI / L``.
:func:`flexural_rigidity` and :func:`solid_wire_diameter` relate a model to
a physical wire, :func:`refine_needle` keeps a needle in more links and
:func:`tube_needle` builds a physical preset from a hypodermic gauge
(:data:`NEEDLE_GAUGES`).
"""

from dataclasses import replace

import numpy as np

from teleop_drake.systems.needle import NeedleConfig, validate_needle_config

__all__ = [
    "NEEDLE_GAUGES",
    "STEEL_DENSITY",
    "STEEL_YOUNGS_MODULUS",
    "flexural_rigidity",
    "refine_needle",
    "solid_wire_diameter",
    "tube_needle",
]


STEEL_YOUNGS_MODULUS = 200e9
"""Young's modulus (Pa) of stainless steel used by :func:`tube_needle`."""

STEEL_DENSITY = 7850.0
"""Density (kg/m³) of stainless steel used by :func:`tube_needle`."""

NEEDLE_GAUGES = {
    "18G": (1.270e-3, 0.838e-3),
    "20G": (0.9081e-3, 0.603e-3),
    "22G": (0.7176e-3, 0.413e-3),
}
"""Nominal ``(outer, inner)`` diameters (m) of regular-wall hypodermic tubing
(ISO 9626) for :func:`tube_needle`."""


def flexural_rigidity(params):
    """Flexural rigidity ``EI = kb L`` (N·m²) of the beam a needle model discretises.

    Parameters
    ----------
    params : NeedleConfig
        Needle parameters (``bending_stiffness`` and ``link_length``).

    Returns
    -------
    float
        ``EI`` (N·m²): the angular spring model's ``kb = EI / L``.
    """
    validate_needle_config(params)
    return float(params.bending_stiffness) * float(params.link_length)


def solid_wire_diameter(rigidity, youngs_modulus=STEEL_YOUNGS_MODULUS):
    """Diameter (m) of the solid round wire of flexural rigidity ``EI``.

    Parameters
    ----------
    rigidity : float
        ``EI`` (N·m²), > 0.
    youngs_modulus : float
        ``E`` (Pa), > 0 (default steel).

    Returns
    -------
    float
        ``D = (64 EI / (π E))^(1/4)`` (m), from ``I = π D⁴ / 64``.
    """
    for name, value in (("rigidity", rigidity), ("youngs_modulus", youngs_modulus)):
        if not np.isfinite(value) or value <= 0.0:
            raise ValueError(f"{name} must be finite and > 0; got {value!r}")
    return float((64.0 * rigidity / (np.pi * youngs_modulus)) ** 0.25)


def refine_needle(params, n_links):
    """The same needle in ``n_links`` links: length, ``EI`` and mass per length kept.

    Parameters
    ----------
    params : NeedleConfig
        The needle to re-discretise (e.g. the thesis preset ``NeedleConfig()``).
    n_links : int
        New number of links, ≥ 1 (``n_links − 1`` pseudo joints).

    Returns
    -------
    NeedleConfig
        ``L' = n L / n'``, ``m' = m L' / L``, ``I' = I L' / L`` (the central
        moment of the distal mass scales with it), ``kb' = EI / L'``; every
        other field as in ``params``.
    """
    validate_needle_config(params)
    if isinstance(n_links, bool) or int(n_links) != n_links or n_links < 1:
        raise ValueError(f"n_links must be an integer >= 1, got {n_links!r}")
    n_links = int(n_links)
    length = params.n_links * params.link_length / n_links
    ratio = length / params.link_length
    return replace(
        params,
        n_links=n_links,
        link_length=length,
        link_mass=params.link_mass * ratio,
        link_inertia=params.link_inertia * ratio,
        bending_stiffness=flexural_rigidity(params) / length,
    )


def tube_needle(
    outer_diameter,
    inner_diameter,
    needle_length,
    n_links,
    *,
    youngs_modulus=STEEL_YOUNGS_MODULUS,
    density=STEEL_DENSITY,
    **fields,
):
    """Physical preset: a hollow round needle of stated gauge in ``n_links`` links.

    Parameters
    ----------
    outer_diameter, inner_diameter : float
        Tube diameters (m), ``0 ≤ inner < outer`` (e.g. :data:`NEEDLE_GAUGES`).
    needle_length : float
        Free length (m), > 0, from the holder to the tip.
    n_links : int
        Number of links, ≥ 1.
    youngs_modulus : float
        ``E`` (Pa), > 0 (default steel).
    density : float
        ``ρ`` (kg/m³), > 0 (default steel).
    **fields
        Any other :class:`NeedleConfig` field (damping, carriage, hub, ...).

    Returns
    -------
    NeedleConfig
        ``L = needle_length / n``, ``I_A = π (D⁴ − d⁴) / 64``,
        ``kb = E I_A / L``, ``m = ρ π (D² − d²) L / 4`` at each link's
        distal end, ``link_inertia = m (D² + d²) / 8`` (the tube's polar
        radius of gyration, which only has to keep the body valid).
    """
    D = float(outer_diameter)
    d = float(inner_diameter)
    if not np.isfinite(D) or D <= 0.0:
        raise ValueError(
            f"outer_diameter must be finite and > 0 (m); got {outer_diameter!r}"
        )
    if not np.isfinite(d) or not 0.0 <= d < D:
        raise ValueError(
            f"inner_diameter must lie in [0, outer_diameter) (m); "
            f"got {inner_diameter!r}"
        )
    for name, value in (
        ("needle_length", needle_length),
        ("youngs_modulus", youngs_modulus),
        ("density", density),
    ):
        if not np.isfinite(value) or value <= 0.0:
            raise ValueError(f"{name} must be finite and > 0; got {value!r}")
    if isinstance(n_links, bool) or int(n_links) != n_links or n_links < 1:
        raise ValueError(f"n_links must be an integer >= 1, got {n_links!r}")
    L = float(needle_length) / int(n_links)
    area_moment = np.pi * (D**4 - d**4) / 64.0
    mass = density * np.pi * (D * D - d * d) / 4.0 * L
    params = NeedleConfig(
        n_links=int(n_links),
        link_length=L,
        link_mass=mass,
        link_inertia=mass * (D * D + d * d) / 8.0,
        bending_stiffness=youngs_modulus * area_moment / L,
        **fields,
    )
    validate_needle_config(params)
    return params
