"""Modal skyhook on the 4 bogie-frame accelerometers; the plant-agnostic tuner; presets."""

import math
import warnings

import numpy as np
import pytest

from saps.control import ControllerDesignError, controller_presets, store_preset, tuned_presets
from saps.controllers import design, resolve
from saps.errors import SapsInputError
from saps.params import load_vehicle
from saps.reduced import build_reduced
from saps.run import Result, RunSettings, evaluate, register_plant
from saps.simulate import simulate
from saps.skyhook import (BOGIE_SENSORS, axle_split_matrix, bogie_modal_matrix, default_gains,
                          design_skyhook, tune_skyhook)
from saps.tune import GRID, TuneSettings

H = 1e-3


@pytest.fixture(scope="module")
def p():
    return load_vehicle()


def test_modal_accelerations_from_the_four_bogie_sensors(p):
    """A rigid bogie motion z'' + x th'' at the sensor positions is recovered exactly,
    and no car-body sensor enters."""
    S = bogie_modal_matrix(p)
    xf, xr = p.sensors.bogie_positions
    modal = np.array([0.3, -2.0, -0.7, 1.5])              # z1'', th1'', z2'', th2''
    ys = np.zeros(7)
    ys[:3] = [5.0, -3.0, 8.0]                             # car-body signals: must be ignored
    ys[3:] = [modal[0] + xf * modal[1], modal[0] + xr * modal[1],
              modal[2] + xf * modal[3], modal[2] + xr * modal[3]]
    np.testing.assert_allclose(S @ ys, modal, rtol=1e-14)
    assert not S[:, :3].any() and BOGIE_SENSORS == (3, 4, 5, 6)
    # the model's own sensor rows agree: Ss x'' over a bogie motion
    m = build_reduced(p, "coupling", semi_active=True)
    assert m.sensors[3:] == ("bogie1_front", "bogie1_rear", "bogie2_front", "bogie2_rear")


def test_axle_split_reproduces_bounce_force_and_pitch_moment(p):
    """U = G [F_z1, M1, F_z2, M2] acts on the bogies (through the model's Bu) as
    exactly F_z on Zt and M on th_t."""
    G = axle_split_matrix(p)
    m = build_reduced(p, "coupling", semi_active=True)
    demand = np.array([1200.0, -350.0, -800.0, 90.0])
    gen = m.Bu @ (G @ demand)                            # generalised forces on x_gen
    np.testing.assert_allclose(gen[[2, 3, 4, 5]], demand, rtol=1e-13)
    assert not gen[[0, 1, 6]].any()


@pytest.mark.parametrize("f", [1.0, 3.0, 11.5, 40.0])
def test_leaky_integrator_closed_form(p, f):
    """Steady response to a = sin(w t): v = a / (j w + w_c) (phase and gain) to
    the half-sample accuracy of the discretisation."""
    d = design_skyhook(p, c_z=1.0, c_theta=0.0, corner_hz=1.0)
    c = d.discrete(H)
    w, wc = 2 * np.pi * f, 2 * np.pi * 1.0
    t = np.arange(int(round(20 / H))) * H
    a = np.sin(w * t)
    xc = np.zeros(4)
    v = np.empty_like(t)
    for k, ak in enumerate(a):
        ys = np.zeros(7)
        ys[3] = ys[4] = ak                                # pure bounce of bogie 1
        xc = c.Ac @ xc + c.Bc @ np.concatenate([ys, np.zeros(4)])
        v[k] = xc[0]
    ref = np.imag(np.exp(1j * w * t) / (1j * w + wc))
    tail = t > 10.0
    np.testing.assert_allclose(v[tail], ref[tail], atol=abs(1 / (1j * w + wc)) * w * H)



@pytest.mark.parametrize("f", [7.0, 11.5])
def test_sampled_estimate_leads_by_the_corner_and_half_a_sample(p, f):
    """The sampled leaky integrator's estimate leads the velocity at t_k by
    atan(f_c/f) (the continuous a/(s + w_c)) plus w h/2 (a[k] taken over the
    step ending at k): 9.4 deg at 7 Hz, 7.0 deg at 11.5 Hz at 1 kHz (skyhook
    docstring); checked against the closed form b/(1 - a e^(-jwh)) of the
    recurrence."""
    d = design_skyhook(p, c_z=1.0, c_theta=0.0, corner_hz=1.0)
    c = d.discrete(H)
    w, wc = 2 * np.pi * f, 2 * np.pi * 1.0
    t = np.arange(int(round(20 / H))) * H
    xc, v = np.zeros(4), np.empty_like(t)
    for k, ak in enumerate(np.cos(w * t)):
        ys = np.zeros(7)
        ys[3] = ys[4] = ak                                # pure bounce of bogie 1
        xc = c.Ac @ xc + c.Bc @ np.concatenate([ys, np.zeros(4)])
        v[k] = xc[0]
    tail = t > 10.0
    e = np.exp(-1j * w * t[tail])
    lead = np.degrees(np.angle(np.sum(v[tail] * e) / np.sum(np.sin(w * t[tail]) / w * e)))
    a = np.exp(-wc * H)
    closed = np.degrees(np.angle(1j * w * (1 - a) / wc / (1 - a * np.exp(-1j * w * H))))
    assert lead == pytest.approx(closed, abs=0.01)
    assert lead == pytest.approx(np.degrees(np.arctan(1.0 / f) + w * H / 2), abs=0.01)
    assert round(lead, 1) == {7.0: 9.4, 11.5: 7.0}[f]

