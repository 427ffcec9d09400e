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
