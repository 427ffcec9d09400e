"""No option of the ``saps`` command is accepted and then silently ignored: an
option that has no effect on what a command does (for its model, plant,
controller kind or damper) is refused with exit status 2, a message naming
the option and why it does not apply and no traceback; one it can use is
used (``saps results DIR --vehicle FILE`` checks the store's vehicle)."""

import json

import numpy as np
import pytest

from saps.cli import main
from saps.params import DEFAULT_VEHICLE, REFERENCE_VEHICLE, load_vehicle


def run(capsys, *argv):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:            # argparse's own errors: status 2
        code = exc.code
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


def refused(capsys, option, *argv, why=()):
    """``saps ARGV`` is refused: exit 2, one message naming ``option``, saying it
    does not apply (and the words ``why``), nothing on stdout."""
    code, out, err = run(capsys, *argv)
    assert code == 2, (argv, out, err)
    assert f"error: {option}: does not apply" in err, err
    for w in why:
        assert w in err, (w, err)
    assert out == ""
    return err


RUN = ("run", "--speed", "230", "--duration", "5")


# ------------------------------------------------------------ saps results --vehicle
def _store(tmp_path, vehicle, manifest=True):
    """A store of one failed case of ``vehicle`` (no simulation needed)."""
    from saps.run import vehicle_digest
    from saps.store import ResultStore
    p = load_vehicle(vehicle)
    st = ResultStore(tmp_path / "store")
    st.cases_dir.mkdir(parents=True)
    rec = {"status": "failed", "case": {"model": "coupling", "controller": "passive"},
           "vehicle": p.source, "vehicle_digest": vehicle_digest(p), "metrics": None,
           "error": {"type": "SimulationError", "message": "test"}}
    st.write_case("c1", rec)
    if manifest:
        st.write_manifest([("c1", rec["case"])], vehicle=p.source,
                          vehicle_digest=vehicle_digest(p))
    return st


@pytest.mark.parametrize("manifest", [True, False])
def test_results_vehicle_checks_the_store_is_of_that_vehicle(capsys, tmp_path, manifest):
    st = _store(tmp_path, DEFAULT_VEHICLE, manifest)
    digest = load_vehicle(DEFAULT_VEHICLE).digest
    if manifest:
        code, out, err = run(capsys, "results", st.path, "--vehicle", DEFAULT_VEHICLE)
        assert code == 0, err
        assert f"the results are of {DEFAULT_VEHICLE} (digest {digest})" in out
        code, out, err = run(capsys, "results", st.path, "--vehicle", DEFAULT_VEHICLE, "--json")
        assert code == 0
        assert json.loads(out)["vehicle_check"] == {"vehicle": str(DEFAULT_VEHICLE),
                                                    "digest": digest}
    before = sorted(p.name for p in st.path.iterdir())
    for extra in ([], ["--repair"]):
        code, out, err = run(capsys, "results", st.path, "--vehicle", REFERENCE_VEHICLE, *extra)
        assert code == 2 and out == "", err
        assert "error: --vehicle: the store's results are not of this vehicle file" in err
        assert str(REFERENCE_VEHICLE) in err and load_vehicle(REFERENCE_VEHICLE).digest in err
        assert digest in err
        # refused before anything is repaired or written
        assert sorted(p.name for p in st.path.iterdir()) == before
    # without --vehicle: no check, as before
    code, _, err = run(capsys, "results", st.path, *([] if manifest else ["--repair"]))
    assert code == 0, err


def test_results_vehicle_accepts_a_copy_of_the_file(capsys, tmp_path):
    """The check is by the file's digest, not its path."""
    st = _store(tmp_path, DEFAULT_VEHICLE)
    copy = tmp_path / "copy.toml"
    copy.write_bytes(DEFAULT_VEHICLE.read_bytes())
    code, out, err = run(capsys, "results", st.path, "--vehicle", copy)
    assert code == 0 and f"the results are of {copy}" in out, err


# ------------------------------------------------------------ options of one model
@pytest.mark.parametrize("option, value", [("--speed", "100"), ("--fmax", "5")])
@pytest.mark.parametrize("model", ["classic", "coupling"])
def test_modes_refuses_the_detailed_model_options_on_a_reduced_model(capsys, model, option,
                                                                      value):
    refused(capsys, option, "modes", "--model", model, option, value,
            why=(f"the {model} model", "--model detailed"))
    code, out, _ = run(capsys, "modes", "--model", model, "--json")
    assert code == 0 and len(json.loads(out)["modes"]) == 7


def test_scan_refuses_at_speed_on_a_reduced_model(capsys):
    refused(capsys, "--at-speed", "scan", "--model", "coupling", "--speeds", "230",
            "--at-speed", "150", why=("linear", "--model detailed"))


