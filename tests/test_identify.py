"""saps identify: recovery of known vehicle values from modes, mode matching
through a crossing, character checks, resonance speeds, the rewritten
vehicle file, and every bad-input path (exit 2)."""

import json
import re
import tomllib
from types import SimpleNamespace

import numpy as np
import pytest

from saps.cli import main
from saps.errors import SapsInputError
from saps.identify import (FitProblem, FreeValue, ResonanceTarget, Targets,
                           character_violation, check_free, classify_values, load_targets,
                           resonance_speed, rewrite_values)
from saps.params import REFERENCE_VEHICLE, load_vehicle, validate_model, with_changes

SPEED = 230 / 3.6
#: the three perturbed values (10-20 %): the bogie modes see them with a
#: well-conditioned Jacobian (condition number 12.6 in scaled variables,
#: python -c in docs/identify.md)
PERTURBATION = {"bogie.pitch_inertia": 1.18, "traction_link.stiffness": 0.85,
                "primary.vertical_stiffness": 1.12}


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def set_in_file(text, key, value):
    """Replace ``key = ...`` in its [section] of a vehicle file (the test's
    own editor, independent of saps.identify.rewrite_values)."""
    section, name = key.split(".")
    head = re.search(rf"^\[{section}\].*$", text, flags=re.M)
    nxt = re.search(r"^\[", text[head.end():], flags=re.M)
    end = head.end() + (nxt.start() if nxt else len(text[head.end():]))
    body, n = re.subn(rf"^({name}\s*=\s*)[^#\n]+?(\s*#|\s*$)", rf"\g<1>{value!r}\g<2>",
                      text[head.end():end], count=1, flags=re.M)
    assert n == 1, key
    return text[:head.end()] + body + text[end:]


def toml_value(v):
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v if isinstance(v, int) else float(v))


def targets_text(modes=(), resonances=(), bounds=None, fit=None):
    lines = ["[fit]"] + [f"{k} = {toml_value(v)}" for k, v in (fit or {}).items()]
    for m in modes:
        lines += ["", "[[mode]]"] + [f"{k} = {toml_value(v)}" for k, v in m.items()]
    for r in resonances:
        lines += ["", "[[resonance]]"] + [f"{k} = {toml_value(v)}" for k, v in r.items()]
    lines += ["", "[bounds]"] + [f"{k} = {toml_value(v)}" for k, v in (bounds or {}).items()]
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def truth():
    return load_vehicle(REFERENCE_VEHICLE)


@pytest.fixture(scope="module")
def measured(truth):
    """The 'measured' modes: those of the unperturbed reference vehicle."""
    from saps.detailed.linear import detailed_modes
    return [m for m in detailed_modes(truth, speed=SPEED, planar=True, fmax=16.0)
            if m.damping_ratio < 1.0]


def mode_targets(modes, damping=False):
    """What a measured mode shape tells: the part that moves most (at least
    half its share), for bogie modes the bogie motion and phase, and the
    damping ratio of the bogie modes."""
    out = []
    for m in modes:
        big = max(m.participation, key=m.participation.get)
        t = {"name": m.label[:28], "frequency": m.frequency_hz,
             "min_participation": {big: round(0.5 * m.participation[big], 3)}}
        if big.startswith("bogie_"):
            t["bogie_motion"] = big
            for phase in ("in phase", "opposite"):
                if f"({phase})" in m.label:
                    t["bogie_phase"] = phase.replace(" ", "_")
            if damping:
                t["damping_ratio"] = m.damping_ratio
        out.append(t)
    return out