def test_skyhook_law_and_sensor_use(p):
    """uref = G diag(-c) v; the output does not depend on car-body sensors or u_prev."""
    d = design_skyhook(p, c_z=2e5, c_theta=5e5)
    c = d.discrete(H)
    assert not c.Bc[:, :3].any() and not c.Dc[:, :3].any()
    assert not c.Bc[:, 7:].any() and not c.Dc[:, 7:].any()
    step = d.step_controller(p, H, actuator="active")
    for _ in range(50):                                   # constant bounce velocity build-up
        ys = np.zeros(7)
        ys[3:5] = 1.0
        step.step(ys, np.zeros(8))
    v = step.estimate()
    assert v[1] == pytest.approx(0) and v[0] > 0
    Fz = step.uref[0] + step.uref[1]
    assert Fz == pytest.approx(-2e5 * v[0], rel=1e-12)
    assert step.uref[0] == pytest.approx(step.uref[1], rel=1e-12)   # no pitch demand


def test_default_gains_are_half_critical(p):
    g = default_gains(p)
    m, k = p.bogie.mass, 2 * p.primary.vertical_stiffness
    assert g["c_z"] / (2 * math.sqrt(k * m)) == pytest.approx(0.5)


def test_bad_parameters_and_too_high_gain(p):
    with pytest.raises(SapsInputError, match="c_z"):
        design_skyhook(p, c_z=-1.0)
    with pytest.raises(SapsInputError, match="corner"):
        design_skyhook(p, corner_hz=20.0)
    # a sky damper of 1e7 N m s/rad on a 1600 kg m^2 bogie crosses over near 1 kHz:
    # the sampled loop (1 ms) cannot be stable, and the design says so
    with pytest.raises(ControllerDesignError, match="refused: the skyhook .* unstable"):
        design_skyhook(p, c_theta=1e7)


