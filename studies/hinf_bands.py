"""Where hinf-tuned-coupling puts the car-body vibration on the detailed plant (230 km/h,
60 s, seed 1): centre band RMS of passive, hinf and Q2-tuned in 1-8, 8-16, 16-40 and
40-80 Hz, and the change against passive (docs/control.md).
Run: .venv/bin/python studies/hinf_bands.py (about 1 min).
"""
import warnings

from saps.params import load_vehicle
from saps.run import Case, evaluate, simulate_case

BANDS = ((1.0, 8.0), (8.0, 16.0), (16.0, 40.0), (40.0, 80.0))
CONTROLLERS = ("passive", "hinf-tuned-coupling", "Q2-tuned")


def main():
    warnings.simplefilter("ignore")
    params = load_vehicle()
    out = {}
    for c in CONTROLLERS:
        r, _ = simulate_case(Case(model="detailed", controller=c, speed_kmh=230, duration=60.0,
                                  seed=1), params)
        out[c] = evaluate(r, bands=BANDS)["band_rms"]["centre"]
        print(c, {k: round(v, 4) for k, v in out[c].items()}, flush=True)
    for c in CONTROLLERS[1:]:
        print(c, "change vs passive:",
              {k: f"{100 * (out[c][k] / out['passive'][k] - 1):+.0f}%" for k in out[c]})


if __name__ == "__main__":
    main()
