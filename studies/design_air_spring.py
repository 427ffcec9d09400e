"""tz / ttheta / Q1 / Q2 at 157 and 230 km/h on the detailed-linear plant, each designed
on the 7-DOF-Coupling model with the air-spring Kelvin-Voigt equivalent at 1.5 Hz (the
vehicle file), 4 Hz or 8 Hz; the plant is always the nominal vehicle.  A diagnostic of
docs/status.md (issue 11): is the design model's air spring why tz loses at 157 km/h?

Prints, per speed, the passive centre N_MVz and centre band RMS (8-12, 8-16 Hz) and
front N_MVz, then each controller's change against passive.
Run: .venv/bin/python studies/design_air_spring.py (about 2 min).
"""
import warnings

from saps.params import load_vehicle, with_changes
from saps.run import Case, design_controller, evaluate, get_plant

BANDS = ((8.0, 12.0), (8.0, 16.0))


def run(params, ctrl, speed_kmh, f_eq):
    """(centre N_MVz, centre 8-12 Hz RMS, centre 8-16 Hz RMS, front N_MVz); the
    controller designed on ``params`` with the air-spring equivalent at ``f_eq``."""
    case = Case(model="detailed-linear", controller=ctrl, speed_kmh=speed_kmh, duration=60.0,
                seed=1).resolved().check()
    design = params if f_eq is None else with_changes(
        params, **{"secondary.equivalent_frequency": f_eq})
    m = evaluate(get_plant("detailed-linear")(case, params, design_controller(case, design)),
                 bands=BANDS)
    return (m["nmvz"]["centre"], m["band_rms"]["centre"]["8-12"],
            m["band_rms"]["centre"]["8-16"], m["nmvz"]["front"])


def main():
    warnings.simplefilter("ignore")
    params = load_vehicle()
    for v in (157, 230):
        p = run(params, "passive", v, None)
        print(v, "passive", [round(x, 4) for x in p], flush=True)
        for f in (None, 4.0, 8.0):
            for ctrl in ("tz", "ttheta", "Q1", "Q2"):
                r = run(params, ctrl, v, f)
                print(v, ctrl, f, "N_MVz c %+.0f%%  8-12 %+.0f%%  8-16 %+.0f%%  front %+.0f%%"
                      % tuple(100 * (r[i] / p[i] - 1) for i in range(4)), flush=True)


if __name__ == "__main__":
    main()
