"""The robustness study (saps.robustness, saps study robustness): its cases,
the seeded Monte Carlo, the statistics, a small study end to end on the
reduced plant, and bad configs (exit 2)."""

import json

import numpy as np
import pytest

from saps.cli import main
from saps.errors import SapsInputError
from saps.robustness import (CONFIG, load_config, mc_factors, mc_statistics, monte_carlo_cases,
                             settings, study_cases)


def small(tmp_path, **change):
    """The shipped config, shrunk: the coupling plant, 2 controllers, 2 speeds,
    3 vehicles, 5 s runs."""
    text = CONFIG.read_text()
    cfg = load_config()
    cfg.update(plant="coupling", controllers=["passive", "Q2"], speeds=[200, 230],
               duration=5.0, spot_checks={})
    cfg["monte_carlo"] = {**cfg["monte_carlo"], "vehicles": 3, "speeds": [230]}
    cfg.update(change)
    assert "vehicles = 100" in text            # the shipped study is the 100 vehicles
    return cfg


def test_the_shipped_study():
    s = settings(load_config())
    assert s["plant"] == "detailed-linear" and s["monte_carlo"]["vehicles"] == 100
    # the controllers: passive, the paper's Q1 and Q2, the tuned presets,
    # Q2-scheduled, a skyhook and an H-infinity controller
    ctrls = s["controllers"]
    assert ctrls[0] == "passive"
    assert {"Q1", "Q2", "Q1-tuned", "Q2-tuned", "Q2-scheduled"} <= set(ctrls)
    assert any(c.startswith("skyhook") for c in ctrls) and any(c.startswith("hinf") for c in ctrls)
    cases = study_cases(s)
    assert len(cases) == len(set(cases))
    # the spot checks on the nonlinear plant, the rest on the linear one
    assert {c.model for c in cases} == {"detailed-linear", "detailed"}


def test_monte_carlo_is_seeded_uniform_and_independent_of_the_count(tmp_path):
    s = settings(small(tmp_path))
    a = mc_factors(s)
    assert a == mc_factors(s)                                   # same seed, same vehicles
    s10 = settings(small(tmp_path, monte_carlo={**s["monte_carlo"], "vehicles": 10}))
    assert mc_factors(s10)[:3] == a                              # vehicle i is vehicle i
    f = np.array([[x for _, x in v] for v in mc_factors(settings(small(
        tmp_path, monte_carlo={**s["monte_carlo"], "vehicles": 400})))])
    assert f.min() >= 0.9 and f.max() <= 1.1
    # uniform: the mean of U(0.9, 1.1) is 1 and its variance 0.1^2 / 3
    assert abs(f.mean() - 1.0) < 3 * 0.1 / np.sqrt(3 * f.size)
    assert f.var() == pytest.approx(0.01 / 3, rel=0.05)
    keys = {k for v in a for k, _ in v}
    assert keys == set(s["monte_carlo"]["keys"])
    # each vehicle's cases carry its factors
    cases = monte_carlo_cases(s)
    assert cases[(1, "Q2", 230.0)].perturb == a[1]


def test_statistics_percentiles_and_the_diverged():
    s = {"monte_carlo": {"vehicles": 5}}
    res = {"mc": {(i, "Q2", 230.0): {"centre": float(v)} for i, v in enumerate([1, 2, 3, 4])},
           "diverged": {"mc": {(4, "Q2", 230.0)}, "cond": set()}}
    for i in range(4):
        res["mc"][(i, "passive", 230.0)] = {"centre": 10.0}
    st = mc_statistics(res, s, "Q2", 230.0, "centre")
    assert st["n"] == 4 and st["diverged"] == 1 and st["mean"] == 2.5 and st["worst"] == 4.0
    assert st["p5"] == pytest.approx(1.15) and st["p95"] == pytest.approx(3.85)  # linear
    assert st["worst_vehicle"] == 3 and st["ratio_worst"] == pytest.approx(0.4)


