"""Which change did what (issue 11): the default vehicle with one change undone at a time.

For each variant: the detailed model's mode nearest each of the paper's four
coupled modes (8.0 Hz bending + bogie bounce; 8.8, 10.9, 11.8 Hz bending +
bogie pitch), its frequency, bending share B and bogie share, "OK" when it is
within 3 % with B >= 0.15 and the right bogie motion (>= 0.15 and larger than
the other), and the speed of the centre maximum of the 5.45 m harmonic scan.
Run: ``.venv/bin/python studies/mode_ablation.py`` (about 3 min; the round-1
FE variant computes its own FE modes once).  Results: docs/detailed_modes.md.
"""
import tomllib
import warnings
from pathlib import Path

import numpy as np

from saps.detailed.carbody import carbody_modes
from saps.detailed.carbody.config import carbody_config_from_dict
from saps.detailed.linear import detailed_modes, harmonic_response, linearize
from saps.detailed.vehicle import build_detailed
from saps.params import load_vehicle, with_changes

warnings.simplefilter("ignore")
ROOT = Path(__file__).resolve().parents[1]
P = load_vehicle()
CFG = tomllib.loads(ROOT / "models" / "carbody_fe.toml".read_text())
TARGETS = [(8.0, "bogie_bounce", "bogie_pitch"), (8.8, "bogie_pitch", "bogie_bounce"),
           (10.9, "bogie_pitch", "bogie_bounce"), (11.8, "bogie_pitch", "bogie_bounce")]

def old_fe():
    d = {k: dict(v) if isinstance(v, dict) else v for k, v in CFG.items()}
    d["tuning"]["stiffness_factor"] = 0.944
    d["nonstructural"]["roof"], d["nonstructural"]["underframe"] = 0.20, 0.18
    return carbody_config_from_dict(d)

def summary(p, cfg=None):
    cb = carbody_modes(p, config=cfg) if cfg is not None else None
    ms = [m for m in detailed_modes(p, carbody=cb, speed=230 / 3.6, fmax=14.0) if m.damping_ratio < 0.999]
    out = []
    for f, part, other in TARGETS:
        near = [m for m in ms if abs(m.frequency_hz / f - 1) <= 0.06]
        def cost(m):
            P_ = m.participation
            return (abs(m.frequency_hz / f - 1) / 0.03) ** 2 + (max(0, .15 - P_["carbody_bending"]) / .05) ** 2 \
                + (max(0, .15 - P_[part]) / .05) ** 2 + (max(0, P_[other] - P_[part]) / .05) ** 2
        if near:
            m = min(near, key=cost); P_ = m.participation
            ok = abs(m.frequency_hz / f - 1) <= 0.03 and P_["carbody_bending"] >= .15 and P_[part] >= .15 and P_[part] > P_[other]
            out.append(f"{m.frequency_hz:5.2f} B{P_['carbody_bending']:.2f} {part[6:9]}{P_[part]:.2f} {'OK' if ok else '--'}")
        else:
            out.append("  none")
    model = build_detailed(p, cb, speed=230 / 3.6)
    lin = linearize(model)
    v = np.arange(150.0, 351.0, 1.0)
    r = harmonic_response(model, v / 3.6, lin=lin)[:, 1]
    return out, float(v[np.argmax(r)])

CHANGES = {
    "calibrated default (all changes)": ({}, None),
    "without the rotating arms": ({"primary.arm_length": 0.0, "primary.arm_pivot_height": 0.0}, None),
    "air spring: viscous damper 40 kN s/m, no reservoir": ({"secondary.reservoir_stiffness": 0.0, "secondary.orifice_damping": 0.0, "secondary.vertical_damping": 40e3, "secondary.vertical_stiffness": 0.70e6}, None),
    "car-body FE as in round 1 (E x 0.944)": ({}, "old_fe"),
    "converter as in round 1 (3 t on 19.4 Hz mounts)": ({"converter.mass": 3000.0, "converter.mount_frequency": 19.4}, None),
    "bogie heights as in round 1 (CG 0.75, levers 0.35/0.30)": ({"bogie.cg_height": 0.75, "traction_link.height": 0.40, "yaw_damper.height": 0.45}, None),
    "primary damping as in round 1 (10 kN s/m per damper)": ({"primary.vertical_damping": 20e3}, None),
    "traction link as in round 1 (15 MN/m)": ({"traction_link.stiffness": 15e6}, None),
}
for name, (ch, fe) in CHANGES.items():
    p = with_changes(P, **ch) if ch else P
    out, vpk = summary(p, old_fe() if fe else None)
    print(f"{name:55s} | " + " | ".join(out) + f" | harmonic peak {vpk:.0f} km/h", flush=True)
