"""The controller registry (saps.controllers): names a stored preset may not
take, and refusals that name what the user typed."""

import math

import pytest

import saps.control
import saps.tune
from saps.cli import main
from saps.controllers import SCHEDULED_SUFFIX, resolve
from saps.errors import SapsInputError
from saps.params import load_vehicle

BUILT_IN = ("passive", "custom", "cz", "ctheta", "q", "tz", "ttheta", "Q1", "Q2", "skyhook", "hinf")


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def presets(tmp_path, monkeypatch):
    """A copy of models/controllers.toml (and its weight tables) as the preset file."""
    src = saps.control.TUNED_FILE
    for f in src.parent.glob("*.toml"):
        if f.name == src.name or f.name in src.read_text():
            (tmp_path / f.name).write_text(f.read_text())
    monkeypatch.setattr(saps.control, "TUNED_FILE", tmp_path / src.name)
    return tmp_path / src.name


def _no_tuning(*a, **kw):
    raise AssertionError("tuning started despite a refused --name")


@pytest.mark.parametrize("controller", ["lqg", "skyhook"])
@pytest.mark.parametrize("name", [*BUILT_IN, "Q1-tuned-scheduled", "Q2-scheduled",
                                  "skyhook-scheduled-fixed", "Q2-scheduled-fixed"])
def test_tune_refuses_the_name_of_a_built_in_or_derived_controller(
        capsys, presets, monkeypatch, controller, name):
    """`saps tune --name skyhook --write` stored an LQG that then ran as
    `--controller skyhook`: every name resolve gives to something else is
    refused before tuning (exit 2, naming --name, the value and the rule)."""
    monkeypatch.setattr(saps.tune.Tuner, "run", _no_tuning)
    monkeypatch.setattr(saps.tune, "tune_controller_kind", _no_tuning)
    before = presets.read_text()
    code, out, err = run(capsys, "tune", "--controller", controller, "--name", name, "--seeds",
                         "1", "--duration", "5", "--write")
    assert code == 2, err
    assert "Traceback" not in err
    assert "--name: bad preset name" in err and f"(got '{name}')" in err
    assert "not passive, custom, cz, ctheta, q, tz, ttheta, Q1, Q2, skyhook, hinf" in err
    assert presets.read_text() == before
    assert resolve("skyhook").kind == "skyhook" and resolve("hinf").kind == "hinf"


def test_preset_names_a_user_may_give():
    from saps.controllers import check_preset_name
    for name in ("Q1-tuned-coupling", "my.preset+2", "skyhook-tuned-detailed", "hinf2"):
        assert check_preset_name(name) == name
    # NAME-scheduled only for a scheduled preset (Q2-scheduled: weights per speed)
    assert check_preset_name("Q2-scheduled", "scheduled") == "Q2-scheduled"
    with pytest.raises(SapsInputError, match="derived controller"):
        check_preset_name("Q2-scheduled", "lqg")
    for bad in ("", "-x", "a b", "x" * 65, 'x"y'):
        with pytest.raises(SapsInputError, match="bad preset name"):
            check_preset_name(bad)


@pytest.mark.parametrize("entry, key", [
    ('[preset."skyhook"]\n[preset."skyhook".weights]\nctheta = 7.9e5\ncz = 5e5\nq = 1e6\n',
     "preset.skyhook"),
    ('[preset."hinf"]\nkind = "skyhook"\n[preset."hinf".parameters]\nc_z = 1e5\n', "preset.hinf"),
    ('[preset."Q1"]\n[preset."Q1".weights]\ncz = 1.0\n', "preset.Q1"),
    ('[preset."Q1-tuned-scheduled"]\n[preset."Q1-tuned-scheduled".weights]\ncz = 1.0\n',
     "preset.Q1-tuned-scheduled"),
])
def test_a_stored_preset_never_shadows_a_built_in(presets, entry, key):
    """An entry of models/controllers.toml named like a built-in controller is
    an error naming the file and the key, for every name looked up, not a
    silent replacement (the stored LQG ran as `skyhook`) or a silent loss."""
    presets.write_text(presets.read_text() + "\n" + entry)
    for name in ("skyhook", "Q1", "Q2-tuned", "hinf-scheduled"):
        with pytest.raises(SapsInputError) as exc:
            resolve(name)
        assert str(presets) in str(exc.value) and f"key '{key}'" in str(exc.value)
        assert "built-in" in str(exc.value) or "derived" in str(exc.value)