def test_a_small_study_end_to_end(tmp_path):
    from saps.robustness import build_study_report, run_study, study_gaps
    cfg = small(tmp_path, controllers=["passive", "Q2", "hinf"])
    out = tmp_path / "study"
    r = run_study(out, cfg, jobs=1, progress=False)
    n = 4 * 2 * 3 + 3 * 1 * 3
    assert r["n_cases"] == n and r["sweep"].ok == n
    again = run_study(out, cfg, jobs=1, progress=False)           # resumed: nothing runs
    assert again["sweep"].skipped == n and again["sweep"].ok == 0
    meta = json.loads((out / "robustness.json").read_text())
    assert len(meta["invocations"]) == 2
    stab = json.loads((out / "stability.json").read_text())["rows"]
    assert len(stab) == 4 + 3 and all(r["stable"] for r in stab)
    assert study_gaps(out) == {"missing": 0, "failed": 0, "diverged": 0}
    html = build_study_report(out, out / "report.html").read_text()
    assert "Monte Carlo of 3 vehicles" in html and "Unstable linear loops: none." in html
    # what the 7-DOF check covers: the config's keys that model reads
    keys = json.loads((out / "stability.json").read_text())["keys"]["coupling"]
    assert sorted(keys["acting"] + keys["not_acting"]) == sorted(cfg["monte_carlo"]["keys"])
    assert "do not act on that model" in html


@pytest.mark.parametrize("edit, key", [
    (lambda c: c["monte_carlo"].update(keys=["carbody.weight"]), "monte_carlo.keys"),
    (lambda c: c["monte_carlo"].update(spread=1.5), "monte_carlo"),
    (lambda c: c.update(controllers=["Q2", "passive"]), "controllers"),
    (lambda c: c["conditions"].update(bad={"payload": 2.0}), "payload"),
    (lambda c: c["conditions"].update(bad={"mass": 2.0}), "conditions.bad"),
])
def test_bad_configs_name_the_key(tmp_path, edit, key):
    cfg = small(tmp_path)
    edit(cfg)
    with pytest.raises(SapsInputError) as e:
        settings(cfg)
    assert e.value.key == key and e.value.source


