"""Every category of bad or edge input of issue 10's probe: bad input is exit 2
naming the option, a failed computation exit 3 with its cause, no traceback,
no NaN printed with exit 0, no special file replaced, limits refused up front."""

import json
import os
import stat
import subprocess
import sys
import time
import tomllib

import numpy as np
import pytest

from saps.cli import EXIT_PIPE, main
from saps.params import DEFAULT_VEHICLE


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


def no_nan(text):
    return not any(w in text.lower().split() for w in ("nan", "inf", "-inf"))


# ------------------------------------------------------------ infinite values
def _vehicle_with(tmp_path, section, key, value):
    lines, sec = [], None
    for line in DEFAULT_VEHICLE.read_text().splitlines():
        s = line.strip()
        if s.startswith("["):
            sec = s.split("]")[0].lstrip("[").strip()
        elif sec == section and s.split("=")[0].strip() == key:
            line = f"{key} = {value}"
        lines.append(line)
    f = tmp_path / f"{section}_{key}.toml"
    f.write_text("\n".join(lines) + "\n")
    return f


@pytest.mark.parametrize("key", ["carbody.mass", "primary.vertical_stiffness",
                                 "semi_active_damper.d_max", "converter.mount_frequency"])
@pytest.mark.parametrize("command", [["modes"], ["design", "--controller", "Q2"],
                                     ["run", "--speed", "230", "--duration", "6"]])
def test_inf_in_a_vehicle_file_is_exit_2_naming_the_key(capsys, tmp_path, key, command):
    section, name = key.split(".")
    for value in ("inf", "nan"):
        f = _vehicle_with(tmp_path, section, name, value)
        code, out, err = run(capsys, *command, "--vehicle", f)
        assert code == 2, (key, value, err)
        assert str(f) in err and key in err and value in err and "finite" in err


@pytest.mark.parametrize("argv, option", [
    (["run", "--speed", "230", "--controller", "Q2", "--sensor-noise", "inf"], "--sensor-noise"),
    (["run", "--speed", "230", "--controller", "Q2", "--sensor-noise", "nan"], "--sensor-noise"),
    (["run", "--speed", "230", "--controller", "Q2", "--sensor-sigma", "inf"], "--sensor-sigma"),
    (["design", "--controller", "Q2", "--sensor-sigma", "nan"], "--sensor-sigma"),
    (["scan", "--amplitude", "nan"], "--amplitude"),
    (["scan", "--wavelength", "inf"], "--wavelength"),
    (["run", "--speed", "inf"], "--speed"),
    (["run", "--speed", "230", "--rate", "nan"], "--rate"),
    (["modes", "--model", "detailed", "--speed", "nan"], "--speed"),
    (["run", "--speed", "230", "--weights", "cz=inf"], "--weights"),
])
def test_inf_and_nan_options_are_exit_2(capsys, argv, option):
    code, out, err = run(capsys, *argv)
    assert code == 2 and option in err and "not finite" in err, err
    assert out == ""


# ------------------------------------------------------------ overflow
@pytest.fixture
def huge_csv(tmp_path):
    t = np.arange(0, 10, 1e-3)
    f = tmp_path / "huge.csv"
    np.savetxt(f, np.column_stack([t, 1e160 * np.sin(2 * np.pi * 8 * t)]), delimiter=",",
               header="time_s,a", comments="", fmt="%.9g")
    return f


@pytest.fixture
def huge_track(tmp_path):
    x = np.arange(0, 2000, 0.05)
    f = tmp_path / "huge_track.csv"
    np.savetxt(f, np.column_stack([x, 1e160 * np.sin(x)]), delimiter=",",
               header="distance_m,z_m", comments="", fmt="%.9g")
    return f


@pytest.mark.parametrize("json_flag", [[], ["--json"]])
def test_comfort_of_an_overflowing_csv_is_exit_3_naming_the_column(capsys, huge_csv, json_flag):
    code, out, err = run(capsys, "comfort", huge_csv, *json_flag)
    assert code == 3 and out == ""
    assert "computation failed" in err and "column 'a'" in err and "nmvz" in err