def test_the_preset_file_as_shipped_resolves():
    assert resolve("skyhook").kind == "skyhook" and resolve("skyhook").parameters == {}
    assert resolve("Q2-scheduled").kind == "scheduled"
    assert resolve("Q2-tuned" + SCHEDULED_SUFFIX).kind == "scheduled"


def test_saps_run_with_a_shadowing_preset_exits_2_naming_the_file(capsys, presets):
    presets.write_text(presets.read_text()
                       + '\n[preset."skyhook"]\n[preset."skyhook".weights]\ncz = 5e5\n')
    code, out, err = run(capsys, "run", "--controller", "skyhook", "--speed", "230",
                         "--duration", "5")
    assert code == 2 and "Traceback" not in err
    assert str(presets) in err and "preset.skyhook" in err


@pytest.mark.parametrize("argv, present, absent", [
    # the MR command law and the fallback have defaults: the user typed --dampers / --fault
    (["run", "--controller", "skyhook", "--dampers", "mr"],
     ["--dampers", "(got 'mr')", "semi-active, active", "fixed-speed LQG"], ["--mr-command"]),
    (["run", "--controller", "hinf", "--dampers", "mr"], ["--dampers", "(got 'mr')"],
     ["--mr-command"]),
    (["run", "--controller", "skyhook", "--fault", "damper1=soft"],
     ["--fault", "damper1=soft", "fixed-speed LQG"], ["--fallback", "observer"]),
    (["run", "--controller", "Q2-scheduled-fixed", "--fault", "damper1=soft"],
     ["--fault", "damper1=soft", "scheduled"], ["--fallback"]),
    (["run", "--controller", "nosuch-scheduled"],
     ["--controller", "(got 'nosuch-scheduled')", "no controller 'nosuch'", "Q2-tuned"], []),
    (["run", "--controller", "nosuch-scheduled-fixed"],
     ["(got 'nosuch-scheduled-fixed')", "no controller 'nosuch'"], []),
    (["run", "--controller", "skyhook-scheduled"],
     ["(got 'skyhook-scheduled')", "'skyhook' is a skyhook controller"], []),
])
def test_refusals_name_what_the_user_typed(capsys, argv, present, absent):
    code, out, err = run(capsys, *argv, "--speed", "230", "--duration", "5")
    assert code == 2 and "Traceback" not in err, err
    for f in present:
        assert f in err, (f, err)
    for f in absent:
        assert f not in err, (f, err)


def test_hinf_rate_below_the_roll_off_names_the_rate(capsys):
    """`saps design --controller hinf --rate 250` named the preset's roll-off
    keys; the user set the rate: the roll-off of the preset (16 Hz x sqrt(100)
    = 160 Hz) must lie below the Nyquist frequency rate / 2, so rate > 320 Hz."""
    from saps.hinf import ROLLOFF_GAIN, ROLLOFF_HZ, design_hinf
    assert resolve("hinf").parameters == {}             # the built-in: design_hinf's defaults
    top = ROLLOFF_HZ * math.sqrt(ROLLOFF_GAIN)
    code, out, err = run(capsys, "design", "--controller", "hinf", "--rate", "250")
    assert code == 2 and "Traceback" not in err
    assert err.count("--rate") == 1 and "(got 250.0)" in err
    assert f"> {2 * top:g} Hz" in err and "key 'rolloff" not in err
    with pytest.raises(SapsInputError) as exc:
        design_hinf(load_vehicle(), controller_rate=2 * top)           # the limit itself
    assert exc.value.key == "controller_rate" and exc.value.value == 2 * top