def test_identify_recovers_three_perturbed_values(tmp_path, capsys, truth, measured):
    text = REFERENCE_VEHICLE.read_text()
    true = {k: float(getattr(getattr(truth, k.split(".")[0]), k.split(".")[1]))
            for k in PERTURBATION}
    for k, s in PERTURBATION.items():
        text = set_in_file(text, k, true[k] * s)
    vehicle = tmp_path / "perturbed.toml"
    vehicle.write_text(text)
    targets = tmp_path / "modes.toml"
    targets.write_text(targets_text(
        mode_targets(measured, damping=True), fit={"planar": True},
        bounds={k: [0.5 * v, 2.0 * v] for k, v in true.items()}))
    out = tmp_path / "identified.toml"
    code, stdout, err = run(capsys, "identify", "--vehicle", vehicle, "--targets", targets,
                            "--free", ",".join(PERTURBATION), "--out", out, "--json")
    assert code == 0, err
    r = json.loads(stdout)
    assert r["converged"] and r["checks_met"]
    assert r["n_evaluations"] <= 80                    # a few tens of model evaluations
    assert r["jacobian_condition"] < 100                # identifiable (measured 12.6)
    for k, v in true.items():
        assert r["values"][k]["start"] == pytest.approx(v * PERTURBATION[k], rel=1e-12)
        assert r["values"][k]["fitted"] == pytest.approx(v, rel=0.01), k
    assert r["max_frequency_error_percent"] < 0.01
    # the written file: the fitted values (6 digits), every other value and line kept
    new = load_vehicle(out)
    old = load_vehicle(vehicle)
    for k, v in true.items():
        sec, name = k.split(".")
        assert getattr(getattr(new, sec), name) == pytest.approx(v, rel=0.01)
    changed = {k for k in PERTURBATION}
    flat = lambda p: {f"{s}.{n}": v for s, d in p.model_dump(exclude={"source", "digest"}).items()
                      if isinstance(d, dict) for n, v in d.items()}
    assert {k: v for k, v in flat(new).items() if k not in changed} == \
        {k: v for k, v in flat(old).items() if k not in changed}
    new_text = out.read_text()
    assert new_text.startswith("# [saps identify ")
    kept = [ln for ln in text.splitlines() if ln.strip()]
    marked = [ln for ln in new_text.splitlines() if "[identified " in ln]
    assert len(marked) == 3
    for ln in marked:
        assert f"from {targets.name}: was " in ln and "max freq. error" in ln
        # the original comment of the line is still there
        assert any(ln.split("#", 1)[1].startswith(o.split("#", 1)[1])
                   for o in kept if "#" in o and o.split("=")[0] == ln.split("=")[0])
    assert sum(ln in new_text.splitlines() for ln in kept) == len(kept) - 3


def test_matching_follows_the_modes_through_a_crossing(truth, measured):
    """Bogie pitch inertia x1.5 and x1.6 moves the bogie pitch modes (9.34/9.46 Hz)
    below the converter + bending mode (7.93 Hz; with the issue-11 car-body FE):
    the targets must stay with the modes of their character, which frequency
    alone does not give."""
    picked = [m for m in measured if 7.5 < m.frequency_hz < 10.2]
    assert [m.label.split(" (")[0] for m in picked][1:3] == ["bogie pitch", "bogie pitch"]
    data = tomllib.loads(targets_text([{"frequency": m.frequency_hz} for m in picked],
                                      fit={"planar": True},
                                      bounds={"bogie.pitch_inertia": [1000.0, 6000.0]}))
    t = validate_model(Targets, data, "crossing")
    prob = FitProblem(truth, t, check_free(truth, t, ["bogie.pitch_inertia"]))
    e0 = prob.evaluate([0.0])
    assert all(abs(r["error_percent"]) < 1e-6 for r in e0.rows)
    for scale in (1.5, 1.6):
        e = prob.evaluate([np.log(scale)])
        got = [e.modes[k] for k in e.match]
        for m0, m in zip(picked, got):
            big0 = max(m0.participation, key=m0.participation.get)
            assert max(m.participation, key=m.participation.get) == big0, (scale, m.label)
        f = [m.frequency_hz for m in got]
        assert f[1] < f[0] and f[2] < f[0]               # the crossing did happen
        assert "opposite" in got[1].label and "in phase" in got[2].label


def mode(share, shape=None):
    return SimpleNamespace(participation=share, shape=shape)


def test_character_violation_closed_form():
    groups = {"bogie_bounce": ("b1.z", "b2.z"), "bogie_pitch": ("b1.ry", "b2.ry"),
              "bogie_longitudinal": ("b1.x", "b2.x"), "bogie_lateral": ("b1.y", "b2.y")}
    coords = ("b1.z", "b2.z", "b1.ry", "b2.ry", "b1.x", "b2.x", "b1.y", "b2.y")
    share = {"carbody_bending": 0.10, "bogie_bounce": 0.30, "bogie_pitch": 0.40,
             "bogie_longitudinal": 0.05, "bogie_lateral": 0.0}
    shape = np.array([1, 0.5, 1, -1, 0, 0, 0, 0], complex)
    t = validate_model(Targets, {"mode": [{"frequency": 8.0,
                                           "min_participation": {"carbody_bending": 0.25},
                                           "max_participation": {"bogie_pitch": 0.3},
                                           "bogie_motion": "bogie_bounce",
                                           "bogie_phase": "in_phase"}],
                                 "bounds": {}}, "t").mode[0]
    c, fails = character_violation(t, mode(share, shape), groups, coords)
    # 0.15 short of bending, 0.10 too much pitch, bounce 0.10 below pitch; bounce
    # coordinates 1 and 0.5 in phase: rho = 2 * 0.5 / 1.25 = 0.8 > 0 (met)
    assert c == pytest.approx(0.15 + 0.10 + 0.10)
    assert len(fails) == 3
    t2 = t.model_copy(update={"bogie_phase": "opposite", "bogie_motion": None,
                              "min_participation": {}, "max_participation": {}})
    c2, fails2 = character_violation(t2, mode(share, shape), groups, coords)
    # largest bogie group is pitch, coordinates 1 and -1: rho = -1, opposite: met
    assert c2 == 0 and not fails2
    t3 = t2.model_copy(update={"bogie_phase": "in_phase"})
    assert character_violation(t3, mode(share, shape), groups, coords)[0] == pytest.approx(1.0)
    t4 = t2.model_copy(update={"bogie_phase": None, "bogie_motion": "bogie_lateral"})
    assert character_violation(t4, mode(share, shape), groups, coords)[0] == pytest.approx(0.40)