@pytest.mark.parametrize("extra", [[], ["--json"], ["--controller", "Q2", "--json"]])
def test_run_on_an_overflowing_track_is_exit_3(capsys, huge_track, extra):
    code, out, err = run(capsys, "run", "--speed", "100", "--duration", "6", "--track",
                         f"csv:{huge_track}", *extra)
    assert code == 3 and out == "", err
    # a rail of 1e160 m: the floor acceleration passes 10 g long before anything overflows
    assert "failed" in err and "acceleration exceeds 100 m/s^2" in err


def test_the_reduced_simulate_itself_refuses_a_diverged_run(huge_track):
    """``saps.simulate.simulate``, which study scripts call directly, checks its
    own result: a floor acceleration beyond 10 g is a SimulationError, not a
    result (before, only the run path checked, and a study script printed an
    unstable loop's N_MVz as +9e34 %)."""
    from saps.errors import SimulationError
    from saps.params import load_vehicle
    from saps.simulate import RunSettings, simulate
    s = RunSettings(model="coupling", speed=100 / 3.6, duration=6.0, track=f"csv:{huge_track}")
    with pytest.raises(SimulationError, match="acceleration exceeds 100 m/s"):
        simulate(load_vehicle(), s)


def test_sweep_records_an_overflow_as_failed_and_results_does_not_count_it(capsys, tmp_path,
                                                                           huge_track):
    store = tmp_path / "s"
    code, out, err = run(capsys, "sweep", "--speeds", "100", "--controllers", "passive",
                         "--duration", "6", "--track", f"csv:{huge_track}", "--out", store,
                         "--jobs", "1", "--no-progress", "--json")
    assert code == 3
    assert json.loads(out)["failed"] == 1
    rec = json.loads(next((store / "cases").glob("*.json")).read_text())
    assert rec["status"] == "failed" and rec["metrics"] is None
    assert rec["error"]["type"] == "SimulationError" and \
        "acceleration exceeds 100 m/s^2" in rec["error"]["message"]
    code, out, err = run(capsys, "results", store, "--json")
    counts = json.loads(out)["counts"]
    assert code == 0 and counts["done"] == 0 and counts["failed"] == 1


def test_an_ok_case_with_null_metrics_is_not_counted_as_done(tmp_path):
    """A store written before NaN was refused held such cases as ``ok``."""
    from saps.store import CASE_FORMAT, ResultStore
    st = ResultStore(tmp_path)
    st.cases_dir.mkdir(parents=True)
    rec = {"id": "c1", "format": CASE_FORMAT, "status": "ok", "case": {}, "arrays": None,
           "metrics": {"nmvz": {"front": None, "centre": 1.0, "rear": 1.0}}}
    st.json_path("c1").write_text(json.dumps(rec))
    state, why = st.state("c1")
    assert state == "corrupt" and "metrics.nmvz.front" in why
    # and one is never written
    from saps.errors import ComputationError
    with pytest.raises(ComputationError, match="nmvz.front"):
        st.write_case("c2", {**rec, "metrics": {"nmvz": {"front": float("nan")}}})
    assert not st.json_path("c2").exists()


def test_a_sweep_with_an_infinite_option_is_refused_before_the_store_is_touched(capsys, tmp_path):
    store = tmp_path / "s"
    code, out, err = run(capsys, "sweep", "--speeds", "230", "--controllers", "Q2",
                         "--sensor-sigma", "inf", "--out", store)
    assert code == 2 and "--sensor-sigma" in err and not store.exists()


# ------------------------------------------------------------ outputs
def _specials(tmp_path):
    target = tmp_path / "target.csv"
    target.write_text("keep\n")
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    folder = tmp_path / "folder"
    folder.mkdir()
    return target, {"FIFO": fifo, "symbolic link": link, "folder": folder,
                    "character device": "/dev/null"}


def test_special_files_are_never_replaced(capsys, tmp_path):
    target, specials = _specials(tmp_path)
    for kind, path in specials.items():
        before = os.lstat(path)
        code, out, err = run(capsys, "track", "--spectrum", "german-low", "--length", "100",
                             "--out", path)
        assert code == 2 and "--out" in err and kind in err, (kind, err)
        after = os.lstat(path)
        assert stat.S_IFMT(after.st_mode) == stat.S_IFMT(before.st_mode), kind
        assert after.st_ino == before.st_ino, kind
    assert target.read_text() == "keep\n"
    # inside a run's output folder too, and for the report
    out_dir = tmp_path / "run"
    out_dir.mkdir()
    (out_dir / "run.json").symlink_to(target)
    code, _, err = run(capsys, "run", "--speed", "230", "--duration", "6", "--out", out_dir)
    assert code == 2 and "symbolic link" in err and (out_dir / "run.json").is_symlink()
    code, _, err = run(capsys, "report", tmp_path, "--out", specials["folder"])
    assert code == 2 and "--out" in err and "folder" in err
    # the library refuses too (saps.io), naming the file
    from saps.errors import SapsInputError
    from saps.io import atomic_write_text
    with pytest.raises(SapsInputError, match="FIFO"):
        atomic_write_text(specials["FIFO"], "x")


