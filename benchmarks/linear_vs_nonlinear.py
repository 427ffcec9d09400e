"""The linearised detailed plant against the nonlinear Exudyn plant (issue 15).

For passive and Q2 at 157, 230 and 350 km/h (seed 1, 60 s after the 1 s
lead-in, default vehicle and track, controller at 1 kHz) it compares

* N_MVz at the car-body front and centre (target: within 3 %),
* band RMS 1-8 and 8-16 Hz, front, centre, rear (within 5 %),
* the PSD 0.5-20 Hz, front and centre (within a factor 1.5 wherever the
  nonlinear PSD is above 1 % of its peak in that band; Welch, 0.125 Hz),

and prints the wall and CPU times side by side (the linear plant's set-up
from the disk cache included: its in-memory copies are cleared before each
run), then times the command of the issue's target
``saps run --model detailed-linear --speed 230 --controller Q2 --duration 60``
as a subprocess (whole command, and the run's own wall time).

Run:  .venv/bin/python benchmarks/linear_vs_nonlinear.py [--duration 60] [--speeds 157,230,350]
                                                          [--nl-dt 0.00025]
(about 10 s per nonlinear case on an idle core at the default 1 ms step, 4x
that at 0.25 ms).  ``--nl-dt`` sets the nonlinear plant's solver step (the
controller stays at 1 kHz, its results are compared on the 1 ms grid):
the closed-loop comparison at the default 1 ms mostly measures the
nonlinear plant's own step error.
"""

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from saps import comfort
from saps.control import design_lqg, resolve_controller
from saps.detailed import linear_plant as L
from saps.detailed.closed_loop import simulate_detailed_case
from saps.params import load_vehicle
from saps.simulate import RunSettings, evaluate

NMVZ_TOL, BAND_TOL, PSD_FACTOR = 0.03, 0.05, 1.5


def _timed(fn):
    t0, c0 = time.perf_counter(), time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = fn()
    return r, time.perf_counter() - t0, time.process_time() - c0


def _psd_factor(a_lin, a_nl, fs):
    f, S1 = comfort.psd(a_lin, fs)
    _, S2 = comfort.psd(a_nl, fs)
    band = (f >= 0.5) & (f <= 20.0)
    big = band & (S2 > 0.01 * S2[band].max())
    r = S1[big] / S2[big]
    k = int(np.argmax(np.maximum(r, 1 / r)))
    return float(max(r[k], 1 / r[k])), float(f[big][k])


def compare(p, speed_kmh, controller, duration, seed, nl_dt=1e-3):
    s = RunSettings(model="detailed", speed=speed_kmh / 3.6, duration=duration, seed=seed)
    design = None if controller == "passive" else design_lqg(
        p, resolve_controller(controller), name=controller)
    L.linear_plant(p, s.speed)                    # make sure the disk cache holds it
    L._MEMORY.clear()
    L._DISCRETE.clear()
    lin, w_lin, c_lin = _timed(lambda: L.simulate_linear_case(p, s, design=design))
    s_nl = dataclasses.replace(s, dt=nl_dt)
    nl, w_nl, c_nl = _timed(lambda: simulate_detailed_case(p, s_nl, design=design,
                                                           rate=1.0 / s.dt))
    q = int(round(s.dt / nl_dt))              # on the linear run's grid (every q-th sample)
    if q > 1:
        nl.t = nl.t[::q]
        nl.channels = {k: v[::q] for k, v in nl.channels.items()}
        nl.settings = dataclasses.replace(nl.settings, dt=s.dt)
    el, en = evaluate(lin), evaluate(nl)
    row = {"speed": speed_kmh, "controller": controller, "wall_lin": w_lin, "wall_nl": w_nl,
           "cpu_lin": c_lin, "cpu_nl": c_nl, "cache": lin.meta["linear_plant"]["cache"],
           "contact": lin.meta["contact_check"]["max_dynamic_to_static"],
           "contact_loss_nl": nl.meta.get("contact_loss", {}).get("count", 0)}
    for pos in ("front", "centre"):
        row[f"nmvz_{pos}"] = (el["nmvz"][pos], en["nmvz"][pos])
        row[f"psd_{pos}"] = _psd_factor(lin.channels[f"a_{pos}"], nl.channels[f"a_{pos}"], lin.fs)
    row["band"] = {(pos, b): (el["band_rms"][pos][b], en["band_rms"][pos][b])
                   for pos in ("front", "centre", "rear") for b in el["band_rms"][pos]}
    return row