def test_tune_refuses_preset_for_a_skyhook_or_hinf_tuning(capsys):
    for kind in ("skyhook", "hinf"):
        refused(capsys, "--preset", "tune", "--controller", kind, "--preset", "Q1",
                "--seeds", "1", "--duration", "5", why=("LQG weights", "--controller lqg"))


def test_tune_refuses_name_without_write(capsys):
    refused(capsys, "--name", "tune", "--name", "my-Q2", "--seeds", "1", "--duration", "5",
            why=("--write",))


def test_tune_and_calibrate_errors_name_the_option(capsys):
    """Errors keyed by the option's dest, so the message names ``--design-model``
    (it said ``key 'design-model'``)."""
    code, _, err = run(capsys, "tune", "--controller", "skyhook", "--design-model", "coupling")
    assert code == 2 and "error: --design-model: " in err, err
    code, _, err = run(capsys, "calibrate", "--beam-frequency", "fast")
    assert code == 2 and "error: --beam-frequency: " in err, err


def test_comfort_refuses_a_vehicle(capsys, tmp_path):
    """The comfort of a CSV of accelerations does not depend on the vehicle."""
    t = np.arange(0, 10, 1e-3)
    f = tmp_path / "acc.csv"
    np.savetxt(f, np.c_[t, 0.1 * np.sin(2 * np.pi * 5 * t)], delimiter=",",
               header="time_s,a", comments="")
    refused(capsys, "--vehicle", "comfort", f, "--vehicle", DEFAULT_VEHICLE,
            why=("does not depend on the vehicle",))
    code, _, err = run(capsys, "comfort", f, "--json")
    assert code == 0, err


def test_track_takes_the_vehicle_only_for_a_slab_term(capsys, tmp_path):
    out = tmp_path / "t.csv"
    argv = ("track", "--spectrum", "german-low", "--length", "100", "--out", out)
    refused(capsys, "--vehicle", *argv, "--vehicle", DEFAULT_VEHICLE,
            why=("slab_length", "--slab-amplitude"))
    assert not out.exists()
    code, _, err = run(capsys, *argv, "--vehicle", DEFAULT_VEHICLE, "--slab-amplitude", "1e-4")
    assert code == 0 and out.exists(), err


# ------------------------------------------------------------ saps run
@pytest.mark.parametrize("argv", [
    ["--design-model", "classic"], ["--design-speed", "200"], ["--sensor-sigma", "0.05"],
    ["--estimator", "true"], ["--dampers", "active"], ["--dampers", "semi-active"],
    ["--lag", "coefficient"], ["--lag-time", "0.02"], ["--sensor-noise", "0.01"],
    ["--fault", "damper1=hard"], ["--controller", "passive", "--design-speed", "150"],
])
def test_run_refuses_controller_options_on_the_passive_vehicle(capsys, argv):
    refused(capsys, argv[-2], *RUN, *argv, why=("passive vehicle has neither", "--controller"))


@pytest.mark.parametrize("controller, option, value, why", [
    ("skyhook", "--design-speed", "200", "no Kalman filter"),
    ("Q2-scheduled", "--design-speed", "200", "every speed of its grid"),
    ("skyhook", "--sensor-sigma", "0.05", "no Kalman filter"),
    ("skyhook", "--estimator", "kalman", "LQR state feedback"),
    ("hinf", "--estimator", "kalman", "LQR state feedback"),
])
def test_run_refuses_design_options_the_controller_kind_has_not(capsys, controller, option,
                                                                  value, why):
    refused(capsys, option, *RUN, "--controller", controller, option, value, why=(why,))


@pytest.mark.parametrize("controller, option, value", [("skyhook", "--design-speed", "200"),
                                                       ("skyhook", "--sensor-sigma", "0.05")])
def test_design_refuses_design_options_the_controller_kind_has_not(capsys, controller, option,
                                                                     value):
    refused(capsys, option, "design", "--controller", controller, option, value,
            why=("skyhook",))


@pytest.mark.parametrize("dampers, option, value, why", [
    ("active", "--lag", "coefficient", "ideal actuator"),
    ("active", "--lag-time", "0.02", "ideal actuator"),
    ("mr", "--lag", "coefficient", "MR dampers have their own dynamics"),
    ("mr", "--lag-time", "0.02", "MR dampers have their own dynamics"),
])
def test_run_refuses_the_eq3_lag_on_dampers_without_it(capsys, dampers, option, value, why):
    refused(capsys, option, *RUN, "--controller", "Q2", "--dampers", dampers, option, value,
            why=(why, "--dampers semi-active"))


@pytest.mark.parametrize("argv, option", [
    (["--mr-command", "inverse"], "--mr-command"),          # the default, given: no MR dampers
    (["--fallback", "observer"], "--fallback"),             # the default, given: no fault
    (["--suspension", "fast"], "--suspension"),             # the coupling plant has one path
])
def test_run_refuses_an_option_given_at_its_default_where_it_does_not_act(capsys, argv, option):
    code, out, err = run(capsys, *RUN, "--controller", "Q2", *argv)
    assert code == 2 and out == "" and f"error: {option}:" in err, err