@pytest.mark.parametrize("umask", [0o022, 0o027, 0o077])
def test_written_files_honour_the_umask(capsys, tmp_path, umask):
    old = os.umask(umask)
    try:
        f = tmp_path / "t.csv"
        assert run(capsys, "track", "--spectrum", "german-low", "--length", "100",
                   "--out", f)[0] == 0
        assert run(capsys, "run", "--speed", "230", "--duration", "6", "--out",
                   tmp_path / "r")[0] == 0
    finally:
        os.umask(old)
    for p in (f, tmp_path / "r" / "timeseries.csv", tmp_path / "r" / "run.json"):
        assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~umask, p


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    """A small paper run on the coupling plant (3 studies, 6 s cases)."""
    from saps.paper import load_studies, run_paper
    d = tmp_path_factory.mktemp("paper")
    st = load_studies()
    sub = {"fig10_one_at_a_time": {**st["fig10_one_at_a_time"], "controllers": ["passive", "q"]},
           "fig11_multi_mode": {**st["fig11_multi_mode"], "controllers": ["passive", "Q1"]},
           "fig15_speed_sweep": {**st["fig15_speed_sweep"], "speeds": [200, 230],
                                 "controllers": ["passive", "Q1"]}}
    run_paper(d, plant="coupling", duration=6.0, seeds=(1,), studies=sub, progress=False, jobs=1)
    return d


def _copy(src, dst):
    import shutil
    shutil.copytree(src, dst)
    return dst


def test_report_on_an_incomplete_store_is_marked_partial_and_lists_the_cases(capsys, tmp_path,
                                                                            paper_run):
    d = _copy(paper_run, tmp_path / "p")
    cases = d / "store" / "cases"
    gone = next(cases.glob("coupling_q_230kmh_*.json"))
    gone.unlink()
    broken = next(cases.glob("coupling_Q1_200kmh_*.json"))
    broken.write_text(broken.read_text()[:80])
    failed = next(cases.glob("coupling_Q1_230kmh_*.json"))
    rec = json.loads(failed.read_text())
    rec.update(status="failed", metrics=None, dampers=None, arrays=None,
               error={"type": "SimulationError", "message": "diverged at t = 1.0 s"})
    failed.write_text(json.dumps(rec))
    code, out, err = run(capsys, "report", d, "--out", d / "r.html")
    assert code == 0 and "(partial)" in out
    for f in (gone, broken, failed):
        assert f.stem in err, f.stem
    assert "PARTIAL" in err and "1 case(s) missing, 1 failed, 1 corrupt" in err
    html = (d / "r.html").read_text()
    assert "Partial report" in html and "(partial)" in html.split("</title>")[0]
    for f in (gone, broken, failed):
        assert f.stem in html
    assert "diverged at t = 1.0 s" in html
    # the complete run is not partial
    code, out, err = run(capsys, "report", paper_run, "--out", tmp_path / "full.html")
    assert code == 0 and "partial" not in out + err.lower()
    assert "Partial report" not in (tmp_path / "full.html").read_text()