def test_study_cli_bad_config_is_exit_2(tmp_path, capsys):
    bad = tmp_path / "r.toml"
    bad.write_text(CONFIG.read_text().replace('"bogie.mass",', '"bogie.masss",'))
    assert main(["study", "robustness", "--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "bogie.masss" in err and str(bad) in err


def test_reduced_check_covers_the_keys_the_7dof_model_reads():
    """Of the shipped Monte Carlo keys, the 7-DOF-Coupling model with SAPS
    (Eqs. 5-14: car-body, bogie masses and pitch inertias, primary vertical
    springs, secondary vertical spring with its reservoir branch, traction
    links, yaw-damper equivalents) reads exactly these; the converter, the
    wheelsets, the creep, the longitudinal and lateral stiffnesses and the
    primary vertical damping (replaced by SAPS) are not in its equations."""
    from saps.params import load_vehicle
    from saps.robustness import keys_acting_on
    s = settings(load_config())
    k = keys_acting_on(load_vehicle(), s["monte_carlo"]["keys"], "coupling", 0.1)
    assert set(k["acting"]) == {
        "bogie.mass", "bogie.pitch_inertia", "primary.vertical_stiffness",
        "secondary.vertical_stiffness", "secondary.reservoir_stiffness",
        "secondary.orifice_damping", "traction_link.stiffness", "yaw_damper.damping",
        "yaw_damper.series_stiffness"}
    assert set(k["not_acting"]) == {
        "converter.mount_frequency", "converter.mount_damping_ratio", "wheelset.mass",
        "wheelset.axlebox_mass", "wheel_rail.longitudinal_creep_coefficient",
        "primary.vertical_damping", "primary.longitudinal_stiffness",
        "secondary.longitudinal_stiffness", "secondary.lateral_stiffness"}


def test_detailed_linear_loop_is_the_loop_the_linear_plant_runs():
    """The loop matrix M on :func:`detailed_linear_loop` (ideal actuator)
    against the linear plant stepping the step object itself (the active
    actuator: f = each damper's share of u_ref, no clipping, no lag): after
    a rail bump, the 7 simulated accelerometer signals over 100 steps are a
    free response of M, ``ys_k = O M^k s_0`` (s_0 fitted by least squares),
    to 1e-7 (measured 2e-10; without the sensors' feedthrough from the force,
    or with the force sign flipped, 2 % is left).  The built-in hinf is
    unstable on this plant (radius 1.038, a 31 Hz mode)."""
    from saps.detailed.linear_plant import closed_loop_outputs, linear_plant
    from saps.linear_controller import LinearSAPSController, closed_loop_matrix
    from saps.params import load_vehicle
    from saps.robustness import detailed_linear_loop
    from saps.run import Case, design_controller
    p, v, h = load_vehicle(), 230 / 3.6, 1e-3
    ctrl = design_controller(Case(controller="hinf", dt=h).resolved().check(), p).discrete(h)
    lp = linear_plant(p, v)
    N = 100
    W = np.zeros((N + 1, 8))
    W[:3, 4:] = 1e-4                                         # a 0.1 mm rail bump, 2 ms
    out = closed_loop_outputs(lp.discrete(h), W, LinearSAPSController(ctrl, p, actuator="active"))[0]
    Y = out[3:, lp.rows("sensor")]                           # the rail is 0 from step 3 on
    m = detailed_linear_loop(p, v)
    M = closed_loop_matrix(m, ctrl, 0.0)                     # state [x, xc, u_prev]
    n, nc = m.A.shape[0], ctrl.order
    O = np.zeros((7, M.shape[0]))
    O[:, :n], O[:, n + nc:] = m.Cs, m.Ds
    rows, P = [], np.eye(M.shape[0])
    for _ in range(len(Y)):
        rows.append(O @ P)
        P = M @ P
    Phi = np.vstack(rows)
    s0 = np.linalg.lstsq(Phi, Y.ravel(), rcond=None)[0]
    assert np.linalg.norm(Phi @ s0 - Y.ravel()) < 1e-7 * np.linalg.norm(Y)
    assert np.abs(np.linalg.eigvals(M)).max() > 1.03


STUDY = """title = "small"
kind = "robustness"
plant = "coupling"
controllers = ["passive", "Q2"]
speeds = [230]
duration = 5.0
seed = 1
dt = 1e-3
[conditions]
nominal = {}
"T_r 30 ms" = {lag_time = 0.030}
[monte_carlo]
vehicles = 2
seed = 14
spread = 0.1
speeds = [230]
keys = ["bogie.mass", "yaw_damper.damping"]
"""


def test_study_report_and_timing_say_what_ran(tmp_path, capsys):
    """Without [spot_checks] the report says there were none (not "spot checks
    on the nonlinear plant"); the CLI's wall times add up: this invocation's
    cases and checks are part of the total over the invocations, and with the
    report they are at most the whole wall time."""
    import re
    cfg = tmp_path / "small.toml"
    cfg.write_text(STUDY)
    out = tmp_path / "o"
    for n in (1, 2):
        assert main(["study", "robustness", "--config", str(cfg), "--out", str(out),
                     "--jobs", "1", "--no-progress"]) == 0
        text = capsys.readouterr().out
        m = re.search(r"wall time (\d+) s: cases and stability checks (\d+) s \(over all (\d+) "
                      r"invocation\(s\) of the study: (\d+) s\), report (\d+) s", text)
        assert m, text
        total, run, count, every, report = map(int, m.groups())
        assert count == n and run <= every and run + report <= total + 1
        meta = json.loads((out / "robustness.json").read_text())
        assert round(meta["wall_time_s"]) == every
    html = (out / "report.html").read_text()
    assert "(no spot checks)" in html and "spot checks on" not in html.lower()
    assert "the 7-DOF-Coupling model" in html
