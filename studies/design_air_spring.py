"""tz / ttheta / Q1 / Q2 at 157 and 230 km/h on the detailed-linear plant, each designed
on the 7-DOF-Coupling model with the air-spring Kelvin-Voigt equivalent at 1.5 Hz (the
vehicle file), 4 Hz or 8 Hz; the plant is always the nominal vehicle.  A diagnostic of
docs/status.md (issue 11): is the design model's air spring why tz loses at 157 km/h?
Run: .venv/bin/python studies/design_air_spring.py (about 2 min)."""
import warnings
warnings.simplefilter("ignore")
import numpy as np
from saps.params import load_vehicle, with_changes
from saps.run import Case, design_controller, get_plant, evaluate
from saps import comfort
P = load_vehicle()
def band(a, fs, lo, hi):
    return comfort.band_rms(a, fs, ((lo, hi),))[f"{lo:g}-{hi:g}"]
def run(ctrl, v, f_eq):
    c = Case(model="detailed-linear", controller=ctrl, speed_kmh=v, duration=60.0, seed=1).resolved().check()
    pd = P if f_eq is None else with_changes(P, **{"secondary.equivalent_frequency": f_eq})
    ctl = design_controller(c, pd)
    r = get_plant("detailed-linear")(c, P, ctl)
    fs = r.fs
    a = r.channels["a_centre"] if "a_centre" in r.channels else r.channels["floor_centre"]
    m = evaluate(r)
    return m["nmvz"]["centre"], band(a, fs, 8, 12), band(a, fs, 8, 16), m["nmvz"]["front"]
for v in (157, 230):
    p = run("passive", v, None)
    print(v, "passive", [round(x, 4) for x in p], flush=True)
    for f in (None, 4.0, 8.0):
        for ctrl in ("tz", "ttheta", "Q1", "Q2"):
            r = run(ctrl, v, f)
            print(v, ctrl, f, "N_MVz c %+.0f%%  8-12 %+.0f%%  8-16 %+.0f%%  front %+.0f%%" % tuple(100 * (r[i] / p[i] - 1) for i in (0, 1, 2, 3)), flush=True)