def test_corrupt_paper_json_or_manifest_is_exit_2_naming_the_file_and_repair_rebuilds(
        capsys, tmp_path, paper_run):
    d = _copy(paper_run, tmp_path / "p")
    meta = d / "paper.json"
    good = meta.read_text()
    meta.write_text(good[:40])
    code, _, err = run(capsys, "report", d, "--out", d / "r.html")
    assert code == 2 and str(meta) in err and "saps paper" in err
    meta.write_text(json.dumps({"plant": "coupling"}))
    code, _, err = run(capsys, "report", d, "--out", d / "r.html")
    assert code == 2 and str(meta) in err and "studies" in err
    meta.write_text(good)
    manifest = d / "store" / "manifest.json"
    listed = {c["id"] for c in json.loads(manifest.read_text())["cases"]}
    manifest.write_text(manifest.read_text()[:60])
    for argv in (["report", d, "--out", d / "r.html"], ["results", d / "store"]):
        code, _, err = run(capsys, *argv)
        assert code == 2 and str(manifest) in err and "--repair" in err, err
    code, out, err = run(capsys, "results", d / "store", "--repair", "--json")
    assert code == 0 and "rebuilt" in err
    rep = json.loads(out)
    assert rep["counts"]["done"] == len(listed) and rep["complete"]
    assert {c["id"] for c in json.loads(manifest.read_text())["cases"]} == listed
    assert (d / "store" / "manifest.json.corrupt").exists()
    # the rebuilt manifest resumes the sweep: nothing is recomputed
    from saps.sweep import cases_from_manifest, run_sweep
    s = run_sweep(cases_from_manifest(d / "store"), d / "store", jobs=1, progress=False)
    assert s.ran == 0 and s.skipped == len(listed)
    assert run(capsys, "report", d, "--out", d / "r.html")[0] == 0


def test_repair_refuses_case_files_of_two_vehicles(tmp_path, capsys):
    from saps.store import CASE_FORMAT
    cases = tmp_path / "cases"
    cases.mkdir()
    for i, digest in enumerate(("a" * 16, "b" * 16)):
        (cases / f"c{i}.json").write_text(json.dumps({
            "id": f"c{i}", "format": CASE_FORMAT, "status": "failed", "case": {},
            "vehicle_digest": digest, "arrays": None}))
    code, _, err = run(capsys, "results", tmp_path, "--repair")
    assert code == 2 and "more than one vehicle" in err and not (tmp_path / "manifest.json").exists()
    # a damaged manifest is left where it is when the repair is refused
    (tmp_path / "manifest.json").write_text("garbage")
    code, _, err = run(capsys, "results", tmp_path, "--repair")
    assert code == 2 and (tmp_path / "manifest.json").read_text() == "garbage"
    assert not (tmp_path / "manifest.json.corrupt").exists()


# ------------------------------------------------------------ pipes and limits
@pytest.mark.parametrize("argv", [["scan", "--speeds", "100:400:1"],
                                  ["modes", "--model", "coupling"],
                                  ["run", "--speed", "230", "--duration", "6"],
                                  ["results", "STORE"]])
