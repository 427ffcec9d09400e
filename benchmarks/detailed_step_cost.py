"""Where the fast path's time per step goes, and this checkout against another (issue 12).

Runs the detailed model's fast path (the default) passive and with a
controller (default Q2) at 230 km/h, and prints

- per case the median CPU and wall time of a whole run (build, static
  equilibrium, track, the run with its 1 s lead-in, channels), its
  real-time factors and the CPU microseconds per solver step;
- with ``--against DIR`` (another checkout, e.g. ``/work/main``): the same
  for that checkout's ``saps`` package, loaded in THIS process under the name
  ``saps_against`` and run alternately with this one (the machine is shared:
  only side-by-side numbers from one process are comparable), the ratio, and
  the N_MVz / band RMS differences between the two (they should agree to
  round-off when only the speed changed);
- for one run of this checkout: Exudyn's own timers (residuals, mass matrix,
  Newton increments, constraints, Python) scaled to CPU microseconds per
  step, the Newton iterations and Jacobians, and the cost of the set-up;
- the pre-step pieces timed alone on a built model (microseconds per call).

Run:  taskset -c 0 .venv/bin/python benchmarks/detailed_step_cost.py [--duration 20]
          [--repeat 3] [--against /work/main] [--controller Q2]
(with OMP/OPENBLAS/MKL_NUM_THREADS=1, as in the issue's "one core").
"""

import argparse
import importlib
import importlib.util
import os
import sys
import time
import warnings

import numpy as np

SETTLE = 1.0                     # simulate_detailed_case's lead-in
SPEED = 230 / 3.6