class _NullController:
    """The controller interface with no work: isolates the plant's share of a step."""

    def __init__(self, n_states):
        self.f = np.zeros(8)
        self.uref = np.zeros(4)
        self.dampers = type("D", (), {"demand": np.zeros(8)})()
        self.lqg = type("L", (), {"x": np.zeros(n_states)})()

    def step(self, ys, v):
        return self.f


def breakdown(p, duration, repeat=3):
    """CPU time per 1 ms step: SAPSController.step alone, the plant loop with
    a controller that does nothing, the whole closed loop; and the set-up."""
    from saps.damper import SAPSController
    s = RunSettings(model="detailed-linear", speed=230 / 3.6, duration=duration, seed=1)
    design = design_lqg(p, resolve_controller("Q2"), name="Q2")
    c0 = time.process_time()
    L._MEMORY.clear()
    L._DISCRETE.clear()
    lp = L.linear_plant(p, s.speed)
    c1 = time.process_time()
    W, _ = L.rail_inputs(lp, s.track, duration, s.dt, s.seed, track=p.track)
    c2 = time.process_time()
    dp = L._discrete(lp, s.dt, passive=False)
    c3 = time.process_time()
    N = W.shape[0] - 1
    ctrl = SAPSController(design, p, s.dt)
    rng = np.random.default_rng(0)
    ys, v = 0.1 * rng.standard_normal((N, 7)), 0.02 * rng.standard_normal((N, 8))
    res = {"controller step alone": [], "plant loop, null controller": [], "closed loop": []}
    for _ in range(repeat):
        ctrl.reset()
        t = time.process_time()
        for k in range(N):
            ctrl.step(ys[k], v[k])
        res["controller step alone"].append(time.process_time() - t)
        t = time.process_time()
        L.closed_loop_outputs(dp, W, _NullController(len(ctrl.lqg.x)))
        res["plant loop, null controller"].append(time.process_time() - t)
        ctrl.reset()
        t = time.process_time()
        L.closed_loop_outputs(dp, W, ctrl)
        res["closed loop"].append(time.process_time() - t)
    print(f"\nwhere the time goes (CPU time, Q2 at 230 km/h, {N} steps of 1 ms, best of {repeat}):")
    print(f"  set-up: linear plant from the disk cache {c1 - c0:.3f} s, rail input "
          f"{c2 - c1:.3f} s, discretisation {c3 - c2:.3f} s ({lp.n_states} states)")
    for label, v_ in res.items():
        print(f"  {label:>28}: {1e6 * min(v_) / N:6.2f} us per step ({min(v_):.2f} s)")


def modes_check(p, speeds, h=1e-3, fmax=20.0):
    """ln(z)/h of the discrete passive plant against the modes of ``saps modes
    --model detailed`` (0-20 Hz, the same matching as the test): the largest
    relative difference in frequency and in damping ratio per speed."""
    from saps.detailed.linear import detailed_modes
    print(f"\neigenvalues ln(z)/h of the discrete passive plant (h = {1e3 * h:g} ms) vs "
          f"saps modes --model detailed, 0-{fmax:g} Hz (target 0.1 %):")
    for v in speeds:
        lp = L.linear_plant(p, v / 3.6)
        lam = L._discrete(lp, h, passive=True).continuous_eigenvalues()
        lam = lam[np.isfinite(lam) & (lam.imag >= 0)]
        f, zeta = np.abs(lam) / (2 * np.pi), -lam.real / np.abs(lam)
        modes = detailed_modes(p, speed=v / 3.6, fmax=fmax)
        df = dz = 0.0
        for m in modes:
            k = np.argmin(np.abs(f - m.frequency_hz) / m.frequency_hz
                          + np.abs(zeta - m.damping_ratio))
            df = max(df, abs(f[k] / m.frequency_hz - 1))
            dz = max(dz, abs(zeta[k] / m.damping_ratio - 1) if m.damping_ratio > 1e-4 else 0.0)
        extra = int(np.sum(f <= fmax)) - len(modes)
        print(f"  {v:5.0f} km/h: {len(modes)} modes, worst frequency {100 * df:.1e} %, "
              f"worst damping ratio {100 * dz:.1e} %, plant modes not in the modal "
              f"analysis: {extra}")


