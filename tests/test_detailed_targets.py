"""Issue 4 "Targets": the coupled car-body bending modes of the detailed model
of the DEFAULT vehicle (models/hs_trailer.toml) against the paper's FMBS
(§3.1.1: 8.0, 8.8, 10.9, 11.8 Hz).

Only the modes that the tuned vehicle file actually reaches are checked
(see docs/detailed_modes.md):

* 10.9 Hz, car-body bending + bogie pitch: reached (10.90 Hz);
* 11.8 Hz, car-body bending + bogie pitch, the other phase: reached (11.85 Hz),
  bogie pitch share small (about 0.07).

NOT reached, hence NOT tested: 8.0 Hz (bending + bogie bounce: the bogie
bounce mode is 6.7 Hz, zeta 0.31, with no bending share) and 8.8 Hz (the
bogie pitch + longitudinal mode is at 9.37 Hz with a bending share of 0.04).
The reference values are the paper's, not this code's.
"""

import numpy as np
import pytest

exu = pytest.importorskip("exudyn")

from saps.params import load_vehicle  # noqa: E402
from saps.detailed.vehicle import build_detailed  # noqa: E402
from saps.detailed.linear import (carbody_mode_labels, harmonic_response,  # noqa: E402
                                  linearize, modes_of_linear)

TOL = 0.03          # +-3 % of the paper's frequency


@pytest.fixture(scope="module")
def linear_model():
    p = load_vehicle()
    model = build_detailed(p, speed=230 / 3.6)
    lin = linearize(model)
    modes = modes_of_linear(lin, fmax=20.0, mode_labels=carbody_mode_labels(model))
    return model, lin, modes


def _coupled(modes, f_paper, partner, min_bending, min_partner):
    """The modes within +-3 % of f_paper with the bending and partner shares."""
    return [m for m in modes
            if abs(m.frequency_hz / f_paper - 1) <= TOL and m.damping_ratio < 0.5
            and m.participation["carbody_bending"] >= min_bending
            and m.participation[partner] >= min_partner]


def _pitch_phase(model, mode):
    """Phase [deg] of the front bogie pitch relative to the first car-body mode."""
    i_q = model.coords.index("carbody.q1")
    i_t = model.coords.index("bogie1.ry")
    return float(np.degrees(np.angle(mode.shape[i_t] / mode.shape[i_q])))


def test_10_9_hz_bending_with_bogie_pitch(linear_model):
    model, _, modes = linear_model
    found = _coupled(modes, 10.9, "bogie_pitch", min_bending=0.15, min_partner=0.15)
    assert len(found) == 1, [(m.frequency_hz, m.participation) for m in modes
                             if 9.5 < m.frequency_hz < 12.5]
    m = found[0]
    assert "bending" in m.label and "bogie pitch" in m.label
    # the two bogies pitch mirror-symmetrically (they follow the antisymmetric bending slope)
    i1, i2 = model.coords.index("bogie1.ry"), model.coords.index("bogie2.ry")
    assert np.real(m.shape[i1] * np.conj(m.shape[i2])) < 0


def test_11_8_hz_bending_with_bogie_pitch(linear_model):
    model, _, modes = linear_model
    found = _coupled(modes, 11.8, "bogie_pitch", min_bending=0.30, min_partner=0.04)
    assert len(found) == 1, [(m.frequency_hz, m.participation) for m in modes
                             if 10.5 < m.frequency_hz < 13.0]
    m = found[0]
    assert "vertical bending 1" in m.label
    # the 10.9 Hz and 11.8 Hz modes carry the bogie pitch with a different phase
    # with respect to the bending (paper: "opposite direction")
    low = _coupled(modes, 10.9, "bogie_pitch", 0.15, 0.15)[0]
    assert abs(_pitch_phase(model, m) - _pitch_phase(model, low)) > 30.0


def test_no_spurious_bending_modes_between_the_pair(linear_model):
    """Exactly two bending-coupled modes (share >= 0.15) within 10.5-12.5 Hz."""
    _, _, modes = linear_model
    n = [m for m in modes if 10.5 < m.frequency_hz < 12.5 and m.damping_ratio < 0.5
         and m.participation["carbody_bending"] >= 0.15]
    assert len(n) == 2


def test_centre_response_peak_in_the_coupled_band(linear_model):
    """5.45 m slab wavelength: the centre response peaks within the speed band of
    the 10.9-11.8 Hz pair (214-232 km/h). NOTE: the paper's peak is at 230 km/h;
    the detailed model gives 222 km/h (see docs/detailed_modes.md), so this only
    guards the band, not the paper's speed."""
    model, lin, _ = linear_model
    speeds = np.arange(150.0, 352.0, 2.0)
    r = harmonic_response(model, speeds / 3.6, lin=lin)
    v_peak = speeds[np.argmax(r[:, 1])]
    assert 214.0 <= v_peak <= 232.0