def test_a_closed_pipe_ends_quietly(tmp_path, argv):
    if argv[0] == "results":
        from saps.sweep import Case, run_sweep
        run_sweep([Case(duration=6.0)], tmp_path / "s", jobs=1, progress=False)
        argv = ["results", str(tmp_path / "s")]
    proc = subprocess.Popen([sys.executable, "-m", "saps.cli", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()                  # the reader is gone before saps writes
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert proc.returncode == EXIT_PIPE and err == "", err


def test_main_returns_quietly_on_a_broken_pipe(capsys, monkeypatch):
    class Closed:
        def write(self, s):
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self):
            raise BrokenPipeError(32, "Broken pipe")
    monkeypatch.setattr(sys, "stdout", Closed())
    assert main(["scan"]) == EXIT_PIPE
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("argv, option, fragment", [
    (["track", "--spectrum", "german-low", "--length", "1e12", "--out", "t.csv"], "--length",
     "500000 m"),
    (["track", "--spectrum", "german-low", "--length", "4e5", "--dx", "0.001", "--out", "t.csv"],
     "--dx", "2e+07 points"),
    (["sweep", "--speeds", "1:400:0.0001", "--out", "s"], "--speeds", "too many"),
    (["sweep", "--speeds", "150:350:1", "--seeds", "1:1000:1", "--out", "s"], "cases",
     "too many"),
    (["scan", "--speeds", "1:400:0.00001"], "--speeds", "too many"),
    (["track", "--spectrum", "german-low", "--length", "100", "--slab-amplitude", "1e300",
      "--out", "t.csv"], "--slab-amplitude", "0..0.02 m"),
    (["run", "--speed", "230", "--duration", "5", "--track", "german-low+slab=2"], "--track",
     "<= 0.02 m"),
    (["damper", "--plot", "afile/sub"], "--plot", "is not a folder"),
])
def test_limits_are_refused_up_front(capsys, tmp_path, monkeypatch, argv, option, fragment):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("a file, not a folder")
    t0 = time.perf_counter()
    code, out, err = run(capsys, *argv)
    assert time.perf_counter() - t0 < 5.0, "refused, but only after a long computation"
    assert code == 2 and option in err and fragment in err, err
    assert not (tmp_path / "s").exists() and not (tmp_path / "t.csv").exists()


# ------------------------------------------------------------ messages
@pytest.mark.parametrize("argv, fragments, absent", [
    (["track", "--spectrum", "foo", "--length", "100", "--out", "t.csv"],
     ["--spectrum", "foo", "german-low"], ["--track"]),
    (["scan", "--amplitude", "nan"], ["--amplitude", "not finite"], ["--wavelength"]),
    (["run", "--speed", "230", "--track", "harmonic:0.05:1e-3"],      # (within 0.01..1000 m)
     ["--track", "harmonic:0.05:1e-3", "0.2 m"], ["dx"]),
    (["run", "--speed", "230", "--track", "harmonic:1e-9:1e-3"],
     ["--track", "harmonic:1e-9:1e-3", "0.01..1000 m"], ["dx"]),
    (["run", "--speed", "230", "--duration", "inf"], ["--duration", "not finite"],
     ["too short"]),
    (["run", "--speed", "230", "--duration", "1e9"], ["--duration", "too long", "3600"], []),
    (["run", "--speed", "230", "--weights", "cz=1e7,cz=2e7"], ["--weights", "cz", "twice"], []),
    (["run", "--speed", "230", "--weights", "cz=1e7", "--controller", "Q1"],
     ["--weights", "--controller", "not both"], []),
    (["design", "--weights", "q=2e5", "--controller", "Q2"], ["--weights", "not both"], []),
    (["run", "--speed", "230", "--model", "detailed", "--estimator", "true"],
     ["--estimator", "detailed"], []),
    (["sweep", "--speeds", "230", "--controllers", "Q1,Q1", "--out", "s"],
     ["--controllers", "Q1", "twice"], []),
    (["sweep", "--speeds", "230,230", "--out", "s"], ["--speeds", "twice"], []),
    (["sweep", "--speeds", "230", "--track", "granite", "--out", "s"], ["--track", "granite"], []),
    (["sweep", "--speeds", "230", "--jobs", "0", "--out", "s"], ["--jobs"], []),
    (["comfort", "x.csv", "--bands", "1-8,1-8"], ["--bands", "twice"], []),
])
def test_messages_name_the_option_the_user_gave(capsys, tmp_path, monkeypatch, argv, fragments,
                                                absent):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, *argv)
    assert code == 2, err
    for f in fragments:
        assert f in err, (f, err)
    for f in absent:
        assert f not in err, (f, err)