def test_resonance_speed_is_the_local_maximum_of_the_response(truth):
    from saps.detailed.linear import harmonic_response, linearize
    from saps.detailed.vehicle import build_detailed
    model = build_detailed(truth, speed=157 / 3.6, planar=True)
    lin = linearize(model)
    t = ResonanceTarget(speed_kmh=157.0)
    v, found = resonance_speed(model, lin, t, truth.track.slab_length)
    # independent: a 0.005 km/h scan around the whole window's maximum
    lo, hi = t.window
    coarse = np.arange(lo, hi, 0.5)
    a = harmonic_response(model, coarse / 3.6, lin=lin)[:, 1]
    k = int(np.argmax(a))
    assert 0 < k < len(coarse) - 1
    fine = np.arange(coarse[k - 1], coarse[k + 1], 0.005)
    v_ref = fine[np.argmax(harmonic_response(model, fine / 3.6, lin=lin)[:, 1])]
    assert found and v == pytest.approx(v_ref, abs=0.01)
    # no local maximum in a window on the flank: the larger end, flagged
    v2, found2 = resonance_speed(model, lin, ResonanceTarget(speed_kmh=300.0,
                                                             window_kmh=[290.0, 310.0]), 5.45)
    assert not found2 and v2 in (290.0, 310.0)


def test_identify_fits_a_resonance_speed(tmp_path, capsys, truth):
    """One value from one resonance speed: the converter mount frequency (x1.15)
    from the centre peak near 157 km/h (7.9 Hz on the 5.45 m slab: the
    converter + bending mode, with the issue-11 car-body FE) of the
    unperturbed vehicle."""
    from saps.detailed.linear import linearize
    from saps.detailed.vehicle import build_detailed
    v_true = 157.0
    for _ in range(3):        # the model of a resonance target is linearised at its speed
        model = build_detailed(truth, speed=v_true / 3.6, planar=True)
        v_true, found = resonance_speed(model, linearize(model),
                                        ResonanceTarget(speed_kmh=v_true), truth.track.slab_length)
        assert found
    f_true = truth.converter.mount_frequency
    vehicle = tmp_path / "v.toml"
    vehicle.write_text(set_in_file(REFERENCE_VEHICLE.read_text(), "converter.mount_frequency",
                                   1.15 * f_true))
    targets = tmp_path / "res.toml"
    targets.write_text(targets_text(resonances=[{"speed_kmh": v_true}], fit={"planar": True},
                                    bounds={"converter.mount_frequency": [5.0, 30.0]}))
    code, out, err = run(capsys, "identify", "--vehicle", vehicle, "--targets", targets,
                         "--free", "converter.mount_frequency", "--json")
    assert code == 0, err
    r = json.loads(out)
    assert abs(r["targets_start"][0]["fitted"] - v_true) > 2.0     # the perturbation shows
    assert r["targets_fit"][0]["local_maximum"]
    assert r["values"]["converter.mount_frequency"]["fitted"] == pytest.approx(f_true, rel=0.01)


def test_rewrite_values_keeps_layout_and_adds_missing_keys():
    text = ("# head\n[bogie]                # frame\nmass = 2600.0         # Mt [A]\n"
            "pitch_inertia = 2.0e3 # Jt\n\n[primary]\nvertical_stiffness = 2.4e6\n")
    new = rewrite_values(text, {"bogie.mass": "2700.5", "primary.vertical_stiffness": "2.5e6",
                                "primary.extra": "1.0", "new.value": "3.0"},
                         lambda k, old: f"[was {old}]")
    lines = new.splitlines()
    assert lines[0] == "# head" and lines[1] == "[bogie]                # frame"
    assert lines[2] == "mass = 2700.5         # Mt [A] [was 2600.0]"     # '#' column kept
    assert lines[3] == "pitch_inertia = 2.0e3 # Jt"
    assert lines[6] == "vertical_stiffness = 2.5e6  # [was 2.4e6]"
    assert lines[7] == "extra = 1.0  # [was None]"
    assert lines[-2:] == ["[new]", "value = 3.0  # [was None]"]
    d = tomllib.loads(new)
    assert d["bogie"] == {"mass": 2700.5, "pitch_inertia": 2000.0}
    assert d["primary"] == {"vertical_stiffness": 2.5e6, "extra": 1.0}


