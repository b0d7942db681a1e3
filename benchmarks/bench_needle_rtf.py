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
* **Instrumented**: the interaction system's evaluation (kinematics, FE
  coupling, tip and friction forces: the cache entry every port and the
  derivatives read) and its engage/cut events are timed inside the run
  (``perf_counter`` around the calls); the rest — the C++ plant, the
  integrator, the controller, sensor and loggers — is "plant + framework".
* **Baseline in the same process**: the same diagram with the tissue
  replaced by a zero generalized force (the plant, controller, sensor and
  loggers only: the needle moving in air). The ratio column is
  RTF / RTF of that baseline.

Accuracy
--------
The static run is repeated at accuracy 1e-4 and 1e-5: the final lateral tip
deflection, the quantity of ``ch8.bevel_deflects``, changes by a few 1e-4
relative, so 1e-3 is enough (the steps are accuracy-limited, ∝ accuracy^(−1/3)).

Coupling modes
--------------
``static`` (eq. (8.5), the default) and ``dynamic`` (eq. (8.16), 2016
continuous tissue states). For the dynamic tissue the benchmark also times
the alternative the issue names, the prefactored
:class:`~teleop_drake.tissue.dynamics.ImplicitTissueStepper` run as a
discrete system at 1 ms: the tissue alone, driven by a prescribed motion of
its stick node (a 1 mm ramp at 10 mm/s, then held), against the continuous
formulation integrated by Drake's RK3 at accuracy 1e-6 (the reference: RK3
at 1e-9). It reports each one's cost and its working-force error.

Run: ``python benchmarks/bench_needle_rtf.py [--duration 4 --repeats 3] [--quick]``.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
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
from teleop_drake.systems.needle import MakeNeedlePlant
from teleop_drake.systems.needle_tissue import (
    NODE_STATUS,
    InteractionParams,
    NeedlePoseSensor,
    NeedleTissueInteraction,
    TipTargetingController,
)
from teleop_drake.tissue import ImplicitTissueStepper

TARGET_RTF = 1.0  # the issue's aim (× real time, one core)


class _Timer:
    """Accumulates wall time spent inside wrapped methods of one object."""

    def __init__(self):
        self.seconds = 0.0
        self.calls = 0

    def wrap(self, obj, name):
        inner = getattr(obj, name)

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - t0
                self.calls += 1

        setattr(obj, name, timed)


def insertion_config(coupling, nx, ny):
    """The benchmark insertion: flexible bevel needle, 525-node block, tip 1 mm above."""
    return NeedleInsertionConfig(
        tissue=TissueBlockConfig(nx=nx, ny=ny),
        interaction=InteractionParams(coupling=coupling), initial_insertion=0.004)


def timed_insertion(cfg, duration, accuracy):
    """One instrumented run: ``(SimulationResult, tissue seconds, tissue calls)``."""
    from teleop_drake.diagrams.needle_insertion import MakeNeedleInsertionDiagram

    diagram, handles = MakeNeedleInsertionDiagram(cfg)
    timer = _Timer()
    inter = handles.interaction
    # the evaluation behind every port and the derivatives, and the events
    timer.wrap(inter, "_evaluate")
    run = simulate_insertion(cfg, duration, accuracy=accuracy, diagram=diagram,
                             handles=handles)
    return run, timer.seconds, timer.calls


def plant_only(cfg, duration, accuracy):
    """Wall time (s) of the same loop without tissue (zero generalized force)."""
    needle = cfg.needle
    b = DiagramBuilder()
    plant, _ = MakeNeedlePlant(needle, builder=b)
    nq = plant.num_positions()
    ctrl = b.AddNamedSystem("controller", TipTargetingController(
        needle, cfg.controller, cfg.initial_insertion))
    sensor = b.AddNamedSystem("pose_sensor", NeedlePoseSensor(needle))
    zero = b.AddNamedSystem("no_tissue", ConstantVectorSource(np.zeros(nq)))
    b.Connect(zero.get_output_port(), plant.get_applied_generalized_force_input_port())
    b.Connect(plant.get_state_output_port(), ctrl.get_needle_state_input_port())
    b.Connect(ctrl.get_actuation_output_port(), plant.get_actuation_input_port())
    b.Connect(plant.get_state_output_port(), sensor.get_needle_state_input_port())
    for port in (plant.get_state_output_port(), sensor.get_tip_pose_output_port(),
                 sensor.get_base_pose_output_port(), ctrl.get_actuation_output_port()):
        LogVectorOutput(port, b, publish_period=cfg.log_period)
    diagram = b.Build()
    sim = Simulator(diagram)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3", accuracy=accuracy,
                                         max_step_size=cfg.controller.period,
                                         use_error_control=True), sim)
    sim.Initialize()
    t0 = time.perf_counter()
    sim.AdvanceTo(duration)
    return time.perf_counter() - t0, sim.get_integrator().get_num_steps_taken()


