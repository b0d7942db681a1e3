"""Real-time factor of the needle insertion diagram with a ≥ 500-node FE tissue (ch. 8).

What is measured
----------------
The insertion of :func:`~teleop_drake.diagrams.needle_insertion.simulate_insertion`:
the flexible RP2R needle with a bevel tip, 10 mm/s into the 21 × 25 = 525-node
block (1050 DOFs, 1008 free), 1 kHz tip-targeting PD, error-controlled RK3 at
accuracy 1e-3 (max step 1 ms; ``--accuracy``). The tip starts 1 mm above the
surface, so a ``--duration`` of 4 s ends 39 mm deep with 19 nodes cut. The
real-time factor is

.. math::

    \\mathrm{RTF} = \\frac{\\text{simulated time (s)}}{\\text{wall-clock time of AdvanceTo (s)}},

best of ``--repeats`` runs in this process, one core, BLAS limited to one
thread (set before NumPy is imported). ``CPU RTF`` divides by the process's
CPU time instead (``time.process_time``): on a shared machine it is the
rate the simulation runs at when it has a core to itself.

Cost split
----------
* **Instrumented**: the interaction system's full evaluation (kinematics, FE
  coupling, tip and friction forces, the force model's stiffness: the cache
  entry its ports and its event read) and the event's engage/cut/release
  rules are timed inside the run (``time.process_time`` around the calls),
  and the CPU time of one event period is split into the loop without
  tissue (below), the evaluation, the cut rules and the rest: the
  interaction's event and ports (Python, through pybind) and the force
  model's C++ product at every derivative evaluation.
* **Baselines in the same process**: (a) the same diagram with the tissue
  replaced by a zero generalized force (the needle moving in air, the
  ``ratio`` column: CPU RTF / CPU RTF of that loop); (b) the same insertion with
  ``force_model="full"``, the interaction evaluated in Python at every
  derivative evaluation (the previous design; the verdict line gives the
  speed-up). The
  ``full`` run is also the accuracy reference of the force model: the final
  lateral tip deflection (the quantity of ``ch8.bevel_deflects``) of both.

Accuracy
--------
Each coupling is also run (affine force model) at RK3 accuracy 1e-9, the
reference: the relative change of the final lateral tip deflection is the
error of the timed runs (the integrator's at 1e-3; the ``full`` run also
differs by the affine model's error, which the reference shares). Without
``--quick`` the static run is repeated at accuracy 1e-4 and 1e-5 as well.

Coupling modes
--------------
``static`` (eq. (8.5), the default) and ``dynamic`` (eq. (8.16), Newmark at
the 1 ms event rate). The dynamic tissue alone is also driven by a prescribed,
smooth motion of its stick node (a 1 mm cosine ramp over 0.1 s, then held)
and its working force compared with a converged reference: the same Newmark
equations stepped by :class:`~teleop_drake.tissue.dynamics.ImplicitTissueStepper`
at 10 µs (``(ω_max h)² ≈ 3e-3``), with the working node's inertia.

Run: ``python benchmarks/bench_needle_rtf.py [--duration 4 --repeats 3] [--quick]``.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import math
import time

import numpy as np
from pydrake.systems.analysis import (
    ApplySimulatorConfig,
    Simulator,
    SimulatorConfig,
)
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LogVectorOutput,
)

from teleop_drake.diagrams.needle_insertion import (
    NeedleInsertionConfig,
    TissueBlockConfig,
    make_insertion_tissue,
    simulate_insertion,
)
from teleop_drake.systems import needle_tissue
from teleop_drake.systems.needle import MakeNeedlePlant
from teleop_drake.systems.needle_control import NeedlePoseSensor, TipTargetingController
from teleop_drake.systems.needle_tissue import (
    InteractionConfig,
    NeedleTissueInteraction,
)
from teleop_drake.tissue import ImplicitTissueStepper

TARGETS = {"static": 3.0, "dynamic": 1.0}  # the aims (CPU RTF, one core)
PERIOD = 1e-3  # s, the controller and interaction event period of the runs
REFERENCE_ACCURACY = 1e-9  # RK3 accuracy of the reference run


class _Timer:
    """Accumulates the CPU time (``time.process_time``) spent inside wrapped callables.

    ``outer``: another timer whose calls may contain this one's; the time
    spent here while the outer one runs is taken off the outer one's.
    """

    def __init__(self, outer=None):
        self.seconds = 0.0
        self.calls = 0
        self.running = False
        self._outer = outer

    def wrap(self, obj, name):
        """Replace ``obj.name`` by a timed call; returns the original (to restore)."""
        inner = getattr(obj, name)

        def timed(*args, **kwargs):
            t0 = time.process_time()
            self.running = True
            try:
                return inner(*args, **kwargs)
            finally:
                self.running = False
                dt = time.process_time() - t0
                self.seconds += dt
                self.calls += 1
                if self._outer is not None and self._outer.running:
                    self._outer.seconds -= dt

        setattr(obj, name, timed)
        return inner


def insertion_config(coupling, nx, ny, force_model="affine"):
    """The benchmark insertion: flexible bevel needle, 525-node block, tip 1 mm above."""
    return NeedleInsertionConfig(
        tissue=TissueBlockConfig(nx=nx, ny=ny),
        interaction=InteractionConfig(coupling=coupling),
        initial_insertion=0.004,
        force_model=force_model,
    )


def timed_insertion(cfg, duration, accuracy):
    """One instrumented run: ``(SimulationResult, evaluation timer, cut-rules timer)``.

    CPU seconds inside the interaction's full evaluation (behind every port,
    the events and, ``force_model="full"``, the derivatives) and inside the
    event's engage/cut/release rules (``advance_cut_state``, without the
    evaluations it asks for when a node changes status).
    """
    from teleop_drake.diagrams.needle_insertion import MakeNeedleInsertionDiagram

    diagram, handles = MakeNeedleInsertionDiagram(cfg)
    rules = _Timer()
    evaluation = _Timer(outer=rules)
    evaluation.wrap(handles.interaction._eval, "evaluate")
    inner = rules.wrap(needle_tissue, "advance_cut_state")
    try:
        run = simulate_insertion(
            cfg, duration, accuracy=accuracy, diagram=diagram, handles=handles
        )
    finally:
        needle_tissue.advance_cut_state = inner
    return run, evaluation, rules


def plant_only(cfg, duration, accuracy):
    """CPU time (s) and steps of the same loop without tissue (zero generalized force)."""
    needle = cfg.needle
    b = DiagramBuilder()
    plant, _ = MakeNeedlePlant(needle, builder=b)
    nq = plant.num_positions()
    ctrl = b.AddNamedSystem(
        "controller",
        TipTargetingController(needle, cfg.controller, cfg.initial_insertion),
    )
    sensor = b.AddNamedSystem("pose_sensor", NeedlePoseSensor(needle))
    zero = b.AddNamedSystem("no_tissue", ConstantVectorSource(np.zeros(nq)))
    b.Connect(zero.get_output_port(), plant.get_applied_generalized_force_input_port())
    b.Connect(plant.get_state_output_port(), ctrl.get_needle_state_input_port())
    b.Connect(ctrl.get_actuation_output_port(), plant.get_actuation_input_port())
    b.Connect(plant.get_state_output_port(), sensor.get_needle_state_input_port())
    for port in (
        plant.get_state_output_port(),
        sensor.get_tip_pose_output_port(),
        sensor.get_base_pose_output_port(),
        ctrl.get_actuation_output_port(),
    ):
        LogVectorOutput(port, b, publish_period=cfg.log_period)
    diagram = b.Build()
    sim = Simulator(diagram)
    ApplySimulatorConfig(
        SimulatorConfig(
            integration_scheme="runge_kutta3",
            accuracy=accuracy,
            max_step_size=cfg.controller.time_step,
            use_error_control=True,
        ),
        sim,
    )
    sim.Initialize()
    t0 = time.process_time()
    sim.AdvanceTo(duration)
    return time.process_time() - t0, sim.get_integrator().get_num_steps_taken()


# --------------------------------------------------------------------------
# Dynamic tissue alone: continuous RK3 versus the implicit stepper
# --------------------------------------------------------------------------


RAMP_TIME = 0.1  # s, the cosine ramp of the prescribed stick node
STROKE = 1e-3  # m


class _PrescribedNeedle(LeafSystem):
    """A straight needle whose tip follows a smooth ramp ``α(t)``: output ``[q, v]``."""

    def __init__(self, alpha0):
        super().__init__()
        self._a0 = alpha0
        self.DeclareVectorOutputPort(
            "needle_state", 8, self._calc, prerequisites_of_calc={self.time_ticket()}
        )

    @staticmethod
    def motion(t):
        """``(α − α_0, α̇, α̈)`` of the cosine ramp at ``t``."""
        if t >= RAMP_TIME:
            return STROKE, 0.0, 0.0
        w = math.pi / RAMP_TIME
        return (
            0.5 * STROKE * (1.0 - math.cos(w * t)),
            0.5 * STROKE * w * math.sin(w * t),
            0.5 * STROKE * w * w * math.cos(w * t),
        )

    def _calc(self, context, output):
        d, v, _ = self.motion(context.get_time())
        output.SetFromVector([self._a0 + d, 0, 0, 0, v, 0, 0, 0])


def tissue_only(nx, ny, duration):
    """The dynamic interaction (Newmark, 1 ms) driven by the stick-node ramp: force, CPU s."""
    from teleop_drake.systems.needle import NeedleConfig

    cfg = TissueBlockConfig(nx=nx, ny=ny)
    model, path = make_insertion_tissue(cfg)
    X0 = model.mesh.nodes[path[0]]
    alpha0 = -X0[1] - 0.15  # tip on the surface node
    params = InteractionConfig(coupling="dynamic", cutting_force=1e3)  # never cut
    b = DiagramBuilder()
    needle = b.AddNamedSystem("needle", _PrescribedNeedle(alpha0))
    inter = b.AddNamedSystem(
        "interaction", NeedleTissueInteraction(NeedleConfig(), model, path, params)
    )
    b.Connect(needle.get_output_port(), inter.get_needle_state_input_port())
    log = LogVectorOutput(inter.get_interaction_output_port(), b, publish_period=1e-3)
    diagram = b.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    cut = inter.get_cut_state_output_port().Eval(inter.GetMyContextFromRoot(ctx))
    cut[1] = 0.0  # node 0 in stick, no offset
    cut[2] = 1.0
    inter.set_cut_state(inter.GetMyMutableContextFromRoot(ctx), cut)
    sim.Initialize()
    t0 = time.process_time()
    sim.AdvanceTo(duration)
    cpu = time.process_time() - t0
    data = log.FindLog(sim.get_context()).data()
    # tip axial force = F_w · d + P (ℓ / b cos λ)²; report the FE part
    P = inter.tip_force_magnitudes[0]
    tip = params.tip
    share = (data[7] / (tip.edge_b * math.cos(tip.bevel_angle))) ** 2
    return data[2] - P * share, cpu, model, path


def stepper_reference(model, path, duration, time_step):
    """The same drive through ImplicitTissueStepper (Newmark) at ``time_step``, every 1 ms."""
    wd = model.mesh.dofs(path[0])
    stepper = ImplicitTissueStepper(model, wd, time_step, "newmark")
    n = round(duration / time_step)
    stride = round(1e-3 / time_step)
    state = stepper.initial_state()
    forces = [0.0]
    for k in range(1, n + 1):
        d = _PrescribedNeedle.motion(k * time_step)[0]
        uw = np.array([0.0, -d])  # the node moves with the tip, −y
        state = stepper.advance(state, uw)
        if k % stride == 0:
            f = stepper.working_forces(state, uw)  # rows without inertia or damping
            forces.append(-f[1])  # F_w · d, d = −e_y
    return np.array(forces)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=4.0, help="simulated s")
    parser.add_argument("--repeats", type=int, default=3, help="best of N runs")
    parser.add_argument("--nx", type=int, default=21, help="mesh columns (odd)")
    parser.add_argument("--ny", type=int, default=25, help="mesh rows")
    parser.add_argument("--accuracy", type=float, default=1e-3, help="RK3 accuracy")
    parser.add_argument(
        "--quick",
        action="store_true",
        help="1.5 s, one repeat, dynamic mode over 0.5 s",
    )
    args = parser.parse_args(argv)
    if args.quick:
        args.duration, args.repeats = 1.5, 1
    if not args.duration > 0 or args.repeats < 1:
        parser.error("--duration must be > 0 s and --repeats >= 1")
    nodes = args.nx * args.ny
    D = args.duration
    rows = {}
    for coupling in ("static", "dynamic"):
        dur = D if coupling == "static" else min(D, 0.5 if args.quick else 1.5)
        runs = {}
        for model in ("affine", "full"):
            cfg = insertion_config(coupling, args.nx, args.ny, model)
            best = None
            for _ in range(args.repeats if model == "affine" else 1):
                timed = timed_insertion(cfg, dur, args.accuracy)
                if best is None or timed[0].cpu_time < best[0].cpu_time:
                    best = timed
            runs[model] = best
        base = min(plant_only(cfg, dur, args.accuracy)[0] for _ in range(args.repeats))
        rows[coupling] = (dur, runs, base)

    print(
        f"needle insertion, flexible RP2R needle, bevel tip, {nodes}-node tissue "
        f"({2 * nodes} DOFs), 10 mm/s, 1 kHz PD, RK3 accuracy {args.accuracy:g}; "
        "one BLAS thread"
    )
    print(
        f"  {'coupling':8s} {'force':6s} {'sim (s)':>7s} {'wall (s)':>8s} {'CPU RTF':>7s} "
        f"{'eval %':>8s} {'µs/eval':>8s} {'evals':>6s} {'steps':>6s} {'cuts':>4s} "
        f"{'ratio':>6s} {'x_tip (µm)':>11s}"
    )
    for coupling, (dur, runs, base) in rows.items():
        for model, (run, evaluation, _) in runs.items():
            print(
                f"  {coupling:8s} {model:6s} {dur:7.2f} {run.wall_time:8.3f} "
                f"{dur / run.cpu_time:7.2f} "
                f"{100 * evaluation.seconds / run.cpu_time:7.1f}% "
                f"{1e6 * evaluation.seconds / max(evaluation.calls, 1):8.1f} "
                f"{evaluation.calls:6d} {run.steps:6d} "
                f"{len(run.cut_sequence):4d} {base / run.cpu_time:5.3f}x "
                f"{run.tip[0, -1] * 1e6:11.4f}"
            )
    # where the CPU time of one event period goes (affine force model)
    print(f"CPU per {1e3 * PERIOD:g} ms event period (µs), affine force model:")
    for coupling, (dur, runs, base) in rows.items():
        run, evaluation, rules = runs["affine"]
        per = 1e6 * PERIOD / dur
        parts = {
            "loop without tissue": base * per,
            "evaluation": evaluation.seconds * per,
            "cut rules": rules.seconds * per,
        }
        total = run.cpu_time * per
        rest = total - sum(parts.values())
        print(
            f"  {coupling}: {total:.0f} = "
            + " + ".join(f"{name} {value:.0f}" for name, value in parts.items())
            + f" + the interaction's event, ports and force model {rest:.0f}"
        )
    for coupling, (dur, runs, base) in rows.items():
        affine, full = runs["affine"][0], runs["full"][0]
        rtf = dur / affine.cpu_time
        dx = abs(affine.tip[0, -1] / full.tip[0, -1] - 1.0)
        verdict = "met" if rtf >= TARGETS[coupling] else "NOT met"
        print(
            f"  {coupling}: target CPU RTF ≥ {TARGETS[coupling]:g} ({nodes} nodes): "
            f"{verdict} (CPU RTF {rtf:.2f}; full-evaluation baseline "
            f"{dur / full.cpu_time:.2f}, speed-up {full.cpu_time / affine.cpu_time:.1f}x; "
            f"loop without tissue {dur / base:.1f}); final lateral tip "
            f"deflection affine vs full: {dx:.1e} relative, same "
            f"{'cuts' if affine.cut_sequence == full.cut_sequence else 'NUMBER of cuts'}"
        )
    # the accuracy reference: the same insertion (affine) at RK3 accuracy 1e-9
    print(
        f"reference: RK3 at accuracy {REFERENCE_ACCURACY:g}, final lateral tip deflection"
    )
    for coupling, (dur, runs, _) in rows.items():
        cfg = insertion_config(coupling, args.nx, args.ny)
        ref = simulate_insertion(cfg, dur, accuracy=REFERENCE_ACCURACY)
        x_ref = ref.tip[0, -1]
        errors = ", ".join(
            f"{model} at {args.accuracy:g} {abs(run.tip[0, -1] / x_ref - 1):.1e}"
            for model, (run, _, _) in runs.items()
        )
        print(
            f"  {coupling}: x_tip = {x_ref * 1e6:.4f} µm ({ref.steps} steps, "
            f"{len(ref.cut_sequence)} cuts); relative error of {errors}"
        )

    # is the accuracy enough? the static run's result against tighter ones
    if not args.quick:
        cfg = insertion_config("static", args.nx, args.ny)
        print(
            f"static coupling, accuracy sweep ({D:g} s): final lateral tip deflection"
        )
        sweep = {}
        for acc in (1e-3, 1e-4, 1e-5):
            sweep[acc] = simulate_insertion(cfg, D, accuracy=acc)
        ref_x = sweep[1e-5].tip[0, -1]
        for acc, r in sweep.items():
            print(
                f"  accuracy {acc:g}: x_tip = {r.tip[0, -1] * 1e6:.4f} µm (relative to 1e-5: "
                f"{abs(r.tip[0, -1] / ref_x - 1):.1e}), {r.steps} steps, "
                f"{len(r.cut_sequence)} cuts, CPU RTF {D / r.cpu_time:.2f}"
            )

    # dynamic tissue alone: Newmark at the 1 ms event rate versus a converged reference
    dur = 0.2
    force, cpu, model, path = tissue_only(args.nx, args.ny, dur)
    ref = stepper_reference(model, path, dur, 1e-5)
    n = min(ref.size, force.size)
    err = np.abs(force[:n] - ref[:n]).max()
    print(
        f"dynamic tissue alone ({nodes} nodes): stick node on a {STROKE * 1e3:g} mm cosine "
        f"ramp over {RAMP_TIME:g} s, {dur:g} s; ω_max = {model.max_frequency():.0f} rad/s, "
        f"ω_max h = {model.max_frequency() * 1e-3:.1f} at h = 1 ms"
    )
    print(
        f"  interaction, Newmark h = 1 ms: CPU {cpu:.3f} s (CPU RTF {dur / cpu:.1f}); "
        f"max |ΔF_w| against Newmark h = 10 µs: {err:.3e} N of {np.abs(ref).max():.3g} N "
        f"({err / np.abs(ref).max():.1e} relative)"
    )
    if any(
        r[0].status != "completed"
        for _, runs, _ in rows.values()
        for r in runs.values()
    ):
        raise SystemExit("an insertion did not complete")


if __name__ == "__main__":
    main()