# ---------------------------------------------------------------- bad input: exit 2
GOOD_BOUNDS = {"bogie.pitch_inertia": [1000.0, 4000.0]}


@pytest.mark.parametrize("free, body, fragments", [
    ("bogie.pitch_inertia", targets_text([{"frequency": -9.3}], bounds=GOOD_BOUNDS),
     ["mode[1].frequency", "the 1st [[mode]] table", "-9.3", "greater than 0"]),
    ("bogie.pitch_inertia", targets_text([{"frequency": 0.0}], bounds=GOOD_BOUNDS),
     ["mode[1].frequency", "0.0", "greater than 0"]),
    ("bogie.pitch_inertia", targets_text([{"frequency": 9.3}],
                                         bounds={"bogie.pitch_inertia": [3000.0, 1000.0]}),
     ["bounds.bogie.pitch_inertia", "3000.0", "LO < HI"]),
    ("bogie.pitch_inertia", targets_text([{"frequency": 9.3}],
                                         bounds={"bogie.pitch_inertia": [2500.0, 4000.0]}),
     ["bounds.bogie.pitch_inertia", "start value 2000", "LO <= 2000 <= HI"]),
    ("bogie.pitch_inertia", targets_text([{"frequency": 9.3}],
                                         bounds={"bogie.pitch_inertia": [1000.0]}),
     ["bounds.bogie.pitch_inertia", "at least 2"]),
    ("bogie.pitch_inertia", targets_text([{"frequency": 9.3, "wieght": 2.0}], bounds=GOOD_BOUNDS),
     ["mode[1].wieght", "not known", "damping_ratio"]),
    ("bogie.pitch_inertia", targets_text([{"frequency": 9.3}], bounds=GOOD_BOUNDS)
     + "\n[extra]\nx = 1.0\n", ["'extra'", "not known", "bounds"]),
    ("bogie.pitch_inertia", targets_text([{"frequency": 9.3}], bounds=GOOD_BOUNDS).replace(
        "frequency = 9.3", "frequency = nan"), ["mode[1].frequency", "finite"]),
    ("bogie.pitch_inertia", targets_text([{"frequency": 9.3, "weight": 0.0}], bounds=GOOD_BOUNDS),
     ["mode[1].weight", "greater than 0"]),
    ("bogie.pitch_inertia", targets_text([{"frequency": 9.3,
                                           "min_participation": {"carbody_bending": 1.5}}],
                                         bounds=GOOD_BOUNDS),
     ["min_participation.carbody_bending", "1.5"]),
    ("bogie.pitch_inertia", targets_text([{"frequency": 9.3, "bogie_motion": "bogie_roll"}],
                                         bounds=GOOD_BOUNDS), ["bogie_motion", "bogie_roll"]),
    ("bogie.pitch_inertia", targets_text(resonances=[{"speed_kmh": 180.0,
                                                      "window_kmh": [190.0, 200.0]}],
                                         bounds=GOOD_BOUNDS),
     ["resonance[1].window_kmh", "the 1st [[resonance]] table", "190.0",
      "LO < speed_kmh"]),
    ("bogie.pitch_inertia", targets_text(resonances=[{"speed_kmh": 500.0}], bounds=GOOD_BOUNDS),
     ["resonance[1].speed_kmh", "500.0", "less than or equal to 400"]),
    ("bogie.pitch_inertia", targets_text(bounds=GOOD_BOUNDS),
     ["at least one [[mode]] or [[resonance]]"]),
    # an entry is named as the file's reader counts it (from 1), as in the fit's messages
    ("bogie.pitch_inertia", targets_text([{"frequency": 9.3}, {"frequency": -1.0}],
                                         bounds=GOOD_BOUNDS),
     ["key 'mode[2].frequency' (the 2nd [[mode]] table)", "-1.0"]),
    ("bogie.pitch_inertia", targets_text([{"frequency": 9.3},
                                          {"frequency": 7.3,
                                           "min_participation": {"bogie_pitch": 0.5},
                                           "max_participation": {"bogie_pitch": 0.2}}],
                                         bounds=GOOD_BOUNDS),
     ["key 'mode[2].max_participation.bogie_pitch' (the 2nd [[mode]] table)", "0.2",
      ">= min_participation.bogie_pitch = 0.5"]),
    ("bogie.pitch_inertia", targets_text([{"frequency": 9.3}], fit={"tolerance": 0.0},
                                         bounds=GOOD_BOUNDS), ["fit.tolerance", "0.0"]),
    ("bogie.pitch_inertia", targets_text([{"frequency": 9.3}], fit={"speed_kmh": 0.5},
                                         bounds=GOOD_BOUNDS), ["fit.speed_kmh", "0.5"]),
    ("bogie.pitch_inertia", targets_text([{"frequency": 9.3}], fit={"planer": True},
                                         bounds=GOOD_BOUNDS), ["fit.planer", "planar"]),
    # free keys
    ("bogie.pitch_inertai", targets_text([{"frequency": 9.3}], bounds=GOOD_BOUNDS),
     ["--free", "bogie.pitch_inertai", "not a float value", "bogie.pitch_inertia"]),
    ("semi_active_damper.dampers_per_wheelset", targets_text([{"frequency": 9.3}],
                                                             bounds=GOOD_BOUNDS),
     ["dampers_per_wheelset", "not a float value"]),
    ("bogie.mass", targets_text([{"frequency": 9.3}], bounds=GOOD_BOUNDS),
     ["bounds.bogie.mass", "without bounds", "[LO, HI]"]),
    ("bogie.pitch_inertia", targets_text([{"frequency": 9.3}],
                                         bounds={**GOOD_BOUNDS, "bogie.pitch_inertai": [1.0, 2.0]}),
     ["bounds.bogie.pitch_inertai", "not a float value"]),
    ("bogie.pitch_inertia,bogie.pitch_inertia", targets_text([{"frequency": 9.3},
                                                              {"frequency": 7.3}],
                                                             bounds=GOOD_BOUNDS),
     ["--free", "twice"]),
    ("bogie.pitch_inertia,primary.vertical_stiffness",
     targets_text([{"frequency": 9.3}], bounds={**GOOD_BOUNDS,
                                                "primary.vertical_stiffness": [1e6, 4e6]}),
     ["2 free keys", "only 1 target"]),
    ("bogie.half_wheelbase", targets_text([{"frequency": 9.3}],
                                          bounds={"bogie.half_wheelbase": [1.0, 9.0]}),
     ["bounds.bogie.half_wheelbase", "not valid at this bound", "half_pivot_distance"]),
    ("carbody.mass", targets_text([{"frequency": 9.3}], bounds={"carbody.mass": [3e4, 4e4]}),
     ["carbody.mass", "car-body FE model depends"]),
])
def test_identify_bad_targets_exit_2(tmp_path, capsys, free, body, fragments):
    f = tmp_path / "targets.toml"
    f.write_text(body)
    code, out, err = run(capsys, "identify", "--vehicle", REFERENCE_VEHICLE, "--targets", f,
                         "--free", free)
    assert code == 2, err
    assert "Traceback" not in err and err.count("\n") >= 1
    for frag in fragments:
        assert frag in err, (frag, err)


