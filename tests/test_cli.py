"""The saps command line: outputs and every error path (exit 2, no traceback)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from saps.cli import main
from saps.params import DEFAULT_VEHICLE, load_vehicle


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def bad_vehicle(tmp_path):
    f = tmp_path / "bad.toml"
    text = DEFAULT_VEHICLE.read_text()
    assert "mass = 3000.0                 # Mt" in text          # the bogie frame
    f.write_text(text.replace("mass = 3000.0                 # Mt", "mass = -2600.0 # Mt"))
    return f


def test_console_script_bad_input_exits_2_without_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "saps.cli", "run", "--speed", "999"],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "--speed" in proc.stderr and "999" in proc.stderr and "1..400 km/h" in proc.stderr


@pytest.mark.parametrize("argv, fragments", [
    (["run", "--speed", "0.5"], ["--speed", "0.5", "1..400 km/h"]),
    (["run", "--speed", "230", "--duration", "4"], ["--duration", "4", ">= 5 s"]),
    (["run", "--speed", "230", "--track", "granite"], ["granite", "chinese-ballastless"]),
    (["run", "--speed", "230", "--controller", "Q9"], ["--controller", "Q9", "Q2"]),
    (["run", "--speed", "230", "--weights", "cz=1e7,zz=1"], ["--weights", "zz", "ttheta"]),
    (["run", "--speed", "230", "--weights", "cz=-5"], ["cz", "-5", ">= 0"]),
    (["run", "--speed", "230", "--rate", "50"], ["--rate", "50", "200..100000 Hz"]),
    (["run", "--speed", "230", "--seed", "-3"], ["--seed", "-3"]),
    (["design", "--controller", "passive"], ["passive", "no controller"]),
    (["design", "--controller", "Q2", "--design-speed", "0"], ["--design-speed"]),
    (["scan", "--speeds", "350:150:10"], ["--speeds", "START:STOP:STEP"]),
    (["scan", "--speeds", "100:500:100"], ["--speeds", "1..400 km/h"]),
    (["tune", "--model", "simpack"], ["--model", "simpack", "detailed"]),
    (["tune", "--model", "detailed", "--design-model", "detailed"], ["--design-model", "coupling"]),
    (["tune", "--seeds", "1.5"], ["--seeds", "1.5", "non-negative integers"]),
    (["tune", "--name", 'x"y'], ["--name", "letters, digits"]),
    (["tune", "--name", "Q2"], ["--name", "built-in controller"]),
    (["design", "--controller", "Q2", "--rate", "0"], ["--rate", "200..100000 Hz"]),
    (["track", "--spectrum", "german-lo", "--length", "100", "--out", "x.csv"],
     ["german-lo", "german-low"]),
    (["track", "--spectrum", "german-low", "--length", "-5", "--out", "x.csv"], ["length", "-5"]),
    (["track", "--spectrum", "german-low", "--length", "100", "--slab-amplitude", "-1",
      "--out", "x.csv"], ["--slab-amplitude", "-1"]),
    (["comfort", "does-not-exist.csv"], ["does-not-exist.csv"]),
    (["comfort", "x.csv", "--bands", "8-1"], ["--bands", "8-1"]),
])
def test_error_paths(capsys, tmp_path, monkeypatch, argv, fragments):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, *argv)
    assert code == 2, (out, err)
    assert "Traceback" not in err
    for f in fragments:
        assert f in err, (f, err)


@pytest.mark.parametrize("command", [["modes"], ["run", "--speed", "230"], ["design", "--controller", "Q1"],
                                     ["scan"]])
def test_every_command_checks_the_vehicle_file(capsys, bad_vehicle, command):
    code, out, err = run(capsys, *command, "--vehicle", str(bad_vehicle))
    assert code == 2
    assert str(bad_vehicle) in err and "bogie.mass" in err and "-2600.0" in err


def test_argparse_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", "--speed", "fast"])
    assert exc.value.code == 2
    assert "invalid float value: 'fast'" in capsys.readouterr().err


def test_modes_json(capsys):
    from saps.params import REFERENCE_VEHICLE
    code, out, _ = run(capsys, "modes", "--model", "coupling", "--undamped", "--json",
                       "--vehicle", str(REFERENCE_VEHICLE))
    assert code == 0
    data = json.loads(out)
    assert data["model"] == "coupling"
    f = [m["frequency_hz"] for m in data["modes"]]
    assert f == sorted(f)
    np.testing.assert_allclose(f, [0.92, 1.78, 7.33, 7.33, 10.61, 11.07, 12.36], atol=0.006)
    for m in data["modes"]:
        assert set(m) == {"frequency_hz", "damping_ratio", "label", "participation"}
        assert set(m["participation"]) == {"carbody_bounce", "carbody_pitch", "carbody_bending",
                                           "bogie_bounce", "bogie_pitch"}
        assert sum(m["participation"].values()) == pytest.approx(1.0, abs=1e-9)
    assert "car-body bending" in data["modes"][-1]["label"]


def test_run_json_and_out(capsys, tmp_path):
    out_dir = tmp_path / "res"
    code, out, err = run(capsys, "run", "--model", "classic", "--speed", "157", "--duration", "10",
                         "--json", "--out", str(out_dir))
    assert code == 0
    data = json.loads(out)
    assert data["model"] == "classic" and data["controller"] == "passive"
    assert data["speed_kmh"] == pytest.approx(157)
    assert set(data["nmvz"]) == {"front", "centre", "rear"}
    assert set(data["band_rms"]["centre"]) == {"1-8", "8-16"}
    assert data["simulated_time_s"] == 10 and data["wall_time_s"] > 0
    assert "2 consecutive 5 s windows" in err            # short-record warning
    header = json.loads((out_dir / "run.json").read_text())
    assert header["settings"]["seed"] == 1 and header["saps_version"]
    # the time series is readable by plain numpy and gives the same N_MVz
    from saps import comfort
    arr = np.genfromtxt(out_dir / "timeseries.csv", delimiter=",", names=True)
    assert arr["time_s"][1] == pytest.approx(1e-3)
    assert comfort.nmvz(arr["a_centre"], 1000.0) == pytest.approx(data["nmvz"]["centre"], rel=1e-6)


def test_run_json_gives_each_column_its_unit(capsys, tmp_path):
    out_dir = tmp_path / "q2"
    code, _, _ = run(capsys, "run", "--model", "detailed-linear", "--controller", "Q2",
                     "--speed", "230", "--duration", "5", "--out", str(out_dir))
    assert code == 0
    units = json.loads((out_dir / "run.json").read_text())["columns"]
    expected = {"time_s": "s", "a_centre": "m/s^2", "sensor_bogie1_front": "m/s^2",
                "damper1_force": "N", "damper8_demand": "N", "u_ref1": "N", "u_applied4": "N",
                "contact_1L": "N", "damper3_velocity": "m/s", "damper3_stroke": "m",
                "Zw2": "m", "est_Zc": "m", "est_dZc": "m/s", "est_thc": "rad",
                "est_dtht2": "rad/s", "est_q": "m", "true_dtht1": "rad/s"}
    assert {k: units.get(k) for k in expected} == expected
    # one unit per column of the CSV
    assert set(units) == set(np.genfromtxt(out_dir / "timeseries.csv", delimiter=",",
                                           names=True, max_rows=1).dtype.names)


def test_run_is_reproducible_from_seed(capsys):
    a = json.loads(run(capsys, "run", "--speed", "230", "--duration", "6", "--json", "--seed", "4")[1])
    b = json.loads(run(capsys, "run", "--speed", "230", "--duration", "6", "--json", "--seed", "4")[1])
    c = json.loads(run(capsys, "run", "--speed", "230", "--duration", "6", "--json", "--seed", "5")[1])
    assert a["nmvz"] == b["nmvz"] and a["nmvz"] != c["nmvz"]


def test_closed_loop_run_json(capsys):
    code, out, _ = run(capsys, "run", "--controller", "Q2", "--speed", "230", "--duration", "10",
                       "--json")
    assert code == 0
    d = json.loads(out)["dampers"]
    assert len(d["max_force_n"]) == 8
    assert 0 <= d["share_at_d_min"] <= 1 and 0 <= d["share_at_d_max"] <= 1
    assert len(d["rms_reference_n"]) == 4
    # Eq. 2 keeps each damper between d_min and d_max; the 10 ms lag of Eq. 3 lets the
    # energy-equivalent coefficient leave that range by a little only
    sa = load_vehicle().semi_active_damper
    assert 0.5 * sa.d_min < d["equivalent_damping_n_s_per_m"] < sa.d_max
    code, out, _ = run(capsys, "run", "--controller", "Q2", "--speed", "230", "--duration", "10")
    assert code == 0 and "energy-equivalent damping" in out


def test_track_and_comfort_round_trip(capsys, tmp_path):
    f = tmp_path / "t.csv"
    code, out, _ = run(capsys, "track", "--spectrum", "chinese-ballastless", "--slab-amplitude", "1e-4",
                       "--length", "500", "--dx", "0.05", "--seed", "3", "--out", str(f))
    assert code == 0
    data = np.genfromtxt(f, delimiter=",", names=True)
    assert data.dtype.names == ("distance_m", "z_m")
    assert data["distance_m"][1] == pytest.approx(0.05)
    # comfort of a CSV with a known sine: 6 * A/sqrt(2) * |Wb(8 Hz)| (check value 1.056)
    t = np.arange(0, 60, 1e-3)
    acc = tmp_path / "acc.csv"
    np.savetxt(acc, np.column_stack([t, 0.1 * np.sin(2 * np.pi * 8 * t)]), delimiter=",",
               header="time_s,floor", comments="", fmt="%.9g")
    code, out, _ = run(capsys, "comfort", str(acc), "--json")
    assert code == 0
    r = json.loads(out)["columns"]["floor"]
    assert r["nmvz"] == pytest.approx(6 * 0.1 / np.sqrt(2) * 1.056, rel=0.01)
    assert r["band_rms"]["1-8"] < 1e-3 and r["band_rms"]["8-16"] == pytest.approx(0.1 / np.sqrt(2), rel=0.01)


def test_mode_pictures_and_animation(capsys, tmp_path):
    code, out, err = run(capsys, "modes", "--model", "coupling", "--plot", str(tmp_path / "m"),
                         "--animate", "7")
    assert code == 0
    pngs = sorted((tmp_path / "m").glob("*.png"))
    assert len(pngs) == 7                                   # all coupling modes are below 20 Hz
    gif = tmp_path / "m" / "coupling_mode07.gif"
    from PIL import Image
    with Image.open(gif) as im:
        assert im.n_frames > 10                            # a real animation
    code, _, err = run(capsys, "modes", "--animate", "3")
    assert code == 2 and "--plot" in err
    code, _, err = run(capsys, "modes", "--plot", str(tmp_path / "m"), "--animate", "99")
    assert code == 2 and "1..7" in err


def test_detailed_modes_json(capsys):
    code, out, _ = run(capsys, "modes", "--model", "detailed", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["model"] == "detailed"
    f = [m["frequency_hz"] for m in data["modes"]]
    assert f == sorted(f) and f[-1] <= 20.0
    groups = set(data["modes"][0]["participation"])
    assert {"carbody_bending", "carbody_rigid", "bogie_bounce", "bogie_pitch",
            "bogie_longitudinal"} <= groups
    assert any(10 <= m["frequency_hz"] <= 13 and m["participation"]["carbody_bending"] > 0.2
               for m in data["modes"])


def test_scan_detailed_json_peaks_near_230_and_is_linear_in_amplitude(capsys):
    """`saps scan --model detailed`: the linearised detailed model on the 5.45 m
    harmonic.  The paper's passive vehicle responds most near 230 km/h (Fig. 4,
    §5.3); a linear model's response scales with the amplitude."""
    out = {}
    for amp in ("1e-3", "2e-3"):
        code, text, _ = run(capsys, "scan", "--model", "detailed", "--speeds", "200:260:4",
                            "--amplitude", amp, "--json")
        assert code == 0
        out[amp] = json.loads(text)
    d = out["1e-3"]
    assert d["linearised_at_kmh"] == 230.0
    centre = [r["centre"] for r in d["response"]]
    assert 220 <= d["response"][int(np.argmax(centre))]["speed_kmh"] <= 240
    assert any(220 <= v <= 240 for v in d["local_maxima_kmh"]["centre"])
    np.testing.assert_allclose([r["centre"] for r in out["2e-3"]["response"]],
                               2 * np.asarray(centre), rtol=1e-9)


