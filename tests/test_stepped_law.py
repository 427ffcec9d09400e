"""SteppedLaw (saps.stepped_law): a controller's law on the ideal semi-active
dampers as two products and a clip per sample, against the step objects that
write Eq. 2 and Eq. 3 out (saps.damper.SemiActiveDampers: min/max of the
signed bounds, the lag update), on random inputs that clip often."""

import numpy as np
import pytest

from saps import controllers
from saps.linear_controller import linear_law
from saps.params import load_vehicle
from saps.stepped_law import SteppedLaw

H = 1e-3


@pytest.fixture(scope="module")
def p():
    return load_vehicle()


def _inputs(n=3000, seed=5):
    rng = np.random.default_rng(seed)
    ys = rng.standard_normal((n, 7))
    v = 0.03 * rng.standard_normal((n, 8))
    v[::97] = 0.0                                      # zero speed: a zero-width band
    return ys, v


@pytest.mark.parametrize("name", ["Q2", "skyhook"])
def test_stepped_law_is_the_step_object(p, name):
    """Forces, references, demands and estimates of every sample, and the step
    object's state after the last one, within rounding of the step object's."""
    design = controllers.design(p, name)
    obj = controllers.step_controller(design, p, H)
    twin = controllers.step_controller(design, p, H)
    law = SteppedLaw(linear_law(twin))
    ys, v = _inputs()
    rows = {"force": [], "u_ref": [], "demand": [], "estimate": []}
    est = getattr(obj, "estimate", None)
    Z, F = [], []
    for k in range(len(ys)):
        rows["force"].append(np.array(obj.step(ys[k], v[k]), float))
        rows["u_ref"].append(np.array(obj.uref, float))
        rows["demand"].append(np.array(obj.dampers.demand, float))
        rows["estimate"].append(np.array(est() if callable(est) else obj.lqg.x, float))
        F.append(law.step(ys[k], v[k]).copy())
        Z.append(law.z.copy())
    out = law.outputs(np.array(Z))
    ref = {k: np.array(x) for k, x in rows.items()}
    f = ref["force"]
    clipped = np.abs(ref["demand"] - np.repeat(ref["u_ref"], 2, axis=1) / 2) > 1e-6
    assert 0.2 < clipped.mean() < 0.95                 # Eq. 2 is active, and not always
    scale = np.abs(f).max()
    assert np.abs(np.array(F) - f).max() <= 1e-12 * scale
    for k in ("force", "u_ref", "demand"):
        assert np.abs(out[k] - ref[k]).max() <= 1e-12 * np.abs(ref[k]).max(), k
    if ref["estimate"].shape[1]:
        assert np.abs(out["estimate"] - ref["estimate"]).max() <= \
            1e-12 * np.abs(ref["estimate"]).max()
    # the step object left as its own steps leave it
    law.finish()
    state = (lambda c: (c.lqg.x if hasattr(c, "lqg") else c.xc, c.u, c.uref, c.force,
                        np.asarray(c.dampers.force, float),
                        np.asarray(c.dampers.demand, float)))
    for a, b in zip(state(twin), state(obj)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * max(np.abs(b).max(), 1.0))
    # and the step object goes on from there
    np.testing.assert_allclose(twin.step(ys[0], v[0]), obj.step(ys[0], v[0]), rtol=0,
                               atol=1e-12 * scale)


def test_no_law_for_what_is_not_linear(p):
    """MR dampers, faults and a step object that has run have no LinearLaw."""
    design = controllers.design(p, "Q2")
    assert linear_law(controllers.step_controller(design, p, H, actuator="mr")) is None
    assert linear_law(controllers.step_controller(design, p, H,
                                                  faults=["damper1=soft"])) is None
    ran = controllers.step_controller(design, p, H)
    ran.step(np.ones(7), np.full(8, 0.01))
    assert linear_law(ran) is None