@pytest.mark.parametrize("free, mode, fragments", [
    ("bogie.pitch_inertia", {"frequency": 3.0}, ["mode[1].frequency", "3.0", "+-25 %",
                                                  "match_window"]),
    ("bogie.pitch_inertia", {"frequency": 9.3, "min_participation": {"carbody_bend": 0.2}},
     ["mode[1].min_participation", "carbody_bend", "carbody_bending"]),
    ("carbody.bending_frequency", {"frequency": 9.3}, ["carbody.bending_frequency",
                                                        "changes none of the targets"]),
    ("bogie.pitch_inertia", [{"frequency": 9.3}, {"frequency": 3.0}],
     ["key 'mode[2].frequency'", "the 2nd [[mode]] table: no free model mode"]),
    ("bogie.pitch_inertia", [{"frequency": 9.3}, {"frequency": 7.3,
                                                  "max_participation": {"bogey": 0.2}}],
     ["key 'mode[2].max_participation'", "the 2nd [[mode]] table: unknown", "bogey"]),
])
def test_identify_bad_targets_for_the_model_exit_2(tmp_path, capsys, free, mode, fragments):
    f = tmp_path / "targets.toml"
    f.write_text(targets_text(mode if isinstance(mode, list) else [mode], fit={"planar": True},
                              bounds={**GOOD_BOUNDS, "carbody.bending_frequency": [8.0, 14.0]}))
    code, out, err = run(capsys, "identify", "--vehicle", REFERENCE_VEHICLE, "--targets", f,
                         "--free", free)
    assert code == 2, err
    assert str(f) in err or "--free" in err
    for frag in fragments:
        assert frag in err, (frag, err)