def test_skyhook_improves_on_passive_on_the_reduced_plant(p):
    spec = resolve("skyhook-tuned-coupling")
    assert spec.kind == "skyhook"
    d = design(p, spec)
    s = RunSettings(model="coupling", speed=230 / 3.6, duration=20.0, seed=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = evaluate(simulate(p, s))["nmvz"]
        res = simulate(p, s, design=d)
        nm = evaluate(res)["nmvz"]
    assert nm["centre"] < 0.7 * ref["centre"] and nm["front"] < 0.8 * ref["front"]
    assert {f"est_{n}" for n in ("dZt1", "dtht1", "dZt2", "dtht2")} <= set(res.channels)
    # the velocity estimate follows the true bogie velocity at the controlled modes
    err = res.channels["est_dtht1"] - res.channels["dtht1"]
    assert np.std(err) < 0.3 * np.std(res.channels["dtht1"])


def _fake_result(amplitude, settings):
    """A Result whose N_MVz is proportional to ``amplitude`` (same record shape)."""
    t = np.arange(int(settings.duration / settings.dt)) * settings.dt
    a = amplitude * np.sin(2 * np.pi * 10.0 * t)
    ch = {f"a_{pos}": a for pos in ("front", "centre", "rear")}
    for j in range(4):
        ch[f"u_ref{j + 1}"] = ch[f"u_applied{j + 1}"] = np.zeros_like(t)
    for d in range(8):
        ch[f"damper{d + 1}_force"] = np.full_like(t, 100.0)
        ch[f"damper{d + 1}_demand"] = np.full_like(t, 100.0)
        ch[f"damper{d + 1}_velocity"] = np.full_like(t, -0.01)
    return Result(t=t, channels=ch, settings=settings)


def _bowl_plant(p):
    """A plant whose N_MVz ratio has its minimum 0.3 at c_z = 10^0.5 x default
    and c_theta = 10 x default (on the scan grid): ``(plant, best gains)``."""
    d0 = default_gains(p)
    best = {"c_z": d0["c_z"] * 10**0.5, "c_theta": d0["c_theta"] * 10.0}

    def plant(case, params, design):
        settings = case.run_settings()
        if design is None:
            return _fake_result(1.0, settings)
        dist = sum(math.log10(max(getattr(design, n), 1.0) / best[n]) ** 2 for n in best)
        return _fake_result(0.3 + 0.1 * dist, settings)

    return plant, best


def test_tuner_is_plant_agnostic_and_finds_the_optimum(p, monkeypatch):
    """Any registered plant: one whose N_MVz has its minimum at c_z = 10^0.5 x
    default and c_theta = 10 x default (on the scan grid); the paper's
    procedure finds it."""
    plant, best = _bowl_plant(p)
    import saps.run
    monkeypatch.setattr(saps.run, "_PLANTS", dict(saps.run._PLANTS))    # registered for this test
    register_plant("test-skyhook-bowl", plant)
    r = tune_skyhook(p, TuneSettings(preset="Q1", model="test-skyhook-bowl", seeds=(1,),
                                     duration=5.0))
    assert r["kind"] == "skyhook"
    for n in best:
        assert r["weights"][n] == pytest.approx(best[n], rel=1e-6)
    assert r["result"]["ratio_centre"] == pytest.approx(0.3, rel=1e-3)
    assert r["weights"]["corner_hz"] == 1.0 and len(GRID) == 9


def test_saps_tune_controller_skyhook_tunes_and_stores(p, monkeypatch, tmp_path, capsys):
    """``saps tune --controller skyhook``: the same procedure from the command
    line (on the bowl plant above), ``--write`` stores the preset with the
    command that makes it; bad options exit 2."""
    import json

    import saps.control
    import saps.run
    from saps.cli import main
    plant, best = _bowl_plant(p)
    monkeypatch.setattr(saps.run, "_PLANTS", dict(saps.run._PLANTS))
    register_plant("test-skyhook-bowl", plant)
    f = tmp_path / "controllers.toml"
    f.write_text(saps.control.TUNED_FILE.read_text())
    for e in controller_presets().values():          # the weight tables beside it
        if "weight_table" in e:
            (tmp_path / e["weight_table"]).write_text(
                (saps.control.TUNED_FILE.parent / e["weight_table"]).read_text())
    monkeypatch.setattr(saps.control, "TUNED_FILE", f)
    argv = ["tune", "--controller", "skyhook", "--model", "test-skyhook-bowl", "--seeds", "1",
            "--duration", "5"]
    assert main(argv + ["--write", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["kind"] == "skyhook"
    for n in best:
        assert r["weights"][n] == pytest.approx(best[n], rel=1e-6)
    stored = saps.control.controller_presets(f)["skyhook-tuned-test-skyhook-bowl"]
    assert stored["kind"] == "skyhook"
    assert stored["parameters"]["c_z"] == pytest.approx(best["c_z"], rel=1e-6)
    assert stored["command"].startswith("saps tune --controller skyhook --model test-skyhook-bowl")
    for bad in (["--design-model", "classic"], ["--speed", "1000"]):
        assert main(argv + bad) == 2, bad
    assert main([a if a != "test-skyhook-bowl" else "nowhere" for a in argv]) == 2
    with pytest.raises(SystemExit) as exc:                 # argparse's choices: exit 2
        main(["tune", "--controller", "bogus"])
    assert exc.value.code == 2


def test_presets_of_other_kinds_round_trip(tmp_path):
    """A skyhook preset is stored beside the LQG ones; both load back, the LQG
    weights unchanged."""
    from saps.control import TUNED_FILE
    f = tmp_path / "controllers.toml"
    f.write_text(TUNED_FILE.read_text())
    for e in controller_presets().values():          # the weight tables beside it
        if "weight_table" in e:
            (tmp_path / e["weight_table"]).write_text((TUNED_FILE.parent / e["weight_table"])
                                                      .read_text())
    before = tuned_presets(f)
    store_preset("skyhook-test", {"kind": "skyhook", "parameters": {"c_z": 1.1e5, "c_theta": 2e6,
                                                                      "corner_hz": 1.0},
                                  "command": "x", "tuned_on": "coupling", "ratio_front": 0.5,
                                  "ratio_centre": 0.4, "peak_force_n": 2e3, "saps_version": "0"}, f)
    assert tuned_presets(f) == before
    e = controller_presets(f)["skyhook-test"]
    assert e["kind"] == "skyhook" and e["parameters"]["c_theta"] == 2e6
    f.write_text(f.read_text().replace('kind = "skyhook"', 'kind = "fuzzy"'))
    with pytest.raises(SapsInputError, match="unknown controller kind.*allowed: lqg"):
        controller_presets(f)


def test_the_lag_margin_is_a_bound_when_the_loop_stays_stable(p):
    """The default skyhook's linear loop is stable at every T_r a run accepts
    (up to 0.2 s: its spectral radius there, computed here, is below 1), so the
    summary gives ``lag_margin_s_at_least`` = 0.2 s, not a margin (it said
    ``lag_margin_s: 0.05``, the end of a shorter search, as if it were one)."""
    from saps.linear_controller import spectral_radius
    from saps.skyhook import design_skyhook
    d = design_skyhook(p)
    assert spectral_radius(d.model, d.discrete(1e-3), 0.2) < 1
    st = d.summary()["stability"]
    assert "lag_margin_s" not in st and st["lag_margin_s_at_least"] == 0.2
