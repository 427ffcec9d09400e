"""Where hinf-tuned-coupling puts the car-body vibration on the detailed plant (230 km/h,
60 s, seed 1): centre band RMS of passive, hinf and Q2-tuned in 1-8, 8-16, 16-40,
40-80 Hz.  Run: .venv/bin/python studies/hinf_bands.py (about 1 min).  docs/control.md."""
import warnings

from saps.params import load_vehicle
from saps.run import Case, simulate_case
from saps import comfort
warnings.simplefilter("ignore")
P = load_vehicle()
B = ((1.0, 8.0), (8.0, 16.0), (16.0, 40.0), (40.0, 80.0))
out = {}
for c in ("passive", "hinf-tuned-coupling", "Q2-tuned"):
    r, _ = simulate_case(Case(model="detailed", controller=c, speed_kmh=230, duration=60.0, seed=1), P)
    a = r.channels["a_centre"]
    out[c] = comfort.band_rms(a, r.fs, B)
    print(c, {k: round(v, 4) for k, v in out[c].items()}, flush=True)
for c in ("hinf-tuned-coupling", "Q2-tuned"):
    print(c, "change vs passive:", {k: f"{100*(out[c][k]/out['passive'][k]-1):+.0f}%" for k in out[c]})