def test_identify_cli_file_errors_exit_2(tmp_path, capsys):
    code, _, err = run(capsys, "identify", "--vehicle", REFERENCE_VEHICLE, "--targets",
                       tmp_path / "missing.toml", "--free", "bogie.pitch_inertia")
    assert code == 2 and "missing.toml" in err and "not found" in err
    f = tmp_path / "broken.toml"
    f.write_text("[[mode]\nfrequency = 1\n")
    code, _, err = run(capsys, "identify", "--vehicle", REFERENCE_VEHICLE, "--targets", f,
                       "--free", "bogie.pitch_inertia")
    assert code == 2 and "broken.toml" in err and "TOML" in err
    f.write_text(targets_text([{"frequency": 9.3}], bounds=GOOD_BOUNDS))
    copy = tmp_path / "vehicle.toml"
    copy.write_text(REFERENCE_VEHICLE.read_text())
    code, _, err = run(capsys, "identify", "--vehicle", copy, "--targets", f,
                       "--free", "bogie.pitch_inertia", "--out", copy)
    assert code == 2 and "--out" in err and "overwrite" in err


def test_load_targets_flattens_dotted_and_quoted_bounds(tmp_path):
    f = tmp_path / "t.toml"
    f.write_text('[[mode]]\nfrequency = 9.3\n[bounds]\nbogie.pitch_inertia = [1.0, 2.0]\n'
                 '"primary.vertical_stiffness" = [1e6, 3e6]\n[bounds.traction_link]\n'
                 'stiffness = [0.0, 2e7]\n')
    t = load_targets(f)
    assert t.bounds == {"bogie.pitch_inertia": [1.0, 2.0],
                        "primary.vertical_stiffness": [1e6, 3e6],
                        "traction_link.stiffness": [0.0, 2e7]}
    assert t.fit.speed_kmh == 230.0 and t.digest


def test_example_targets_file_is_valid(truth):
    from pathlib import Path
    t = load_targets(Path(__file__).parent.parent / "studies" / "identify_paper_modes.toml")
    assert [m.frequency for m in t.mode] == [8.0, 8.8, 10.9, 11.8]
    assert [r.speed_kmh for r in t.resonance] == [157.0, 173.0, 212.0, 230.0]
    fvs = check_free(truth, t, ["bogie.pitch_inertia", "traction_link.stiffness"])
    assert [fv.log for fv in fvs] == [True, True]
    with pytest.raises(SapsInputError, match="without bounds"):
        check_free(truth, t, ["carbody.pitch_inertia"])
    with_changes(truth, **{k: lo for k, (lo, hi) in t.bounds.items()})


def test_identify_not_converged_exit_3_and_no_file(tmp_path, capsys):
    f = tmp_path / "targets.toml"
    f.write_text(targets_text([{"frequency": 8.9, "bogie_motion": "bogie_pitch",
                                "bogie_phase": "in_phase"}],
                              fit={"planar": True, "max_evaluations": 5}, bounds=GOOD_BOUNDS))
    out = tmp_path / "new.toml"
    code, stdout, err = run(capsys, "identify", "--vehicle", REFERENCE_VEHICLE, "--targets", f,
                            "--free", "bogie.pitch_inertia", "--out", out)
    assert code == 3, err
    assert "did not converge" in err and "maximum number of evaluations" in err
    assert "NOT converged" in stdout and not out.exists()