def test_run_refuses_a_seed_that_changes_nothing(capsys, tmp_path):
    """A harmonic or measured track is not random: without sensor noise every
    seed gives the same run (checked), so --seed is refused; with a random
    track or sensor noise it acts."""
    from saps.run import Case, channel, simulate_case
    harmonic = "harmonic:5.45:1e-3"
    p = load_vehicle()
    a, b = (simulate_case(Case(controller="Q2", track=harmonic, seed=s, duration=5.0), p)[0]
            for s in (1, 2))
    np.testing.assert_array_equal(a.channels[channel("floor", "centre")],
                                  b.channels[channel("floor", "centre")])
    refused(capsys, "--seed", *RUN, "--controller", "Q2", "--track", harmonic, "--seed", "2",
            why=("not random", "--sensor-noise"))
    for extra in (["--sensor-noise", "0.01"], ["--track", "german-low"]):
        track = [] if "--track" in extra else ["--track", harmonic]
        code, _, err = run(capsys, *RUN, "--controller", "Q2", *track, *extra, "--seed", "2",
                           "--json")
        assert code == 0, (extra, err)


def test_run_speed_and_speed_profile(capsys):
    """A ramp sets the run's speed: --speed may be left out (it is V0); a --speed
    other than V0 is refused (it was ignored); neither is refused."""
    ramp = ("--speed-profile", "150:160:5")
    base = ("run", "--duration", "5", "--json")
    code, out, err = run(capsys, *base, *ramp)
    assert code == 0, err
    alone = json.loads(out)
    code, out, err = run(capsys, *base, *ramp, "--speed", "150")
    assert code == 0, err
    both = json.loads(out)
    assert alone["speed_kmh"] == both["speed_kmh"] == 150.0
    assert alone["nmvz"] == both["nmvz"]
    refused(capsys, "--speed", *base, *ramp, "--speed", "230", why=("starts at 150 km/h",))
    code, out, err = run(capsys, *base)
    assert code == 2 and "error: --speed: the run needs a speed" in err, err


# ------------------------------------------------------------ sweeps and studies
@pytest.mark.parametrize("argv, option", [
    (["--controllers", "passive", "--design-model", "classic"], "--design-model"),
    (["--controllers", "passive", "--design-speed", "200"], "--design-speed"),
    (["--controllers", "passive", "--lag-time", "0.01,0.03"], "--lag-time"),
    (["--controllers", "passive", "--sensor-noise", "0.01"], "--sensor-noise"),
    (["--controllers", "passive", "--dampers", "mr", "--mr-command", "clipped"], "--dampers"),
    (["--controllers", "passive,skyhook", "--design-speed", "200"], "--design-speed"),
    (["--controllers", "passive,Q2", "--dampers", "active", "--lag-time", "0.02"], "--lag-time"),
    (["--controllers", "passive,Q2", "--model", "coupling,classic", "--suspension", "fast"],
     "--suspension"),
    (["--controllers", "passive,Q2", "--track", "harmonic:5.45:1e-3", "--seeds", "1,2"],
     "--seeds"),
])
def test_sweep_refuses_an_option_that_acts_on_none_of_its_cases(capsys, tmp_path, argv,
                                                                  option):
    store = tmp_path / "s"
    refused(capsys, option, "sweep", "--speeds", "230", "--duration", "5", "--jobs", "1",
            "--no-progress", "--out", store, *argv, why=("any case of this sweep",))
    assert not store.exists()


def test_sweep_keeps_an_option_that_acts_on_some_case(capsys, tmp_path):
    """--lag-time acts on the Q2 cases of a passive,Q2 sweep (not on the passive one)."""
    code, out, err = run(capsys, "sweep", "--speeds", "230", "--duration", "5", "--jobs", "1",
                         "--no-progress", "--controllers", "passive,Q2", "--lag-time", "0.02",
                         "--out", tmp_path / "s", "--json")
    assert code == 0, err


@pytest.mark.parametrize("argv", [
    ["sweep", "--speeds", "230", "--out", "s"],
    ["paper", "--out", "p"],
    ["study", "robustness", "--out", "r"],
])
def test_jobs_is_refused_with_a_scheduler(capsys, tmp_path, monkeypatch, argv):
    """--jobs counts local worker processes; with --scheduler there are none."""
    monkeypatch.chdir(tmp_path)
    refused(capsys, "--jobs", *argv, "--jobs", "2", "--scheduler", "tcp://127.0.0.1:1",
            why=("--scheduler",))
    assert list(tmp_path.iterdir()) == []