def test_sweep_keeps_the_controller_options(capsys, tmp_path):
    """--fault, --d-min and --fallback reach the controller cases of a sweep (a
    passive case has no controller to act on: it runs without them), a bad fault
    is refused, and so is a fault on a sweep of the passive vehicle alone."""
    out = tmp_path / "s"
    code, _, _ = run(capsys, "sweep", "--out", str(out), "--model", "coupling", "--speeds",
                     "200", "--controllers", "passive,Q2", "--duration", "5", "--jobs", "1",
                     "--fault", "damper1=hard", "--d-min", "500", "--fallback", "passive",
                     "--no-progress")
    assert code == 0
    cases = {r["case"]["controller"]: r["case"]
             for r in (json.loads(f.read_text()) for f in (out / "cases").glob("*.json"))}
    assert cases["Q2"]["faults"] == ["damper1=hard"] and cases["Q2"]["d_min"] == 500.0
    assert cases["Q2"]["fallback"] == "passive" and "faults" not in cases["passive"]
    for args in (["--controllers", "Q2", "--fault", "damper1=banana"],
                 ["--controllers", "passive", "--fault", "damper1=hard"]):
        code, _, err = run(capsys, "sweep", "--out", str(tmp_path / "t"), "--model", "coupling",
                           "--speeds", "200", "--duration", "5", "--jobs", "1", *args)
        assert code == 2 and "fault" in err and "Traceback" not in err
