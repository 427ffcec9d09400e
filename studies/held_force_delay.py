r"""Why the nonlinear detailed plant at its 1 ms step overstates the closed-loop
N_MVz against the linearised plant (docs/linear_plant.md): a measurement.

The controller holds each damper force ``f[k]`` over ``[t_k, t_k+1]``.  The
linear plant integrates that exactly (zero-order hold: the impulse of the step
is ``h f[k]``).  Exudyn's generalised-alpha (and Newmark, its trapezoidal
special case) enforces the equations of motion at the step ends, where the
load is the one set for the step that ends there, and integrates the
velocity with the weights of the trapezoidal rule; the impulse of step k is
then about ``h (f[k-1] + f[k]) / 2``: the force reaches the plant half a
step (0.5 ms) late.  A loop delay costs a feedback controller performance,
and it shrinks with the step (first order), as the nonlinear plant's
closed-loop N_MVz does (docs/linear_plant.md, its step-refinement table).

The check: the linear plant (its exact discrete matrices) run with the force
delivered as ``(1 - w) f[k] + w f[k-1]``, ``w = 0`` (ZOH, the linear plant's
own) and ``w = 1/2`` (the trapezoidal impulse), by a plain per-step loop of
this script (the controller is the one step object every plant calls; the
accelerometers feel ``f[k-1]`` directly at ``t_k``, as on both plants).  If
the half-step delay is the cause, ``w = 1/2`` gives the nonlinear plant's
1 ms N_MVz.  ``--nonlinear`` runs the nonlinear plant at 1 ms beside it.

The spectral radius and the Newton tolerances were ruled out on the
nonlinear plant first (Q2, 230 km/h, 60 s, seed 1, centre N_MVz): 0.4819 at
the default, 0.4820 with spectral radius 1.0, 0.4820 with Newmark
(beta 1/4, gamma 1/2), 0.4819 with Newton tolerances 1e-8 / 1e-8.

Run: .venv/bin/python studies/held_force_delay.py [--speeds 157,230,350]
[--nonlinear]  (about 5 s per speed; --nonlinear adds about 20 s per speed).
"""
import argparse
import warnings

import numpy as np

from saps import comfort
from saps.controllers import step_controller
from saps.detailed import linear_plant as L
from saps.params import load_vehicle
from saps.run import Case, design_controller, evaluate, simulate_case

POSITIONS = ("front", "centre")


def weighted_force_run(params, speed_kmh: float, weight_prev: float, controller="Q2",
                       duration=60.0, seed=1) -> dict:
    """N_MVz front/centre of the linear plant with the force of step k
    delivered as ``(1 - weight_prev) f[k] + weight_prev f[k-1]``."""
    case = Case(model="detailed-linear", speed_kmh=speed_kmh, controller=controller,
                duration=duration, seed=seed).resolved().check()
    design = design_controller(case, params)
    s = case.run_settings()
    lp = L.linear_plant(params, s.speed)
    dp = L._discrete(lp, s.dt, passive=False)
    W, _ = L.rail_inputs(lp, s.track, s.duration, s.dt, s.seed, L.DETAILED_SETTLE,
                         track=params.track)
    R = dp.input_terms(W)
    so, sv = lp.rows("sensor"), lp.rows("damper_velocity")
    rows = [list(lp.outputs[so]).index(f"sensor:carbody_{pos}") for pos in POSITIONS]
    ctrl = step_controller(design, params, s.dt, speed=s.speed)
    x, f_prev = np.zeros(lp.n_states), np.zeros(lp.Bu.shape[1])
    N = W.shape[0] - 1
    acc = np.empty((N + 1, len(rows)))
    for k in range(N + 1):
        o = lp.C @ x + lp.Du @ f_prev + lp.Dw @ W[k]
        ys = o[so]
        acc[k] = ys[rows]
        if k == N:
            break
        f = ctrl.step(ys, o[sv])
        x = dp.Phi @ x + dp.Gu @ ((1.0 - weight_prev) * f + weight_prev * f_prev) + R[k]
        f_prev = f
    keep = int(round(L.DETAILED_SETTLE / s.dt)) + 1          # the runs' rows after the lead-in
    return {pos: comfort.nmvz(acc[keep:, i], 1.0 / s.dt) for i, pos in enumerate(POSITIONS)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--speeds", default="157,230,350", metavar="KMH,KMH,...")
    ap.add_argument("--controller", default="Q2")
    ap.add_argument("--nonlinear", action="store_true",
                    help="also run the nonlinear detailed plant at its 1 ms step")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    params = load_vehicle()
    print(f"{args.controller}, 60 s, seed 1: N_MVz front / centre")
    print(f"{'km/h':>5} | {'linear, ZOH (w = 0)':>21} | {'linear, trapezoidal (w = 1/2)':>29}"
          + (f" | {'nonlinear, 1 ms':>17}" if args.nonlinear else ""))
    for v in (float(x) for x in args.speeds.split(",")):
        zoh = weighted_force_run(params, v, 0.0, args.controller)
        trap = weighted_force_run(params, v, 0.5, args.controller)
        line = (f"{v:5.0f} | {zoh['front']:9.4f} / {zoh['centre']:7.4f}   | "
                f"{trap['front']:15.4f} / {trap['centre']:7.4f}   ")
        if args.nonlinear:
            r, _ = simulate_case(Case(model="detailed", speed_kmh=v, controller=args.controller,
                                      duration=60.0, seed=1), params)
            e = evaluate(r)["nmvz"]
            line += f"| {e['front']:7.4f} / {e['centre']:7.4f}"
        print(line, flush=True)


if __name__ == "__main__":
    main()
