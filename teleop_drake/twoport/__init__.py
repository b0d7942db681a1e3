"""Frequency-domain two-port library: networks, absolute stability, BIAS (thesis ch. 2–5).

Plain numpy (no pydrake import); every array is frequency first, matrices
have shape ``(n_freq, 2, 2)``. Modules: ``network`` (the ``TwoPort`` and its
representations), ``terminations``, ``fourchannel`` (controllers and their
networks), ``wave_variable``, ``stability`` (Llewellyn, stability circles,
γe), ``bias`` (impedance boxes and BIAS searches), ``observer`` (margins over
a gain family), ``transparency``, ``quasi_polynomial`` (the characteristic
function of a delayed loop), ``closed_loop`` (its roots and critical delay),
``sampled_loop`` (the sampled-data loop's roots), ``interop`` and ``measured``
(data exchange), ``plotting`` (matplotlib; import it explicitly). The circle
geometry shared by ``stability``, ``bias`` and ``observer`` is private
(``_circles``), as is the root search of the two loops (``_root_search``).
"""

from .bias import (
    BiasBound,
    ImpedanceBox,
    bias_parameter_bound,
    impedance_circle,
    impedance_route,
    is_bias,
    max_stabilizing_stiffness,
    min_bias_damping,
    natural_wave_impedance,
    reactance_circle,
    region_robust_stability_parameter,
)
from .closed_loop import (
    ClosedLoopRoots,
    CriticalDelay,
    closed_loop_roots,
    critical_delay,
    dominant_mode,
)
from .fourchannel import (
    FourChannel,
    TransferFunction,
    delay_robust_toc,
    delay_robust_toc_nonideal,
    force_position,
    four_channel_network,
    position_position,
    transparency_optimized,
)
from .interop import (
    from_frd,
    from_network,
    read_touchstone,
    to_frd,
    to_network,
    write_touchstone,
)
from .measured import load_measured, write_measured_csv
from .network import (
    TwoPort,
    hybrid_to_impedance,
    hybrid_to_scattering,
    impedance_to_hybrid,
    scattering_to_hybrid,
)
from .observer import (
    BiasMarginEvaluator,
    GainSchedule,
    box_from_estimate,
    box_from_hunt_crossley,
    kv_from_hunt_crossley,
    sampled_network_delay,
)
from .quasi_polynomial import characteristic_quasi_polynomial
from .stability import (
    AbsoluteStability,
    StabilityCircle,
    absolute_stability_damping,
    absolutely_stable,
    input_impedance,
    input_reflection,
    llewellyn_eta,
    robust_stability_parameter,
    stability_circle,
    stability_mu,
)
from .terminations import impedance_from_reflection, mass_damper_spring, reflection
from .transparency import transparency_ratio, z_width, zin_max, zin_min
from .wave_variable import (
    delay_robust_input_impedance,
    performance_delay_factor,
    wave_variable_input_impedance,
    wave_variable_network,
)

__all__ = [
    "AbsoluteStability",
    "BiasBound",
    "BiasMarginEvaluator",
    "ClosedLoopRoots",
    "CriticalDelay",
    "FourChannel",
    "GainSchedule",
    "ImpedanceBox",
    "StabilityCircle",
    "TransferFunction",
    "TwoPort",
    "absolute_stability_damping",
    "absolutely_stable",
    "bias_parameter_bound",
    "box_from_estimate",
    "box_from_hunt_crossley",
    "characteristic_quasi_polynomial",
    "closed_loop_roots",
    "critical_delay",
    "delay_robust_input_impedance",
    "delay_robust_toc",
    "delay_robust_toc_nonideal",
    "dominant_mode",
    "force_position",
    "four_channel_network",
    "from_frd",
    "from_network",
    "hybrid_to_impedance",
    "hybrid_to_scattering",
    "impedance_circle",
    "impedance_from_reflection",
    "impedance_route",
    "impedance_to_hybrid",
    "input_impedance",
    "input_reflection",
    "is_bias",
    "kv_from_hunt_crossley",
    "llewellyn_eta",
    "load_measured",
    "mass_damper_spring",
    "max_stabilizing_stiffness",
    "min_bias_damping",
    "natural_wave_impedance",
    "performance_delay_factor",
    "position_position",
    "reactance_circle",
    "read_touchstone",
    "reflection",
    "region_robust_stability_parameter",
    "robust_stability_parameter",
    "sampled_network_delay",
    "scattering_to_hybrid",
    "stability_circle",
    "stability_mu",
    "to_frd",
    "to_network",
    "transparency_optimized",
    "transparency_ratio",
    "wave_variable_input_impedance",
    "wave_variable_network",
    "write_measured_csv",
    "write_touchstone",
    "z_width",
    "zin_max",
    "zin_min",
]