def _rel(pair):
    return pair[0] / pair[1] - 1


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--speeds", default="157,230,350")
    ap.add_argument("--controllers", default="passive,Q2")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--nl-dt", type=float, default=1e-3,
                    help="solver step of the nonlinear plant [s] (controller at 1 kHz in both; "
                         "results compared on the 1 ms grid)")
    ap.add_argument("--no-cli", action="store_true", help="skip the timed saps run command")
    ap.add_argument("--speed-only", action="store_true",
                    help="only the time breakdown and the timed command (no nonlinear runs)")
    ap.add_argument("--modes-only", action="store_true",
                    help="only the eigenvalue check against saps modes --model detailed")
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    p = load_vehicle()
    if args.modes_only:
        modes_check(p, [float(v) for v in args.speeds.split(",")])
        return
    if args.speed_only:
        breakdown(p, args.duration)
        if not args.no_cli:
            time_command()
        return
    rows = [compare(p, float(v), c, args.duration, args.seed, args.nl_dt)
            for v in args.speeds.split(",") for c in args.controllers.split(",")]

    print(f"\n{args.duration:g} s (+1 s lead-in), seed {args.seed}, nonlinear solver step "
          f"{1e3 * args.nl_dt:g} ms: linear / nonlinear")
    print(f"{'km/h':>5} {'ctrl':>8} | {'N_MVz front':>21} {'N_MVz centre':>21} | "
          f"{'worst band RMS':>24} | {'PSD front':>14} {'PSD centre':>14} | "
          f"{'wall lin':>8} {'wall nl':>8} {'cpu lin':>7} {'cpu nl':>7} | dP/P0")
    ok = True
    for r in rows:
        nf, nc = r["nmvz_front"], r["nmvz_centre"]
        (bpos, bband), bpair = max(r["band"].items(), key=lambda kv: abs(_rel(kv[1])))
        pf, pc = r["psd_front"], r["psd_centre"]
        good = (abs(_rel(nf)) <= NMVZ_TOL and abs(_rel(nc)) <= NMVZ_TOL
                and all(abs(_rel(v)) <= BAND_TOL for v in r["band"].values())
                and pf[0] <= PSD_FACTOR and pc[0] <= PSD_FACTOR)
        ok &= good
        print(f"{r['speed']:5.0f} {r['controller']:>8} | "
              f"{nf[0]:.3f}/{nf[1]:.3f} {100 * _rel(nf):+6.2f}% "
              f"{nc[0]:.3f}/{nc[1]:.3f} {100 * _rel(nc):+6.2f}% | "
              f"{bpos:>6} {bband:>5} {100 * _rel(bpair):+6.2f}% | "
              f"{pf[0]:.3f}@{pf[1]:5.2f} {pc[0]:.3f}@{pc[1]:5.2f} | "
              f"{r['wall_lin']:8.2f} {r['wall_nl']:8.2f} {r['cpu_lin']:7.2f} {r['cpu_nl']:7.2f} | "
              f"{r['contact']:.2f}{'' if good else '  <- outside the targets'}")
    print("\nall band RMS (linear vs nonlinear, %):")
    for r in rows:
        print(f"{r['speed']:5.0f} {r['controller']:>8}: " + ", ".join(
            f"{pos} {b} {100 * _rel(v):+.2f}" for (pos, b), v in r["band"].items()))
    sim = args.duration + L.DETAILED_SETTLE
    for c in args.controllers.split(","):
        wl = [r["wall_lin"] for r in rows if r["controller"] == c]
        wn = [r["wall_nl"] for r in rows if r["controller"] == c]
        print(f"{c:>8}: linear {np.median(wl):.2f} s wall (real-time factor "
              f"{sim / np.median(wl):.0f} on {sim:g} s), nonlinear {np.median(wn):.2f} s "
              f"({sim / np.median(wn):.1f}); median over the speeds")
    print(f"targets (N_MVz {100 * NMVZ_TOL:g} %, band RMS {100 * BAND_TOL:g} %, "
          f"PSD x{PSD_FACTOR:g}): {'all met' if ok else 'NOT all met'}")

    modes_check(p, [float(v) for v in args.speeds.split(",")])
    breakdown(p, args.duration)
    if not args.no_cli:
        time_command()


def time_command():
    """The issue's target command, as a subprocess: its own wall time and the whole command's."""
    saps = Path(sys.executable).with_name("saps")
    cmd = [str(saps), "run", "--model", "detailed-linear", "--speed", "230", "--controller",
           "Q2", "--duration", "60", "--json"]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    total = time.perf_counter() - t0
    run_wall = json.loads(out.stdout)["wall_time_s"]
    print(f"\n$ saps {' '.join(cmd[1:])}\n  run wall time {run_wall:.2f} s (real-time factor "
          f"{60 / run_wall:.0f} on 60 s, {61 / run_wall:.0f} on 61 s with the lead-in); "
          f"whole command {total:.2f} s (Python start, imports, LQG design included)")

if __name__ == "__main__":
    main()