def load_package(root: str, name: str = "saps_against"):
    """The ``saps`` package of another checkout as ``name`` (its relative
    imports resolve inside it; its few absolute ``saps.`` imports, of
    unchanged helpers, resolve to this one)."""
    init = os.path.join(root, "saps", "__init__.py")
    spec = importlib.util.spec_from_file_location(
        name, init, submodule_search_locations=[os.path.dirname(init)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def case_runner(pkg: str, controller: str, duration: float):
    """``run(controlled) -> (result, wall s, cpu s)`` of package ``pkg``, with
    that package's own vehicle, design and settings objects."""
    sim = importlib.import_module(f"{pkg}.detailed.closed_loop").simulate_detailed_case
    control = importlib.import_module(f"{pkg}.control")
    p = importlib.import_module(f"{pkg}.params").load_vehicle()
    design = control.design_lqg(p, control.resolve_controller(controller), name=controller)
    s = importlib.import_module(f"{pkg}.simulate").RunSettings(
        model="detailed", speed=SPEED, duration=duration, seed=1)

    def run(controlled: bool):
        t0, c0 = time.perf_counter(), time.process_time()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")          # short-record warning below 5 min
            r = sim(p, s, design=design if controlled else None)
        return r, time.perf_counter() - t0, time.process_time() - c0
    return run


def solver_timers(p, s, design):
    """One run of this checkout with Exudyn's timers on: ``{timer: CPU us per
    step}`` (Exudyn's timers are wall clock: scaled by the run's CPU / wall),
    the iteration counts and the set-up CPU time."""
    from saps.detailed import closed_loop, solve, vehicle
    orig_settings, orig_build = solve.dynamic_settings, vehicle.build_detailed
    box = {}

    def settings(*a, **k):
        ss = orig_settings(*a, **k)
        ss.displayComputationTime = True
        return ss

    def build(*a, **k):
        c0 = time.process_time()
        m = box["model"] = orig_build(*a, **k)
        box["build_cpu"] = time.process_time() - c0
        return m
    solve.dynamic_settings, vehicle.build_detailed = settings, build
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            c0, w0 = time.process_time(), time.perf_counter()
            closed_loop.simulate_detailed_case(p, s, design=design)
            cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    finally:
        solve.dynamic_settings, vehicle.build_detailed = orig_settings, orig_build
    solver = box["model"].run_mbs.sys["dynamicSolver"]    # the system that ran
    tm, it = solver.timer, solver.it
    steps = int(round((s.duration + SETTLE) / s.dt))
    names = ("ODE2RHS", "massMatrix", "newtonIncrement", "AERHS", "reactionForces",
             "integrationFormula", "totalJacobian", "factorization", "python", "postNewton",
             "writeSolution", "overhead", "total")
    scale = cpu / wall * 1e6 / steps
    out = {n: getattr(tm, n) * scale for n in names}
    return out, {"steps": steps, "newton": it.newtonStepsCount, "jacobians": it.newtonJacobiCount,
                 "cpu": cpu, "wall": wall, "build_cpu": box["build_cpu"]}


def pre_step_pieces(p, design):
    """The pre-step's pieces timed alone on a built semi-active model (us per call)."""
    from saps.controllers import step_controller
    from saps.detailed.closed_loop import SampledSAPSHook
    from saps.detailed.vehicle import build_detailed
    m = build_detailed(p, None, speed=SPEED, semi_active=True)
    sd = m.run_mbs.systemData
    ctrl = step_controller(design, p, 1e-3, speed=SPEED)
    hook = SampledSAPSHook(ctrl, 1e-3)
    state = m.state()
    ys, v = m.measurements(state[2]), m.damper_speeds(state[1])
    f = ctrl.step(ys, v)
    rail, fast = m._rail, m._fast
    n = 20000
    out = {}

    def timed(label, fn):
        best = 1e9
        for _ in range(3):
            c0 = time.process_time()
            for i in range(n):
                fn(i)
            best = min(best, (time.process_time() - c0) / n * 1e6)
        out[label] = best

    timed("read q, q_t, q_tt", lambda i: (sd.GetODE2Coordinates(), sd.GetODE2Coordinates_t(),
                                         sd.GetODE2Coordinates_tt()))
    timed("log row + rail (fast.pre_step)", lambda i: fast.pre_step(state, rail, i * 1e-3,
                                                                    (i + 1) * 1e-3))
    fast.log.reset()
    timed("controller step (LQG + dampers)", lambda i: ctrl.step(ys, v))
    timed("measurements + damper speeds", lambda i: (m.measurements(state[2]),
                                                     m.damper_speeds(state[1])))
    timed("set_damper_forces", lambda i: m.set_damper_forces(f))
    m.step_state = state

    def hook_call(i):
        hook.next_t = 0.0
        hook(0.0, m)
    timed("whole hook (SampledSAPSHook)", hook_call)
    m.step_state = None
    return out


def compare(ref, new):
    from saps.simulate import evaluate
    er, en = evaluate(ref), evaluate(new)
    worst_n = max(abs(en["nmvz"][k] / er["nmvz"][k] - 1) for k in er["nmvz"])
    worst_b = max(abs(en["band_rms"][k][b] / er["band_rms"][k][b] - 1)
                  for k in er["band_rms"] for b in er["band_rms"][k])
    return worst_n, worst_b


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=20.0, help="s, after the 1 s lead-in")
    ap.add_argument("--repeat", type=int, default=3, help="alternating runs; medians reported")
    ap.add_argument("--against", default=None, help="another checkout's root (e.g. /work/main)")
    ap.add_argument("--controller", default="Q2")
    args = ap.parse_args()
    from saps.control import design_lqg, resolve_controller
    from saps.params import load_vehicle
    from saps.simulate import RunSettings
    p = load_vehicle()
    design = design_lqg(p, resolve_controller(args.controller), name=args.controller)
    s = RunSettings(model="detailed", speed=SPEED, duration=args.duration, seed=1)
    sim = args.duration + SETTLE
    steps = int(round(sim / s.dt))
    impls = {"this": case_runner("saps", args.controller, args.duration)}
    if args.against:
        load_package(args.against)
        impls["against"] = case_runner("saps_against", args.controller, args.duration)
    print(f"load average {', '.join(f'{x:.2f}' for x in os.getloadavg())}; CPU affinity "
          f"{sorted(os.sched_getaffinity(0))}; {args.duration:g} s + {SETTLE:g} s lead-in, "
          f"230 km/h, seed 1, {args.repeat} alternating repeats"
          + (f"; against {args.against}" if args.against else ""))
    cases = (("passive", None), (args.controller, design))
    controlled = {"passive": False, args.controller: True}
    print(f"\n  {'case':>8} {'code':>8} {'CPU s':>7} {'RTF cpu':>8} {'wall s':>7} {'RTF':>6} "
          f"{'us/step cpu':>12}")
    for label, d in cases:
        cpu = {k: [] for k in impls}
        wall = {k: [] for k in impls}
        last = {}
        for r in range(max(1, args.repeat)):
            order = list(impls) if r % 2 == 0 else list(impls)[::-1]
            for k in order:
                res, w, c = impls[k](controlled[label])
                cpu[k].append(c)
                wall[k].append(w)
                last[k] = res
        for k in impls:
            c, w = float(np.median(cpu[k])), float(np.median(wall[k]))
            print(f"  {label:>8} {k:>8} {c:7.2f} {sim / c:8.1f} {w:7.2f} {sim / w:6.1f} "
                  f"{c / steps * 1e6:12.1f}   CPU runs " + ", ".join(f"{x:.2f}" for x in cpu[k]))
        if "against" in impls:
            ratio = np.median(cpu["this"]) / np.median(cpu["against"])
            dn, db = compare(last["against"], last["this"])
            print(f"  {label:>8}: this / against CPU {ratio:.3f}; N_MVz differs by at most "
                  f"{100 * dn:.2e} %, band RMS by {100 * db:.2e} %")
    for label, d in cases:
        t, info = solver_timers(p, s, d)
        print(f"\n{label}, one run of this checkout: {info['steps']} steps, "
              f"{info['newton'] / info['steps']:.3f} Newton iterations per step, "
              f"{info['jacobians']} Jacobian(s); run CPU {info['cpu']:.2f} s "
              f"(build {info['build_cpu']:.2f} s)")
        print("  Exudyn timers, CPU us per step: " + ", ".join(
            f"{k} {v:.1f}" for k, v in t.items() if v >= 0.05))
    print("\npre-step pieces alone (us per call): " + ", ".join(
        f"{k} {v:.2f}" for k, v in pre_step_pieces(p, design).items()))
    print(f"load average {', '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