# --------------------------------------------------------------------------
# Dynamic tissue alone: continuous RK3 versus the implicit stepper
# --------------------------------------------------------------------------


class _PrescribedNeedle(LeafSystem):
    """A straight needle whose tip follows a ramp ``α(t)``: output ``[q, v]``."""

    def __init__(self, alpha0, speed, stroke):
        super().__init__()
        self._a0, self._v, self._stroke = alpha0, speed, stroke
        self.DeclareVectorOutputPort("needle_state", 8, self._calc,
                                     prerequisites_of_calc={self.time_ticket()})

    def alpha(self, t):
        return self._a0 + min(self._v * t, self._stroke)

    def _calc(self, context, output):
        t = context.get_time()
        v = self._v if self._v * t < self._stroke else 0.0
        output.SetFromVector([self.alpha(t), 0, 0, 0, v, 0, 0, 0])


def tissue_only(nx, ny, duration, accuracy):
    """Continuous dynamic tissue driven by a stick-node ramp: forces and wall time."""
    cfg = TissueBlockConfig(nx=nx, ny=ny)
    model, path = make_insertion_tissue(cfg)
    X0 = model.mesh.nodes[path[0]]
    alpha0 = -X0[1] - 0.15                         # tip on the surface node
    params = InteractionParams(coupling="dynamic", update_period=10.0)  # no events
    b = DiagramBuilder()
    needle = b.AddNamedSystem("needle", _PrescribedNeedle(alpha0, 0.01, 1e-3))
    from teleop_drake.systems.needle import NeedleParams

    inter = b.AddNamedSystem("interaction", NeedleTissueInteraction(
        NeedleParams(), model, path, params))
    b.Connect(needle.get_output_port(), inter.get_needle_state_input_port())
    log = LogVectorOutput(inter.get_interaction_output_port(), b, publish_period=1e-3)
    diagram = b.Build()
    sim = Simulator(diagram)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3", accuracy=accuracy,
                                         max_step_size=1e-3, use_error_control=True), sim)
    ctx = sim.get_mutable_context()
    xd = inter.GetMyContextFromRoot(ctx).get_discrete_state_vector().CopyToVector()
    xd[1] = 0.0                                    # node 0 in stick, no offset
    xd[2] = NODE_STATUS["stick"]
    inter.GetMyMutableContextFromRoot(ctx).SetDiscreteState(xd)
    sim.Initialize()
    t0 = time.perf_counter()
    sim.AdvanceTo(duration)
    wall = time.perf_counter() - t0
    data = log.FindLog(sim.get_context()).data()
    # tip axial force = F_w · d (+ P); report the FE part: subtract P
    P = inter.tip_force_magnitudes[0]
    return data[2] - P, wall, sim.get_integrator().get_num_steps_taken(), model, path, needle