def test_results_on_a_file_names_the_positional(capsys, tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    code, _, err = run(capsys, "results", f)
    assert code == 2 and "error: DIR: " in err and "error: --out" not in err and str(f) in err


def test_results_on_a_folder_that_is_not_a_store(capsys, tmp_path):
    code, _, err = run(capsys, "results", tmp_path)
    assert code == 2 and "not a result store" in err and str(tmp_path) in err
    # a paper folder: the message points at its store
    (tmp_path / "store").mkdir()
    (tmp_path / "store" / "manifest.json").write_text("{}")
    code, _, err = run(capsys, "results", tmp_path)
    assert code == 2 and str(tmp_path / "store") + " is one" in err


@pytest.mark.parametrize("argv", [["run", "--speed", "100", "--speed", "200"],
                                  ["scan", "--amplitude", "1e-3", "--amplitude", "2e-3"],
                                  ["sweep", "--out", "a", "--out", "b"]])
def test_an_option_given_twice_is_refused(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "given twice" in capsys.readouterr().err


def test_no_nan_is_ever_printed_with_exit_0(capsys):
    """The probe's kinds of input, once more: exit 0 never comes with a NaN."""
    for argv in (["scan", "--speeds", "1,400"], ["modes", "--model", "classic", "--json"],
                 ["design", "--controller", "Q2", "--json"],
                 ["run", "--speed", "1", "--duration", "5"]):
        code, out, err = run(capsys, *argv)
        assert code == 0 and no_nan(out), (argv, out)


def test_every_section_of_a_vehicle_file_refuses_inf_and_nan():
    from saps.errors import SapsInputError
    from saps.params import vehicle_from_dict
    base = tomllib.loads(DEFAULT_VEHICLE.read_text())
    base.setdefault("sensors", {"carbody_positions": [8.75, 0.0, -8.75],
                                "bogie_positions": [1.25, -1.25]})
    n = 0
    for section, values in base.items():
        for key, value in values.items():
            for bad in (float("inf"), float("-inf"), float("nan")):
                data = tomllib.loads(DEFAULT_VEHICLE.read_text())
                data.setdefault("sensors", dict(base["sensors"]))
                data[section][key] = [bad] + list(value[1:]) if isinstance(value, list) else bad
                with pytest.raises(SapsInputError) as e:
                    vehicle_from_dict(data)
                assert f"{section}.{key}" in str(e.value), (section, key, bad)
                n += 1
    assert n >= 3 * 35                         # every value of every section


# ------------------------------------------------ audit 9: scan, track, run.json, comfort
@pytest.mark.parametrize("argv, option", [
    (["scan", "--model", "coupling", "--amplitude", "1e300"], "--amplitude"),
    (["scan", "--model", "coupling", "--wavelength", "1e-300"], "--wavelength"),
    (["run", "--model", "coupling", "--speed", "200", "--duration", "6", "--track",
      "harmonic:5.45:3"], "--track"),
    (["run", "--model", "coupling", "--speed-profile", "0:350:60", "--duration", "6"],
     "--speed-profile"),
])
def test_implausible_sizes_and_ramps_name_the_option(capsys, argv, option):
    """An amplitude of 1e300 m or a wavelength of 1e-300 m gave a scan of 1e296 m/s^2
    with exit 0; a 3 m rail harmonic (mm given as m) ran; a ramp from 0 km/h was
    blamed on --speed, which the user had not given."""
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == "" and err.startswith(f"saps {argv[0]}: error: {option}"), err


def test_a_track_too_short_for_its_spectrum_names_the_length(capsys, tmp_path):
    """The default band clipped to a 0.5 m profile has no harmonic: the length is
    the cause, not a --band the user did not give."""
    code, out, err = run(capsys, "track", "--spectrum", "german-low", "--length", "0.5",
                         "--dx", "0.1", "--out", tmp_path / "t.csv")
    assert code == 2 and "--length" in err and "--band" not in err.split("allowed")[0], err


def test_run_json_gives_the_reduced_states_their_units(capsys, tmp_path):
    """The 7-DOF state columns of run.json: displacements m, speeds m/s, angles rad,
    angular speeds rad/s (all were "m").  Which columns are rates is checked on the
    data: the time derivative of Zc and thc is the dZc and dthc column."""
    import csv
    code, out, err = run(capsys, "run", "--model", "coupling", "--speed", "230",
                         "--duration", "6", "--out", tmp_path / "r")
    assert code == 0, err
    units = json.loads((tmp_path / "r" / "run.json").read_text())["columns"]
    assert [units[c] for c in ("Zc", "dZc", "thc", "dthc", "Zt1", "dtht2", "q", "dq", "Zw1")] \
        == ["m", "m/s", "rad", "rad/s", "m", "rad/s", "m", "m/s", "m"]
    with open(tmp_path / "r" / "timeseries.csv") as f:
        rows = list(csv.DictReader(f))
    col = {k: np.array([float(r[k]) for r in rows]) for k in ("time_s", "Zc", "dZc", "thc", "dthc")}
    for x, dx in (("Zc", "dZc"), ("thc", "dthc")):
        rate = np.gradient(col[x], col["time_s"])
        assert np.abs(rate - col[dx]).max() < 0.01 * np.abs(col[dx]).max()


def test_comfort_says_what_its_bands_are(capsys, tmp_path):
    """A band LO-HI is LO <= f < HI: a 16 Hz sine is not in 8-16 Hz; the output
    says so (it gave 0.0000 for the 8-16 Hz band with no word)."""
    t = np.arange(0, 60, 1e-3)
    f = tmp_path / "sine.csv"
    np.savetxt(f, np.column_stack([t, np.sin(2 * np.pi * 16.0 * t)]), delimiter=",",
               header="time_s,a", comments="")
    code, out, err = run(capsys, "comfort", f)
    assert code == 0 and "LO <= f < HI" in out