# ---------------------------------------------------------------- what the targets identify
def test_classify_values_closed_forms():
    """sigma = tau / |dr/du| for one value; a value at its bound with the cost
    falling beyond it is the bound's, and the other's sigma is that with it held
    (J = [[1, 1], [0, 1]]: tau alone, tau sqrt(2) with both free)."""
    tau = 0.01
    fv = FreeValue("bogie.pitch_inertia", 1550.0, 800.0, 3000.0)      # log: span ln(3.75)
    span = np.log(3000.0 / 800.0)
    v = classify_values(np.array([[0.5]]), np.array([0.001]), [0.0], [fv], tau)[fv.key]
    assert v.status == "identified" and v.uncertainty_percent == pytest.approx(100 * tau / 0.5)
    # the audit's case: |dr/du| = 2.4e-4, tau / 2.4e-4 = 42 > span / 4 = 0.33
    v = classify_values(np.array([[2.4e-4]]), np.array([0.0665]), [0.0], [fv], tau)[fv.key]
    assert v.status == "not identifiable" and v.sigma_u == pytest.approx(tau / 2.4e-4)
    # just either side of the criterion 4 sigma = span: |dr/du| = 4 tau / span
    edge = 4 * tau / span
    assert classify_values([[1.001 * edge]], [0.0], [0.0], [fv], tau)[fv.key].status == \
        "identified"
    assert classify_values([[0.999 * edge]], [0.0], [0.0], [fv], tau)[fv.key].status == \
        "not identifiable"
    # at the upper bound, r = a (u - u_true) with u_true beyond it: g = a r < 0
    a, u_hi = 0.5, np.log(3000.0 / 1550.0)
    u_true = u_hi + 0.05
    v = classify_values([[a]], [a * (u_hi - u_true)], [u_hi], [fv], tau)[fv.key]
    assert v.status == "at upper bound" and v.uncertainty_percent is None
    assert v.unconstrained == pytest.approx(1550.0 * np.exp(u_true), rel=1e-12)
    # at the bound but the targets pull back inside: not the bound's
    v = classify_values([[a]], [a * (u_hi - (u_hi - 0.05))], [u_hi], [fv], tau)[fv.key]
    assert v.status == "identified"
    # the same at the lower bound: r = a (u - u_true), u_true below it or above it
    u_lo = np.log(800.0 / 1550.0)
    v = classify_values([[a]], [a * 0.05], [u_lo], [fv], tau)[fv.key]
    assert v.status == "at lower bound" and v.unconstrained == pytest.approx(
        1550.0 * np.exp(u_lo - 0.05), rel=1e-12)
    assert classify_values([[a]], [-a * 0.05], [u_lo], [fv], tau)[fv.key].status == "identified"
    # 0.1 % (1e-3 in u) from the bound is at it, 0.2 % is not
    assert classify_values([[a]], [a * 0.05], [u_lo + 0.9e-3], [fv], tau)[fv.key].at_bound
    assert not classify_values([[a]], [a * 0.05], [u_lo + 2e-3], [fv], tau)[fv.key].at_bound
    # a value at the bound and unseen by the targets is not identifiable, not "at bound"
    v = classify_values([[2.4e-4]], [0.0665], [u_lo], [fv], tau)[fv.key]
    assert v.status == "not identifiable"
    # two values, the second at its upper bound: the first's sigma with the second held
    fv2 = FreeValue("primary.vertical_stiffness", 2.4e6, 0.0, 4.8e6)     # linear: span 1
    J = np.array([[1.0, 1.0], [0.0, 1.0]])
    u2_hi = fv2.u_bounds[1]
    r = np.array([0.0, -0.02])                                         # g_2 = -0.02 < 0
    both = classify_values(J, r, [0.0, u2_hi], [fv, fv2], tau)
    assert both[fv2.key].status == "at upper bound"
    assert both[fv.key].status == "identified" and both[fv.key].sigma_u == pytest.approx(tau)
    free_both = classify_values(J, [0.0, 0.0], [0.0, 0.0], [fv, fv2], tau)
    assert free_both[fv.key].sigma_u == pytest.approx(tau * np.sqrt(2))
    # linear scaling: sigma in % of the value is sigma_u (hi - lo) / v
    assert free_both[fv2.key].uncertainty_percent == pytest.approx(100 * tau * 4.8e6 / 2.4e6)
    # a null direction: both values of a pair seen only together
    pair = classify_values([[1.0, 1.0], [2.0, 2.0]], [0.0, 0.0], [0.0, 0.0], [fv, fv2], tau)
    assert [p.status for p in pair.values()] == ["not identifiable"] * 2
    assert pair[fv.key].uncertainty_percent is None


@pytest.mark.parametrize("tolerance, causes", [
    (None, ["beyond the targets' tolerance", "mode[1] frequency",
            "bogie.pitch_inertia is not identifiable"]),
    (0.2, ["bogie.pitch_inertia is not identifiable"]),
])
def test_identify_unidentifiable_value_exit_3_and_no_file(tmp_path, capsys, tolerance, causes):
    """A target 7 % below the bogie bounce mode (7.28 Hz) that bogie pitch
    inertia cannot move (bounce and pitch of a symmetric bogie are uncoupled):
    the fit runs the value to a bound for nothing. Not an identification:
    exit 3 with the cause, no file; with a loose tolerance the residual passes,
    the value still does not."""
    f = tmp_path / "targets.toml"
    fit = {"planar": True} | ({"tolerance": tolerance} if tolerance else {})
    f.write_text(targets_text([{"frequency": 6.8}], fit=fit, bounds=GOOD_BOUNDS))
    out = tmp_path / "new.toml"
    code, stdout, err = run(capsys, "identify", "--vehicle", REFERENCE_VEHICLE, "--targets", f,
                            "--free", "bogie.pitch_inertia", "--out", out, "--json")
    assert code == 3, err
    for c in causes:
        assert c in err, (c, err)
    assert ("beyond the targets' tolerance" in err) == (tolerance is None)
    assert "no vehicle file written" in err and not out.exists()
    r = json.loads(stdout)
    assert r["values"]["bogie.pitch_inertia"]["identification"] == "not identifiable"
    assert not r["accepted"] and r["written_to"] is None
    assert r["targets_fit"][0]["label"].startswith("bogie bounce")
    # the targets hardly see it: sigma at the tolerance far beyond the bounds' span ln 4
    assert r["values"]["bogie.pitch_inertia"]["uncertainty_percent"] > 100 * np.log(4.0) / 4


