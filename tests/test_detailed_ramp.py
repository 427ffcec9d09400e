"""Varying speed on the nonlinear detailed plant (issue 14): the rail read at
s(t) = int v dt, the creep damping f11/v(t), a scheduled controller following
v(t), the speed channel; the linearised plant refuses a speed profile.

References: a model built at the other speed (a second derivation of the
creep damping f11/V), the closed form s(t) = v0 t + (v1 - v0) t^2 / (2 T) of
a linear ramp, and Exudyn's own parameter read-back.
"""

import math

import numpy as np
import pytest

from saps.errors import SapsInputError
from saps.params import load_vehicle
from saps.run import Case, simulate_case
from saps.speed_profile import SpeedProfile

P = load_vehicle()
V0, V1 = 150 / 3.6, 250 / 3.6


@pytest.fixture(scope="module")
def runs():
    """Passive 5 s runs: built at V1; built at V0 and run at V1 through the
    correction; the same with the correction held at V0."""
    from saps.detailed.solve import run_track
    from saps.detailed.vehicle import build_detailed, simulate_detailed
    out = {}
    ref = build_detailed(P, speed=V1)
    prof = run_track("vehicle", V1, ref.axle_positions, 5.0, settle=0.5, track=P.track)
    out["built at V1"] = simulate_detailed(ref, 5.0, track_profile=prof, settle=0.5)
    const = SpeedProfile.ramp(V1, V1, 10.0)
    m = build_detailed(P, speed=V0, varying_speed=True)
    out["model"] = m
    out["corrected"] = simulate_detailed(m, 5.0, track_profile=prof, settle=0.5,
                                         speed_profile=const)
    stuck = build_detailed(P, speed=V0, varying_speed=True)
    stuck.set_running_speed(V0)
    stuck.set_running_speed = lambda v: setattr(stuck, "running_speed", v)   # creep held at V0
    out["creep at V0"] = simulate_detailed(stuck, 5.0, track_profile=prof, settle=0.5,
                                           speed_profile=const)
    return out


def test_creep_correction_gives_the_damping_of_the_other_speed(runs):
    m = runs["model"]
    f11 = P.wheel_rail.longitudinal_creep_coefficient
    assert len(m.creep_corrections) == 8
    for o in m.creep_corrections:
        d = m.mbs.GetObjectParameter(o, "damping")
        assert d[0] + m._hertz["c_creep"] == pytest.approx(f11 / V1, rel=1e-12)
    a_ref = runs["built at V1"].channels["a_centre"]

    def rel(name):
        return np.sqrt(np.mean((runs[name].channels["a_centre"] - a_ref) ** 2)
                       / np.mean(a_ref ** 2))
    # the same linear damper, split in two: only the solver tolerance and the
    # second-order geometry of the creep element (kept exact) differ
    assert rel("corrected") < 1e-3
    # the correction is what makes it so: without it the wheelset surge sees
    # the creep of 150 km/h
    assert rel("creep at V0") > 30 * rel("corrected")


def test_ramp_reads_the_rail_at_the_travelled_distance():
    """On a ramp v0 -> v1 over T the rear axle meets at time t the rail level
    the front axle met at t', where s(t') = s(t) - (X_1 - X_4), with
    s(t) = v0 t + (v1 - v0) t^2 / (2 T) in closed form."""
    from saps.detailed.rail import Rail
    from saps.detailed.solve import run_track
    from saps.detailed.vehicle import build_detailed
    T = 4.0
    ramp = SpeedProfile.ramp(V0, 350 / 3.6, T)
    m = build_detailed(P, speed=V0, varying_speed=True)
    X = m.axle_positions
    prof = run_track("vehicle", ramp, X, T, settle=0.0, track=P.track)
    rail = Rail.from_profile(prof, ramp, X, t_end=T, h=1e-4, ramp=0.0)
    a = (350 / 3.6 - V0) / T

    def s(t):
        return V0 * t + 0.5 * a * t * t

    for t in (1.0, 2.0, 3.5):
        d = s(t) - (X[0] - X[3])
        t_front = (-V0 + math.sqrt(V0 ** 2 + 2 * a * d)) / a
        z_rear, _ = rail.at(t, 3)
        z_front, _ = rail.at(t_front, 0)
        assert z_rear == pytest.approx(z_front, abs=1e-3 * np.abs(rail.z).max())


def test_scheduled_controller_ramp_on_the_detailed_plant():
    """A short ramp with Q2-scheduled: the speed channel is the ramp, the
    controller's running speed ends at v1, and the comfort windows exist."""
    from saps.schedule import ramp_windows
    case = Case(model="detailed", controller="Q2-scheduled", speed_kmh=150.0,
                speed_profile="150:250:10", duration=10.0)
    r, design = simulate_case(case, P)
    v = r.channels["speed"]
    assert v[0] == pytest.approx(V0, rel=1e-6) and v[-1] == pytest.approx(V1, rel=2e-3)
    w = ramp_windows(r)
    assert len(w["speed_kmh"]) == 2 and w["speed_kmh"][0] < w["speed_kmh"][1]
    assert all(np.isfinite(w["centre"]))


def test_the_linearised_plant_refuses_a_speed_profile():
    with pytest.raises(SapsInputError, match="speed_profile.*not available on the "
                                             "detailed-linear plant"):
        Case(model="detailed-linear", speed_profile="150:350:60").check()