def stepper_only(model, path, needle, duration, time_step):
    """The same drive through ImplicitTissueStepper (Newmark) at ``time_step``."""
    wd = model.mesh.dofs(path[0])
    stepper = ImplicitTissueStepper(model, wd, time_step, "newmark")
    n = round(duration / time_step)
    X0 = model.mesh.nodes[path[0]]
    state = stepper.initial_state()
    forces = np.empty(n + 1)
    forces[0] = 0.0
    t0 = time.perf_counter()
    for k in range(1, n + 1):
        alpha = needle.alpha(k * time_step)
        tip = np.array([0.0, -0.15 - alpha])
        uw = tip - X0
        state = stepper.advance(state, uw)
        t = k * time_step
        vw = np.array([0.0, -0.01 if 0.01 * t < 1e-3 else 0.0])
        forces[k] = -stepper.working_forces(state, uw, vw)[1]   # F_w · d, d = −e_y
    return forces, time.perf_counter() - t0


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=4.0, help="simulated s")
    parser.add_argument("--repeats", type=int, default=3, help="best of N runs")
    parser.add_argument("--nx", type=int, default=21, help="mesh columns (odd)")
    parser.add_argument("--ny", type=int, default=25, help="mesh rows")
    parser.add_argument("--accuracy", type=float, default=1e-3, help="RK3 accuracy")
    parser.add_argument("--quick", action="store_true",
                        help="1.5 s, one repeat, dynamic mode over 0.5 s")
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
        cfg = insertion_config(coupling, args.nx, args.ny)
        best = None
        for _ in range(args.repeats if coupling == "static" else 1):
            run, tissue_s, calls = timed_insertion(cfg, dur, args.accuracy)
            if best is None or run.wall_time < best[0].wall_time:
                best = (run, tissue_s, calls)
        base = min(plant_only(cfg, dur, args.accuracy)[0] for _ in range(args.repeats))
        rows[coupling] = (dur, *best, base)

    print(f"needle insertion, flexible RP2R needle, bevel tip, {nodes}-node tissue "
          f"({2 * nodes} DOFs), 10 mm/s, 1 kHz PD, RK3 accuracy {args.accuracy:g}; "
          "one BLAS thread")
    print(f"  {'coupling':8s} {'sim (s)':>7s} {'wall (s)':>8s} {'RTF':>6s} {'CPU RTF':>7s} "
          f"{'tissue %':>8s} {'µs/eval':>8s} {'steps':>7s} {'cuts':>5s} {'ratio':>7s} "
          f"{'status':>10s}")
    for coupling, (dur, run, tissue_s, calls, base) in rows.items():
        rtf = dur / run.wall_time
        base_rtf = dur / base
        print(f"  {coupling:8s} {dur:7.2f} {run.wall_time:8.3f} {rtf:6.2f} "
              f"{dur / run.cpu_time:7.2f} "
              f"{100 * tissue_s / run.wall_time:7.1f}% {1e6 * tissue_s / max(calls, 1):8.1f} "
              f"{run.steps:7d} {len(run.cut_sequence):5d} {rtf / base_rtf:6.3f}x "
              f"{run.status:>10s}")
    for coupling, (dur, run, tissue_s, _calls, base) in rows.items():
        print(f"  baseline for {coupling}: the loop without tissue, RTF {dur / base:.1f} "
              f"({base:.3f} s); plant + framework in the full run: "
              f"{run.wall_time - tissue_s:.3f} s")
    static_rtf = rows["static"][0] / rows["static"][1].wall_time
    cpu_rtf = rows["static"][0] / rows["static"][1].cpu_time
    verdict = "met" if static_rtf >= TARGET_RTF else "NOT met"
    print(f"  target ≥ {TARGET_RTF:g}x real time ({nodes} nodes, static coupling): {verdict} "
          f"(wall RTF {static_rtf:.2f}, CPU RTF {cpu_rtf:.2f})")

    # is the accuracy enough? the static run's result against tighter ones
    if not args.quick:
        cfg = insertion_config("static", args.nx, args.ny)
        print(f"static coupling, accuracy sweep ({D:g} s): final lateral tip deflection")
        sweep = {}
        for acc in (1e-3, 1e-4, 1e-5):
            r = simulate_insertion(cfg, D, accuracy=acc)
            sweep[acc] = r
        ref_x = sweep[1e-5].tip[0, -1]
        for acc, r in sweep.items():
            print(f"  accuracy {acc:g}: x_tip = {r.tip[0, -1] * 1e6:.4f} µm (relative to 1e-5: "
                  f"{abs(r.tip[0, -1] / ref_x - 1):.1e}), {r.steps} steps, "
                  f"{len(r.cut_sequence)} cuts, CPU RTF {D / r.cpu_time:.2f}")

    # dynamic tissue: continuous integration versus the implicit stepper
    dur = 0.2
    ref, wall_ref, steps_ref, model, path, needle = tissue_only(args.nx, args.ny, dur, 1e-9)
    cont, wall_c, steps_c, *_ = tissue_only(args.nx, args.ny, dur, 1e-6)
    cont4, wall_4, steps_4, *_ = tissue_only(args.nx, args.ny, dur, 1e-4)
    print(f"dynamic tissue alone ({nodes} nodes): stick-node ramp 1 mm at 10 mm/s, "
          f"{dur:g} s; ω_max = {model.max_frequency():.0f} rad/s; "
          f"force scale {np.abs(ref).max():.3g} N")
    print(f"  {'integration':36s} {'wall (s)':>8s} {'steps':>7s} {'max |ΔF_w| (N)':>15s}")
    print(f"  {'continuous, Drake RK3 acc 1e-9 (ref)':36s} {wall_ref:8.3f} {steps_ref:7d} "
          f"{'—':>15s}")
    print(f"  {'continuous, Drake RK3 acc 1e-6':36s} {wall_c:8.3f} {steps_c:7d} "
          f"{np.abs(cont - ref).max():15.3e}")
    print(f"  {'continuous, Drake RK3 acc 1e-4':36s} {wall_4:8.3f} {steps_4:7d} "
          f"{np.abs(cont4 - ref).max():15.3e}")
    for h in (1e-3, 2.5e-4):
        f, wall = stepper_only(model, path, needle, dur, h)
        stride = round(1e-3 / h)
        err = np.abs(f[::stride][:ref.size] - ref[:f[::stride].size]).max()
        print(f"  {f'ImplicitTissueStepper newmark h = {h:g} s':36s} {wall:8.3f} "
              f"{f.size - 1:7d} {err:15.3e}")
    if any(r[1].status != "completed" for r in rows.values()):
        raise SystemExit("an insertion did not complete")


if __name__ == "__main__":
    main()
