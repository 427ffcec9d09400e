"""The tuning procedure (saps.tune.Tuner) on a cost landscape known in advance.

The landscape: every weight set costs 0.5 except the paper's own weights,
which cost 0.3, and passive, 1.0.  The one-at-a-time scans and the
coordinate descent then stall at 0.5 (a local optimum: no single change
helps); the procedure must still return the paper's weights, because it
checks them on the same plant (step 3 of the module docstring)."""

import pytest

from saps.control import PAPER_PRESETS
from saps.params import load_vehicle
from saps.tune import STRUCTURES, Evaluation, Tuner, TuneSettings


def landscape(preset):
    paper = {k: v for k, v in PAPER_PRESETS[preset].items() if k in STRUCTURES[preset]}

    def _evaluate(self, weights):
        if not weights:
            return Evaluation({}, 1.0, 1.0, 1.0, 0.0, True, "passive")
        cost = 0.3 if weights == paper else 0.5
        return Evaluation(weights, cost, cost, cost, 1000.0, True)
    return paper, _evaluate


@pytest.mark.parametrize("preset", ["Q1", "Q2"])
def test_the_tuned_preset_is_never_worse_than_the_papers_weights(monkeypatch, preset):
    paper, fake = landscape(preset)
    monkeypatch.setattr(Tuner, "_evaluate", fake)
    r = Tuner(load_vehicle(), TuneSettings(preset=preset, seeds=(1,), duration=1.0)).run()
    assert r["result"]["cost"] == pytest.approx(0.3)
    assert r["weights"] == dict(sorted(paper.items()))
    assert any(st["step"] == "paper's weights" for st in r["steps"])
