"""Experiments that regenerate the thesis's figures and check its numbers.

Installed as ``teleop_drake.experiments``; each module is also a runnable
script (``python experiments/ch3_stability_tunnel.py --help``). ``REGISTRY``
maps the names used by ``teleop-drake reproduce --only NAME`` to modules.
"""

REGISTRY = {
    "ch3": "teleop_drake.experiments.ch3_stability_tunnel",
    "ch4": "teleop_drake.experiments.ch4_operator_circles",
    "ch5": "teleop_drake.experiments.ch5_delay_robust",
    "ch6": "teleop_drake.experiments.ch6_haptic_rendering",
    "ch7": "teleop_drake.experiments.ch7_estimation",
    "ch8": "teleop_drake.experiments.ch8_needle_insertion",
    "beyond": "teleop_drake.experiments.beyond_adaptive",
}

EXPECTED_COST = ("ch7", "ch5", "ch8", "beyond", "ch6", "ch3", "ch4")
"""The experiments from the longest run to the shortest (full and quick grids rank alike):
the order in which ``reproduce --jobs N`` starts experiments that have no earlier
record in the output folder's ledger, so that the longest one does not start last."""