def test_identify_unreachable_targets_exit_3(tmp_path, capsys, measured):
    """Both bogie pitch modes 3 % apart in opposite directions: the pitch
    inertia moves both the same way, so the best fit leaves ~3 % each; the value
    is identified, the residuals are not within the 1 % tolerance."""
    pitch = [m for m in measured if m.label.startswith("bogie pitch")]
    assert len(pitch) == 2
    f = tmp_path / "targets.toml"
    f.write_text(targets_text([{"frequency": m.frequency_hz * s, "bogie_motion": "bogie_pitch"}
                               for m, s in zip(pitch, (0.97, 1.03))],
                              fit={"planar": True}, bounds=GOOD_BOUNDS))
    out = tmp_path / "new.toml"
    code, stdout, err = run(capsys, "identify", "--vehicle", REFERENCE_VEHICLE, "--targets", f,
                            "--free", "bogie.pitch_inertia", "--out", out)
    assert code == 3, err
    assert "beyond the targets' tolerance fit.tolerance = 0.01" in err and "not identifiable" \
        not in err
    assert "identified: +-" in stdout and "FAILED:" in stdout and not out.exists()


def test_identify_value_at_its_bound(tmp_path, capsys, truth, measured):
    """Bogie pitch inertia (true 2000, start 1700) bounded to <= 1980: the fit
    ends at the bound, which then decides the value. It is reported as at its
    upper bound, with no uncertainty as if free, the targets' own value (a
    Gauss-Newton estimate: near the true 2000), and the written file says so;
    the primary stiffness, free, is identified (its uncertainty with the pitch
    inertia held at the bound)."""
    text = set_in_file(REFERENCE_VEHICLE.read_text(), "bogie.pitch_inertia", 1700.0)
    vehicle = tmp_path / "v.toml"
    vehicle.write_text(text)
    bogie = [m for m in measured if m.label.startswith(("bogie pitch", "bogie bounce"))]
    assert len(bogie) == 4
    targets = tmp_path / "bogie_modes.toml"
    targets.write_text(targets_text(mode_targets(bogie), fit={"planar": True},
                                    bounds={"bogie.pitch_inertia": [1000.0, 1980.0],
                                            "primary.vertical_stiffness": [1.2e6, 4.8e6]}))
    out = tmp_path / "identified.toml"
    code, stdout, err = run(capsys, "identify", "--vehicle", vehicle, "--targets", targets,
                            "--free", "bogie.pitch_inertia,primary.vertical_stiffness",
                            "--out", out, "--json")
    assert code == 0, err
    r = json.loads(stdout)
    assert r["accepted"] and r["within_tolerance"] and r["written_to"] == str(out)
    pitch, kz = r["values"]["bogie.pitch_inertia"], r["values"]["primary.vertical_stiffness"]
    assert pitch["fitted"] == pytest.approx(1980.0, rel=1e-6)
    assert pitch["identification"] == "at upper bound" and pitch["uncertainty_percent"] is None
    assert pitch["unconstrained"] == pytest.approx(truth.bogie.pitch_inertia, rel=0.005)
    assert kz["identification"] == "identified" and 0 < kz["uncertainty_percent"] < 10
    assert kz["fitted"] == pytest.approx(truth.primary.vertical_stiffness, rel=0.02)
    lines = out.read_text().splitlines()
    marked = [ln for ln in lines if not ln.startswith("#") and "#" in ln and " [" in
              ln.split("#", 1)[1] and " from bogie_modes.toml: was " in ln]
    assert len(marked) == 2
    assert marked[0].startswith("pitch_inertia = 1980.0 ") and "[at upper bound " in \
        marked[0] and "the bound decides it" in marked[0] and "[identified" not in marked[0]
    assert marked[1].startswith("vertical_stiffness = ") and "[identified " in marked[1] \
        and "+-" in marked[1]
    assert any(ln.startswith("#   bogie.pitch_inertia: at upper bound") for ln in lines)
