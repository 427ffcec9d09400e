"""Uncertainty knobs: payload (EN 15663 load cases), damper lag, perturbation of any value."""

import math

import numpy as np
import pytest

from saps.errors import SapsInputError
from saps.params import REFERENCE_VEHICLE, load_vehicle
from saps.reduced import build_reduced
from saps.uncertainty import lag_time, parse_perturb, payload, perturb


@pytest.fixture(scope="module")
def p():
    return load_vehicle()


@pytest.mark.parametrize("path", [None, REFERENCE_VEHICLE])
def test_both_vehicle_files_state_a_payload(path):
    v = load_vehicle(path)
    assert v.payload is not None
    # +15..25 % of the car-body mass (issue 14, EN 15663 normal payload)
    assert 0.15 <= v.payload.mass / v.carbody.mass <= 0.25
    # spread evenly over a 20 m compartment: J = m l^2 / 12 within 1 %
    assert v.payload.pitch_inertia == pytest.approx(v.payload.mass * 20.0**2 / 12, rel=0.01)


def test_payload_adds_mass_and_inertia_at_fixed_bending_stiffness(p):
    full = payload(p, 1.0)
    half = payload(p, 0.5)
    assert payload(p, 0.0) == p
    assert full.carbody.mass == pytest.approx(p.carbody.mass + p.payload.mass)
    assert half.carbody.pitch_inertia == pytest.approx(p.carbody.pitch_inertia
                                                       + 0.5 * p.payload.pitch_inertia)
    # f1 ~ 1/sqrt(m) at fixed EI: the modal stiffness of the bending coordinate is unchanged
    k0 = build_reduced(p, "coupling").K[6, 6]
    for q in (half, full):
        assert build_reduced(q, "coupling").K[6, 6] == pytest.approx(k0, rel=1e-12)
        assert q.carbody.bending_frequency == pytest.approx(
            p.carbody.bending_frequency * math.sqrt(p.carbody.mass / q.carbody.mass), rel=1e-12)
    # the changed vehicle never shares the nominal digest (result stores)
    assert full.digest != p.digest and "payload 1" in full.source
    # only the car-body changed
    assert full.bogie == p.bogie and full.yaw_damper == p.yaw_damper


def test_lag_time_and_perturb(p):
    assert lag_time(p, 0.03).semi_active_damper.time_constant == 0.03
    q = perturb(p, {"yaw_damper.damping": 1.5, "carbody.mass": 1.1})
    assert q.yaw_damper.damping == pytest.approx(1.5 * p.yaw_damper.damping)
    assert q.carbody.mass == pytest.approx(1.1 * p.carbody.mass)
    assert q.carbody.bending_frequency == p.carbody.bending_frequency    # value scaled, no more
    assert q.primary == p.primary and q.digest != p.digest
    assert parse_perturb("carbody.mass=1.1, yaw_damper.damping=0.5") == {
        "carbody.mass": 1.1, "yaw_damper.damping": 0.5}
    # the damper of a run takes the knob's T_r
    from saps.damper import SemiActiveDampers
    d = SemiActiveDampers.from_params(lag_time(p, 0.02), step=1e-3)
    assert d.alpha == pytest.approx(math.exp(-1e-3 / 0.02))


@pytest.mark.parametrize("knob, match", [
    (lambda p: payload(p, 1.2), "key 'payload'.*out of range.*0..1"),
    (lambda p: payload(p, float("nan")), "key 'payload'.*finite"),
    (lambda p: payload(p, "full"), "key 'payload'.*not a real number"),
    (lambda p: lag_time(p, -0.01), "key 'lag_time'.*out of range"),
    (lambda p: lag_time(p, float("inf")), "key 'lag_time'.*finite"),
    (lambda p: perturb(p, {"carbody.weight": 1.1}), "key 'perturb'.*unknown vehicle-file value"),
    (lambda p: perturb(p, {"carbody": 1.1}), "key 'perturb'.*unknown vehicle-file value"),
    (lambda p: perturb(p, {"semi_active_damper.dampers_per_wheelset": 2}), "real-valued"),
    (lambda p: perturb(p, {"sensors.bogie_positions": 2}), "real-valued"),
    (lambda p: perturb(p, {"carbody.mass": -1}), "factor must be a finite number > 0"),
    (lambda p: perturb(p, {"carbody.mass": 0.0}), "factor must be a finite number > 0"),
    (lambda p: perturb(p, {"carbody.mass": float("inf")}), "carbody.mass=inf.*> 0"),
    (lambda p: perturb(p, {"converter.mass": 20.0}), "changed vehicle is not valid.*converter.mass"),
    (lambda p: perturb(p, {"semi_active_damper.d_min": 30.0}), "d_min must not exceed d_max"),
    (lambda p: perturb(p, {}), "no values to perturb"),
    (lambda p: parse_perturb("carbody.mass"), "KEY=FACTOR"),
    (lambda p: parse_perturb("carbody.mass=big"), "not a number"),
])
def test_bad_knobs_name_the_option(p, knob, match):
    with pytest.raises(SapsInputError, match=match):
        knob(p)


def test_payload_needs_the_section(p):
    bare = p.model_copy(update={"payload": None})
    with pytest.raises(SapsInputError, match=r"no \[payload\] section"):
        payload(bare, 0.5)


def test_controller_stays_designed_on_the_nominal_vehicle(p):
    """The knob changes the plant only: the run names the changed vehicle, the
    design its own (nominal) model."""
    from saps.control import PAPER_PRESETS, design_lqg
    from saps.simulate import RunSettings, simulate
    d = design_lqg(p, PAPER_PRESETS["Q2"], name="Q2")
    full = payload(p, 1.0)
    res = simulate(full, RunSettings(model="coupling", duration=5.0, settle=0.5), design=d)
    assert "payload 1" in res.meta["vehicle"]
    assert d.model.M[0, 0] == p.carbody.mass
    assert np.isfinite(res.channels["a_centre"]).all()
