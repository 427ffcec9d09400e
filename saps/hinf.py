r"""H-infinity control of the semi-active primary suspension (paper §6 proposal).

Synthesis by python-control's wrapper of SLICOT SB10AD (``slycot``) on the
7-DOF-Coupling model, with the uncertainty of a vehicle in service stated
explicitly.  The generalised plant ``P`` (all blocks continuous)::

     w_T (4) ─────────────────────┐                      ┌──► z_T = W_T(s) u            (4)
                                   ▼                      │
     u (4) ──┬──────────────► (+) ─► 1/(T0 s + 1) ── u_a ─┤  lag uncertainty, input-multiplicative
             │   reference          actuator lag (Eq. 3)  ▼
             │                                 ┌──────────────────────┐
     w_t (8) ┼── S_w ──────── W (track) ──────►│ 7-DOF-Coupling plant │── Yt (Eq. 18) ─► Wp(s) ─► z_p = k Wp Q^½ Yt (7)
             │                                 │ X' = A X + B u_a + G W│
             │                                 └──────────────────────┘── Ys - Ds u_a ──(+)──► y (7, to K)
     w_n (7) ┼── sigma sqrt(h) ─────────────────────────────────────────────────────────┤
     w_m (7) ┼── W_m(s) (model error above f_r) ────────────────────────────────────────┘
             └─────────────────────────────────────────────────────────────► z_u = k R^½ W_u(s) u (4)

* Plant: :func:`saps.reduced.build_reduced` with SAPS fitted, at the
  centre of the mass range (half the payload) and the vehicle file's yaw
  equivalents; ``u`` the 4 wheelset reference forces.
* Performance ``z_p``: the outputs of Eq. 18 with the paper's Q2 weights
  (Eq. 19/20, ``Q^½``) through a peaking filter
  ``Wp(s) = (s² + 2 ζ_n ω0 s + ω0²) / (s² + 2 ζ_d ω0 s + ω0²)``,
  ``ω0 = 2π sqrt(8·16) Hz`` (11.3 Hz), ``ζ_d = (16 - 8)/(2·11.3)`` (its
  -3 dB band is 8-16 Hz), peak ``ζ_n/ζ_d`` (default 10, unit gain far from
  the band): the emphasis on 8-16 Hz.  ``z_u = k R^½ W_u(s) u`` with R of
  Eq. 19 and the effort weight

  .. math::

     W_u(s) = \frac{s + w_a}{s + w_a/g_0}\;
              g_r \frac{s^2 + \sqrt2\,ω_r s + ω_r^2}{s^2 + \sqrt2\,ω_h s + ω_h^2},
     \qquad ω_h = ω_r \sqrt{g_r},

  ``w_a = 2π 0.5 Hz``, ``g_0 = 100``: a semi-active damper gives no static
  force, so quasi-static demands are weighted 100 times more.  The second
  factor is the high-frequency roll-off ``W_r`` (:func:`rolloff_weight`),
  ``|W_r(jω)| = sqrt((1 + (ω/ω_r)⁴) / (1 + (ω/ω_h)⁴))``: 1 below the corner
  ``f_r = ω_r/2π`` (default 16 Hz), rising as ω² above it to ``g_r``
  (default 100; ``g_r = 1``: no roll-off).  Above 16 Hz the 7-DOF-Coupling
  design model is wrong (the detailed plant's second car-body bending at
  18 Hz, converter and wheelset modes, none of which it has; its highest
  mode is 11.9 Hz) and the semi-active damper can only clip, so effort there
  is made expensive.
* Model error above the corner: ``y += W_m(s) w_m`` with the Butterworth
  high-pass ``W_m(s) = e s²/(s² + √2 ω_r s + ω_r²)``
  (:func:`model_error_weight`, ``|W_m| = e (ω/ω_r)²/sqrt(1 + (ω/ω_r)⁴)``,
  ``e`` = ``model_error``, 0.1 m/s² in the tuned preset; for scale, the
  design model's own bogie accelerations carry 0.36 m/s² RMS in 16-40 Hz at
  230 km/h, passive):
  the accelerometers are told to carry, above ``f_r``, content the design
  model does not explain.  The
  channel ``w_m -> z_u`` is ``k R^½ W_u K S W_m``: the controller's gain
  from the sensors to the forces is what pays for it, so it falls off above
  ``f_r`` (tested: its largest gain at 25-60 Hz is below the 11.3 Hz one;
  without the two weights it grows with frequency, to 2.2 x at 40 Hz).  The
  effort roll-off alone does not do it: on the design model little force
  above 16 Hz comes out of the loop, whatever the controller's gain there,
  so the synthesis has nothing to trade (measured, docs/control.md).
* The performance gain ``k`` is given (the tuned
  presets), or by default ``gain_margin`` (0.3) x the largest ``k`` for which
  a controller with ``||T_zw||∞ < 1`` exists.
* Disturbances: track ``W = S_w w_t`` with ``S_w`` from the Kalman noise
  model (:class:`saps.control.NoiseModel`, at the design speed) and sensor
  noise ``sigma sqrt(h)`` per accelerometer, as in the LQG's Kalman filter.
  The measurement ``y = Ys - Ds u_a`` has no feedthrough from ``u``: the
  controller is given the applied forces and removes what the bogie
  accelerometers feel of them (as the Kalman filter does).

The uncertainty, explicitly:

* **damper lag** T_r in ``[5, 30]`` ms about the vehicle file's T0:
  ``u_a = (1 + W_T Δ) u / (T0 s + 1)``, ``|Δ| <= 1``, with
  ``W_T(s) = c s / (τ s + 1)`` covering ``max_T |(T0 s + 1)/(T s + 1) - 1|``
  at every frequency (:func:`lag_weight`).  Inside the synthesis: when the
  closed loop reaches ``||T_zw||∞ < 1`` (the default design), the small-gain
  theorem guarantees stability for every such lag (and any other
  input-multiplicative error below ``|W_T|``); a design with a larger
  performance gain (gamma > 1) keeps the channel as a weight, and its
  robust stability rests on the checks below.
* **car-body mass** from tare to full payload (EN 15663, the vehicle file's
  ``[payload]``, +19.6 %), with the pitch inertia, the first bending
  frequency falling as ``1/sqrt(m)`` at fixed EI and its damping ratio kept
  (:func:`saps.uncertainty.payload`);
* **yaw-damper equivalents** K_ed, C_ed each ``±50 %`` per bogie.

The mass and yaw uncertainties are written as an exact linear fractional
transformation about the design point (:func:`parametric_lft`: real
``δ ∈ [-1, 1]`` per channel; at ``δ = ±1`` it reproduces the tare/full and
±50 % vehicles exactly, tested).  They are *not* small-gain channels of the
synthesis by default: as complex full-block uncertainty they are far more
conservative than the real variation of passive elements, and no
controller reaches ``||T_zw||∞ < 1`` with them even without performance
weight (measured: :func:`minimum_gamma` = 5.05; ``parametric_weight`` puts
them in, scaled).  They are verified instead: the discrete loop (controller rate, Eq. 3 lag)
is checked at every corner and midpoint of the box, tare/half/full x yaw
K_ed, C_ed x {0.5, 1, 1.5} x T_r {5, 10, 20, 30} ms, and an unstable case
refuses the design (:meth:`HinfDesign.check`).

The synthesised controller (order = that of ``P``, 62) is reduced by
balanced truncation to the smallest order whose ``||T_zw||∞`` on ``P`` is
within 5 % of the full controller's and which passes the checks; it is
discretised by Tustin's rule at the controller period and runs in
:class:`saps.linear_controller.LinearSAPSController`: reference forces ->
Eq. 2 clipping -> Eq. 3 lag, like the LQG.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sl

from .control import PAPER_PRESETS, R_WEIGHT, ControllerDesignError, NoiseModel, q_matrix
from .errors import SapsInputError
from .linear_controller import (DiscreteController, LinearDesign, check_closed_loop,
                                lag_margin, lag_margin_entry)
from .params import VehicleParams
from .reduced import COORDS, _elements, build_reduced
from .uncertainty import LAG_RANGE as RUN_LAG_RANGE

#: built-in hinf: every parameter at its default (design_hinf)
HINF_DEFAULT: dict = {}
U_SCALE = 1e3                 # the synthesis works in kN (numerical scaling)
BAND_HZ = (8.0, 16.0)
LAG_RANGE = (0.005, 0.030)    # s, T_r of the semi-active dampers in service
PAYLOAD_RANGE = (0.0, 1.0)    # share of the [payload] section
YAW_UNCERTAINTY = 0.5         # +-50 % on K_ed and C_ed
MASS_COORDS = (0, 1, 6)       # Zc, thc, q: where the payload adds mass
ROLLOFF_HZ = 16.0             # effort roll-off corner: top of the band, limit of the design model
ROLLOFF_GAIN = 100.0          # its high-frequency gain (40 dB)
MODEL_ERROR = 0.1             # m/s2, design-model error seen by the accelerometers above it
#: the lag-margin search of the checks reaches the largest T_r a run accepts
LAG_SEARCH_S = RUN_LAG_RANGE[1]


@dataclass(frozen=True)
class PlantVariant:
    """A design model with changed parameters (state-space part the loop check uses)."""

    kind: str
    A: np.ndarray
    B: np.ndarray
    Cs: np.ndarray
    Ds: np.ndarray
    label: str = ""


@dataclass(frozen=True)
class ParametricLFT:
    """``X' = A X + B u + G W + B_d w_d``, ``z_d = C_d X + D_du u + D_dw W + D_dd w_d``,
    ``Ys = Cs X + Ds u + Hs W + H_d w_d``, ``Yt = Ct X + Dt u + E_d w_d``; the
    real uncertainty closes ``w_d = diag(δ) z_d``, ``δ ∈ [-1, 1]``.
    Channels: per bogie yaw K_ed and C_ed, then Zc, thc, q mass, then the
    bending damping (the mass channels' δ: :func:`parametric_lft`)."""

    model: object
    Bd: np.ndarray
    Cd: np.ndarray
    Ddu: np.ndarray
    Ddw: np.ndarray
    Ddd: np.ndarray
    Hd: np.ndarray
    Ed: np.ndarray
    names: tuple

    def variant(self, delta, label: str = "") -> PlantVariant:
        """The plant with ``w_d = diag(delta) z_d`` closed (exact)."""
        d = np.diag(np.asarray(delta, float))
        L = np.linalg.solve(np.eye(len(self.names)) - d @ self.Ddd, d)
        m = self.model
        return PlantVariant(m.kind, m.A + self.Bd @ L @ self.Cd, m.B + self.Bd @ L @ self.Ddu,
                            m.Cs + self.Hd @ L @ self.Cd, m.Ds + self.Hd @ L @ self.Ddu, label)


def parametric_lft(params: VehicleParams, design_model: str = "coupling",
                   payload_range=PAYLOAD_RANGE, yaw_uncertainty: float = YAW_UNCERTAINTY):
    r"""The mass and yaw-damper uncertainty as an exact LFT about the centre of the box.

    Second-order form ``M x'' + C x' + K x = f``: a yaw equivalent scaled by
    ``1 + s δ`` adds ``δ s k r r'`` (r its elongation row, :mod:`saps.reduced`)
    and is written ``z = sqrt(s k) r'x``, ``f_d = -sqrt(s k) r w``; the mass
    ``M = M0 + δ ΔM`` (``ΔM`` half the payload's range on Zc, thc, q, EI
    fixed) is ``z = sqrt(ΔM) x''``, ``f_d = -sqrt(ΔM) w``.  The bending
    damping coefficient ``c = 2 ζ ω1 m`` follows the mass as in the vehicles
    :func:`saps.uncertainty.payload` builds (the damping ratio ζ kept,
    ``ω1 ∝ 1/sqrt(m)``, so ``c ∝ sqrt(m)``): with the same δ,

    .. math:: c(δ) = c_0 + \frac{e\,δ}{1 - D δ},\qquad
              e = \frac{2 a b}{a + b},\; D = \frac{a - b}{a + b},

    ``a = c_full - c_0``, ``b = c_0 - c_tare``: the linear fractional function
    through the tare, centre and full values (exact there; between them within
    6e-6 of ``c ∝ sqrt(m)`` for the default +19.6 %), written
    ``z = sqrt(e) q' + D w``, ``f_d = -sqrt(e) w`` on q.  So δ = -1, 0, 1 of the
    mass channels is the tare, centre and full vehicle itself.  Sensors and
    Eq. 18 outputs are linear in the state derivative (``Ys = Ss X'``,
    ``Ss = Cs A^-1``; checked), so their feedthrough from ``w`` is ``Ss B_d``.

    Returns
    -------
    ParametricLFT, VehicleParams
        The LFT and the vehicle at the centre (half the payload range).
    """
    from .uncertainty import payload
    lo, hi = payload_range
    if not (0 <= lo <= hi <= 1):
        raise SapsInputError("payload range must satisfy 0 <= low <= high <= 1",
                             key="payload_range", value=payload_range)
    if not (0 <= yaw_uncertainty < 1):
        raise SapsInputError("yaw-damper uncertainty must be in [0, 1)", key="yaw_uncertainty",
                             value=yaw_uncertainty, allowed="0 <= u < 1 (0.5 = +-50 %)")
    centre = payload(params, 0.5 * (lo + hi)) if hi > 0 else params
    m = build_reduced(centre, design_model, semi_active=True)
    pos, vel = np.arange(0, 14, 2), np.arange(1, 14, 2)
    cols, zrows, names = [], [], []
    for name, r, _, k, c in _elements(centre, design_model, True):
        if not name.startswith("yaw_damper") or yaw_uncertainty == 0:
            continue
        for what, coef, idx in (("K_ed", k, pos), ("C_ed", c, vel)):
            g = np.sqrt(yaw_uncertainty * coef)
            cols.append(-g * r)
            z = np.zeros(14)
            z[idx] = g * r
            zrows.append(z)
            names.append(f"{name}.{what}")
    mass_rows, damping_rows = [], []
    if hi > lo:
        pl = params.payload
        half = 0.5 * (hi - lo)
        for j, dm in zip(MASS_COORDS, (half * pl.mass, half * pl.pitch_inertia, half * pl.mass)):
            e = np.zeros(7)
            e[j] = -np.sqrt(dm)
            cols.append(e)
            mass_rows.append((len(names), j, np.sqrt(dm)))
            zrows.append(None)
            names.append(f"mass.{COORDS[j]}")
        # the bending damping coefficient 2 zeta w1 m of the vehicles the payload knob
        # builds (zeta kept, w1 ~ 1/sqrt(m)): c(delta) = c_mid + e delta/(1 - D delta)
        # through the tare, centre and full values
        c_lo, c_mid, c_hi = (build_reduced(payload(params, F), design_model, semi_active=True)
                             .C[6, 6] for F in (lo, 0.5 * (lo + hi), hi))
        a, b = c_hi - c_mid, c_mid - c_lo
        if a > 0 and b > 0:
            g = np.sqrt(2 * a * b / (a + b))
            e = np.zeros(7)
            e[6] = -g
            cols.append(e)
            z = np.zeros(14)
            z[vel[6]] = g
            zrows.append(z)
            damping_rows.append((len(names), (a - b) / (a + b)))
            names.append("bending_damping.q")
    nd = len(names)
    Bd = np.zeros((14, nd))
    if nd:
        Bd[vel] = np.linalg.solve(m.M, np.array(cols).T)
    Cd, Ddu, Ddw, Ddd = np.zeros((nd, 14)), np.zeros((nd, 4)), np.zeros((nd, 8)), np.zeros((nd, nd))
    for i, z in enumerate(zrows):
        if z is not None:
            Cd[i] = z
    for i, j, g in mass_rows:                   # z = sqrt(dM) x''_j: a state-derivative row
        v = vel[j]
        Cd[i], Ddu[i], Ddw[i], Ddd[i] = g * m.A[v], g * m.B[v], g * m.G[v], g * Bd[v]
    for i, D in damping_rows:                   # the rational part of c(delta)
        Ddd[i, i] = D
    Ainv = np.linalg.inv(m.A)
    Ss, St = m.Cs @ Ainv, m.Ct @ Ainv
    scale = lambda a: max(1.0, np.abs(a).max())
    for S, D, H, what in ((Ss, m.Ds, m.Hs, "sensors"), (St, m.Dt, np.zeros_like(m.Hs), "Eq. 18 outputs")):
        if np.abs(S @ m.B - D).max() > 1e-8 * scale(D) + 1e-12 or \
                np.abs(S @ m.G - H).max() > 1e-8 * scale(H) + 1e-12:
            raise ControllerDesignError(f"the {what} are not linear in the state derivative; "
                                        "the uncertainty LFT does not apply")
    return ParametricLFT(m, Bd, Cd, Ddu, Ddw, Ddd, Ss @ Bd, St @ Bd, tuple(names)), centre


def lag_weight(nominal: float, lag_range=LAG_RANGE, n_freq: int = 400):
    """``W_T(s) = c s / (τ s + 1)`` covering the relative error of every lag in
    ``lag_range`` against ``nominal``: ``|W_T(jω)| >= |(T0 jω + 1)/(T jω + 1) - 1|``.

    ``c = max |T0 - T|`` (low frequencies), ``c/τ`` the high-frequency limit
    ``max |T0 - T| / T``; then ``c`` and ``τ`` are scaled so the cover holds
    on a frequency grid 0.01-1000 Hz.  Returns ``(c, τ)``.
    """
    lo, hi = lag_range
    if not (0 < lo <= nominal <= hi):
        raise SapsInputError("the lag range must contain the nominal T_r and be > 0",
                             key="lag_range", value=(lo, hi), allowed=f"0 < low <= {nominal:g} <= high")
    Ts = np.array([lo, hi])
    c = float(np.abs(nominal - Ts).max())
    hf = float((np.abs(nominal - Ts) / Ts).max())
    if c == 0:
        return 0.0, 1.0
    tau = c / hf
    w = 2 * np.pi * np.logspace(-2, 3, n_freq)
    T = np.linspace(lo, hi, 60)[:, None]
    err = np.abs((nominal - T) * 1j * w / (T * 1j * w + 1)).max(axis=0)
    cover = np.abs(c * 1j * w / (tau * 1j * w + 1))
    return c * max(1.0, float((err / cover).max()) * 1.01), tau


def rolloff_weight(corner_hz: float, gain: float):
    """The high-frequency factor of the effort weight (module docstring),
    ``W_r(s) = g (s² + √2 ω_r s + ω_r²)/(s² + √2 ω_h s + ω_h²)``, ``ω_h = ω_r √g``:
    ``|W_r(jω)| = sqrt((1 + (ω/ω_r)⁴)/(1 + (ω/ω_h)⁴))`` (two Butterworth
    polynomials), 1 at DC and ``g`` at high frequency.  Returns the state space
    ``(A, b, c, d)`` of one channel (controllable canonical form)."""
    wr = 2 * np.pi * corner_hz
    wh = wr * np.sqrt(gain)
    A = np.array([[0.0, 1.0], [-wh**2, -np.sqrt(2) * wh]])
    c = gain * np.array([wr**2 - wh**2, np.sqrt(2) * (wr - wh)])
    return A, np.array([0.0, 1.0]), c, float(gain)


def model_error_weight(corner_hz: float, level: float):
    """The model error above the corner as the accelerometers see it (module
    docstring): ``W_m(s) = e s²/(s² + √2 ω_r s + ω_r²)``, a second-order
    Butterworth high-pass, ``|W_m(jω)| = e (ω/ω_r)² / sqrt(1 + (ω/ω_r)⁴)``:
    ``e`` [m/s²] far above ``f_r``, ``e/√2`` at it, falling as ω² below.
    Returns ``(A, b, c, d)`` of one channel."""
    wr = 2 * np.pi * corner_hz
    A = np.array([[0.0, 1.0], [-wr**2, -np.sqrt(2) * wr]])
    return A, np.array([0.0, 1.0]), -level * np.array([wr**2, np.sqrt(2) * wr]), float(level)


def _check_rolloff(corner_hz, gain, h, model_error=0.0):
    """Valid roll-off: corner > 0 Hz, gain >= 1, and the weight's upper corner
    ``f_r √g`` below the controller's Nyquist frequency (a weight acting where
    the sampled controller cannot has no meaning); model error >= 0."""
    if not (np.isfinite(model_error) and model_error >= 0):
        raise SapsInputError("the model-error level must be >= 0 m/s2 (0 = none)",
                             key="model_error", value=model_error, allowed=">= 0 m/s2, e.g. 0.1")
    nyquist = 0.5 / h
    if not (np.isfinite(corner_hz) and corner_hz > 0):
        raise SapsInputError("the effort roll-off corner must be a frequency > 0 Hz",
                             key="rolloff_hz", value=corner_hz, allowed="> 0 Hz, e.g. 16")
    if not (np.isfinite(gain) and gain >= 1):
        raise SapsInputError("the effort roll-off gain must be >= 1 (1 = no roll-off)",
                             key="rolloff_gain", value=gain, allowed=">= 1, e.g. 100")
    top = corner_hz * np.sqrt(gain)
    if top >= nyquist:               # the rate is what a user of a preset can change
        raise SapsInputError(
            "the controller rate is too low for the effort roll-off: it reaches its "
            f"high-frequency gain at rolloff_hz x sqrt(rolloff_gain) = {corner_hz:g} Hz x "
            f"sqrt({gain:g}) = {top:g} Hz, which must lie below the controller's Nyquist "
            f"frequency ({nyquist:g} Hz)", key="controller_rate", value=float(f"{1 / h:.6g}"),
            allowed=f"> {2 * top:g} Hz for this roll-off (or rolloff_hz x sqrt(rolloff_gain) "
                    f"< {nyquist:g} Hz)")


def _peaking_filter(peak_gain: float, band_hz):
    lo, hi = band_hz
    if not (0 < lo < hi) or not (peak_gain >= 1):
        raise ControllerDesignError("performance weight needs 0 < band low < band high and "
                                    "peak >= 1", key="band_hz, peak_gain", value=(band_hz, peak_gain))
    f0 = np.sqrt(lo * hi)
    w0 = 2 * np.pi * f0
    zd = (hi - lo) / (2 * f0)
    zn = peak_gain * zd
    Ap = np.array([[0.0, 1.0], [-w0**2, -2 * zd * w0]])
    return Ap, np.array([0.0, 1.0]), np.array([0.0, 2 * (zn - zd) * w0]), 1.0


@dataclass
class GeneralisedPlant:
    """``P`` of the module docstring: ``[z; y] = P [w; u]`` with the channel layout."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    n_w: int
    n_z: int
    n_y: int = 7
    n_u: int = 4
    channels: dict = field(default_factory=dict)

    def closed_loop(self, Ak, Bk, Ck, Dk):
        """``T_zw`` with the controller ``u = K y`` (continuous, D22 = 0)."""
        nw, nz = self.n_w, self.n_z
        A, B1, B2 = self.A, self.B[:, :nw], self.B[:, nw:]
        C1, C2 = self.C[:nz], self.C[nz:]
        D11, D12, D21 = self.D[:nz, :nw], self.D[:nz, nw:], self.D[nz:, :nw]
        Acl = np.block([[A + B2 @ Dk @ C2, B2 @ Ck], [Bk @ C2, Ak]])
        Bcl = np.vstack([B1 + B2 @ Dk @ D21, Bk @ D21])
        Ccl = np.hstack([C1 + D12 @ Dk @ C2, D12 @ Ck])
        return Acl, Bcl, Ccl, D11 + D12 @ Dk @ D21


def generalised_plant(params: VehicleParams, *, performance_gain: float,
                      design_model: str = "coupling", speed: float = 230 / 3.6,
                      noise: NoiseModel = NoiseModel(), h: float = 1e-3,
                      weights: dict | None = None, peak_gain: float = 10.0,
                      band_hz=BAND_HZ, lag_range=LAG_RANGE, payload_range=PAYLOAD_RANGE,
                      yaw_uncertainty: float = YAW_UNCERTAINTY, parametric_weight: float = 0.0,
                      effort_corner_hz: float = 0.5, effort_dc_gain: float = 100.0,
                      rolloff_hz: float = ROLLOFF_HZ, rolloff_gain: float = ROLLOFF_GAIN,
                      model_error: float = 0.0):
    """Build ``P`` (module docstring); returns ``(P, lft, centre vehicle)``.

    ``parametric_weight`` > 0 adds the mass and yaw channels of the LFT to
    the synthesis as small-gain channels scaled by it (1 = the full ranges).
    """
    if not (performance_gain > 0) or not np.isfinite(performance_gain):
        raise SapsInputError("performance gain must be > 0", key="performance_gain",
                             value=performance_gain)
    _check_rolloff(rolloff_hz, rolloff_gain, h, model_error)
    lft, centre = parametric_lft(params, design_model, payload_range, yaw_uncertainty)
    m = lft.model
    T0 = params.semi_active_damper.time_constant
    cT, tau = lag_weight(T0, lag_range)
    Ap, bp, cp, dp = _peaking_filter(peak_gain, band_hz)
    Qh = np.sqrt(q_matrix(PAPER_PRESETS["Q2"] if weights is None else weights))
    qv, qz = noise.track_intensities(speed)
    Sw = np.sqrt(noise.process_scale) * np.diag([np.sqrt(qv)] * 4 + [np.sqrt(qz)] * 4)
    ns = noise.sensor_sigma * np.sqrt(h)
    kp, us = performance_gain, U_SCALE
    npar = len(lft.names) if parametric_weight > 0 else 0
    wp = parametric_weight
    # states [X 14, u_a 4 (kN), x_T 4, x_u 4, x_p 14, x_r 8, x_m 14]
    # inputs [w_d, w_T 4, w_t 8, w_n 7, w_m 7 | u 4 (kN)]
    ix, ia, iT, iU, ip, ir, im = 0, 14, 18, 22, 26, 40, 48
    nx = im + 2 * 7
    wa, wb = 2 * np.pi * effort_corner_hz, 2 * np.pi * effort_corner_hz / effort_dc_gain
    iD, iL, it, iN, iM = 0, npar, npar + 4, npar + 12, npar + 19
    nw = npar + 26
    iu = nw
    # outputs [z_d, z_T 4, z_p 7, z_u 4 | y 7]
    jD, jT, jP, jU = 0, npar, npar + 4, npar + 11
    nz = npar + 15
    A = np.zeros((nx, nx))
    B = np.zeros((nx, nw + 4))
    C = np.zeros((nz + 7, nx))
    D = np.zeros((nz + 7, nw + 4))
    A[:14, :14] = m.A
    A[:14, ia:ia + 4] = m.B * us
    B[:14, it:it + 8] = m.G @ Sw
    B[:14, iD:iD + npar] = wp * lft.Bd[:, :npar]
    A[ia:ia + 4, ia:ia + 4] = -np.eye(4) / T0
    B[ia:ia + 4, iL:iL + 4] = np.eye(4) / T0
    B[ia:ia + 4, iu:iu + 4] = np.eye(4) / T0
    A[iT:iT + 4, iT:iT + 4] = -np.eye(4) / tau
    B[iT:iT + 4, iu:iu + 4] = np.eye(4)
    # Q^1/2 Yt = Yx [X; u_a; ...] + Yw w
    Yx = np.zeros((7, nx))
    Yx[:, :14], Yx[:, ia:ia + 4] = Qh @ m.Ct, Qh @ m.Dt * us
    Yw = np.zeros((7, nw + 4))
    Yw[:, iD:iD + npar] = wp * Qh @ lft.Ed[:, :npar]
    for r in range(7):
        s = slice(ip + 2 * r, ip + 2 * r + 2)
        A[s, s] = Ap
        A[s] += np.outer(bp, Yx[r])
        B[s] += np.outer(bp, Yw[r])
        C[jP + r, s] = kp * cp
    C[jP:jP + 7] += kp * dp * Yx
    D[jP:jP + 7] += kp * dp * Yw
    if npar:
        C[jD:jD + npar, :14] = wp * lft.Cd
        C[jD:jD + npar, ia:ia + 4] = wp * lft.Ddu * us
        D[jD:jD + npar, it:it + 8] = wp * lft.Ddw @ Sw
        D[jD:jD + npar, iD:iD + npar] = wp * wp * lft.Ddd
    C[jT:jT + 4, iT:iT + 4] = -cT / tau**2 * np.eye(4)
    D[jT:jT + 4, iu:iu + 4] = cT / tau * np.eye(4)
    # z_u = k R^1/2 W_r(s) v, v = (s + wa)/(s + wb) u:  x_u' = -wb x_u + u,
    # v = u + (wa - wb) x_u;  x_r' = Ar x_r + br v,  z_u = k R^1/2 (cr x_r + dr v)
    Ar, br, cr, dr = rolloff_weight(rolloff_hz, rolloff_gain)
    ku = kp * np.sqrt(R_WEIGHT) * us
    A[iU:iU + 4, iU:iU + 4] = -wb * np.eye(4)
    B[iU:iU + 4, iu:iu + 4] = np.eye(4)
    for r in range(4):
        s = slice(ir + 2 * r, ir + 2 * r + 2)
        A[s, s] = Ar
        A[s, iU + r] = br * (wa - wb)
        B[s, iu + r] = br
        C[jU + r, s] = ku * cr
    C[jU:jU + 4, iU:iU + 4] = ku * dr * (wa - wb) * np.eye(4)
    D[jU:jU + 4, iu:iu + 4] = ku * dr * np.eye(4)
    C[nz:, :14] = m.Cs
    D[nz:, it:it + 8] = m.Hs @ Sw
    D[nz:, iD:iD + npar] = wp * lft.Hd[:, :npar]
    D[nz:, iN:iN + 7] = ns * np.eye(7)
    # y += W_m(s) w_m: the model error above f_r, seen by the accelerometers
    Am, bm, cm, dm = model_error_weight(rolloff_hz, model_error)
    for r in range(7):
        s = slice(im + 2 * r, im + 2 * r + 2)
        A[s, s] = Am
        B[s, iM + r] = bm
        C[nz + r, s] = cm
        D[nz + r, iM + r] = dm
    # diagonal state scaling (balancing): the Riccati solutions are then well conditioned
    _, (sca, _) = sl.matrix_balance(A, permute=False, separate=True)
    A, B, C = A * (1 / sca)[:, None] * sca[None, :], B / sca[:, None], C * sca[None, :]
    P = GeneralisedPlant(A, B, C, D, n_w=nw, n_z=nz, channels={
        "w": {"parametric": npar, "lag": 4, "track": 8, "sensor_noise": 7, "model_error": 7},
        "z": {"parametric": npar, "lag": 4, "performance": 7, "effort": 4},
        "lag_weight": {"c_s": cT, "tau_s": tau, "nominal_s": T0},
        "parametric_names": list(lft.names[:npar])})
    return P, lft, centre


def synthesise(P: GeneralisedPlant, gamma: float = 1.0):
    """A controller with ``||T_zw||∞ < gamma`` (SB10AD, suboptimal central
    controller), ``(Ak, Bk, Ck, Dk)`` from y to u [kN]; ``None`` if none exists."""
    from slycot import sb10ad
    try:
        out = sb10ad(P.A.shape[0], P.n_w + P.n_u, P.n_z + P.n_y, P.n_u, P.n_y, gamma,
                     P.A, P.B, P.C, P.D, job=4)
    except Exception:          # slycot raises SlycotArithmeticError / ValueError variants
        return None
    Ak, Bk, Ck, Dk = (np.asarray(x) for x in out[1:5])
    if not all(np.isfinite(x).all() for x in (Ak, Bk, Ck, Dk)):
        return None
    return Ak, Bk, Ck, Dk


def minimum_gamma(P: GeneralisedPlant, rtol: float = 0.01) -> float | None:
    """The smallest gamma at which SB10AD gives a controller that meets it,
    ``||T_zw||∞ <= gamma`` on ``P`` (the norm computed, :func:`hinf_norm`):
    a feasible gamma is bracketed by decades from 1 (SB10AD is unreliable at
    extreme gammas), then bisected in log to ``rtol``; ``None`` if none up to
    1e4.  SB10AD's feasibility flag alone is no certificate: on the built-in
    ``hinf``'s plant it accepts gamma = 0.5 with a controller whose
    ``||T_zw||∞`` is 2.96 (and refuses 0.53-0.6; measured), so every probe is
    checked and the result is a gamma a controller achieves: an upper bound
    of the optimum.
    Each probe is one SB10AD call (~0.6-3 s on the 62-state plant)."""
    def feasible(g):
        K = synthesise(P, g)
        return K is not None and hinf_norm(*P.closed_loop(*K)) <= g * (1 + 1e-6)

    if feasible(1.0):                  # a (infeasible) < b (feasible), in decades
        a, b = None, 0.0
        for e in (-1.0, -2.0, -3.0):
            if not feasible(10**e):
                a = e
                break
            b = e
        a = b - 1.0 if a is None else a
    else:
        a, b = 0.0, None
        for e in (1.0, 2.0, 3.0, 4.0):
            if feasible(10**e):
                b = e
                break
            a = e
        if b is None:
            return None
    while b - a > np.log10(1 + rtol):
        mid = 0.5 * (a + b)
        a, b = (a, mid) if feasible(10**mid) else (mid, b)
    return float(10**b)


def _near_optimal(P: GeneralisedPlant, margins=(1.05, 1.1, 1.2, 1.5, 2.0), rtol: float = 0.01):
    """``(K, synthesis gamma, gamma_min)`` of :func:`synthesise_near_optimal`, or ``None``."""
    gamma = minimum_gamma(P, rtol)
    if gamma is None:
        return None
    # near the optimum SB10AD's feasibility flag is erratic (it also accepts gammas
    # whose controller misses the bound): take the smallest candidate that checks out
    candidates = sorted({m * gamma for m in margins} | {g for g in (1.0, 1.5, 2, 3, 5, 10, 30, 100)
                                                         if g > gamma})
    for g in candidates:
        K = synthesise(P, g)
        if K is not None and hinf_norm(*P.closed_loop(*K)) <= g * (1 + 1e-6):
            return K, float(g), gamma
    return None


def synthesise_near_optimal(P: GeneralisedPlant, margins=(1.05, 1.1, 1.2, 1.5, 2.0),
                            rtol: float = 0.01):
    """A controller near the smallest feasible gamma (:func:`minimum_gamma`,
    to ``rtol``): the controller of the smallest of ``margins`` x gamma_min
    (then 1, 1.5, 2, 3, ... above it) that SB10AD gives and that really
    yields a stable closed loop with ``||T_zw||∞ <=`` that gamma.  Returns
    ``(K, gamma_min)`` (the controller is synthesised at a gamma above
    gamma_min) or ``None``."""
    found = _near_optimal(P, margins, rtol)
    return None if found is None else (found[0], found[2])


def hinf_norm(A, B, C, D) -> float:
    """H-infinity norm of a continuous stable system (inf if unstable)."""
    import control
    if np.linalg.eigvals(A).real.max() >= 0:
        return float("inf")
    return float(control.norm(control.ss(A, B, C, D), p="inf"))


@dataclass
class HinfDesign(LinearDesign):
    """An H-infinity controller: continuous (reduced) ``K``, its checks, its discrete form."""

    name: str
    model: object                       # the nominal design model (vehicle file)
    lft: ParametricLFT = field(repr=False)
    plant: GeneralisedPlant = field(repr=False)
    K: tuple = field(repr=False)        # (Ak, Bk, Ck, Dk), y -> u [N]
    full_order: int = 0
    performance_gain: float = 0.0
    gain_limit: float = 0.0
    synthesis_gamma: float = 0.0        # the gamma SB10AD was given
    gamma_min: float | None = None      # minimum_gamma of the same P, where the design bisected it
    norm: float = 0.0
    settings: dict = field(default_factory=dict)
    params: VehicleParams = field(default=None, repr=False)
    h: float = 1e-3
    checks: dict = field(default_factory=dict)
    kind: str = "hinf"

    @property
    def order(self) -> int:
        return self.K[0].shape[0]

    def discrete(self, h: float | None = None) -> DiscreteController:
        h = self.h if h is None else h
        Ak, Bk, Ck, Dk = self.K
        return DiscreteController.from_continuous(Ak, Bk, Ck, Dk, self.model.Ds, h)

    def uncertainty_cases(self):
        """The corners and midpoints of the box: (label, plant variant, T_r)."""
        lft, s = self.lft, self.settings
        names = lft.names
        lags = sorted({*s["lag_range"], self.params.semi_active_damper.time_constant, 0.020})
        cases = []
        for dm, dk, dc in itertools.product((-1.0, 0.0, 1.0), repeat=3):
            delta = [dk if n.endswith("K_ed") else dc if n.endswith("C_ed") else dm for n in names]
            lo, hi = s["payload_range"]
            share = 0.5 * (lo + hi) + 0.5 * (hi - lo) * dm
            y = s["yaw_uncertainty"]
            label = f"payload {share:g}, K_ed x{1 + y * dk:g}, C_ed x{1 + y * dc:g}"
            cases.append((label, lft.variant(delta, label), lags))
        return cases

    def check(self, h: float | None = None) -> dict:
        """Nominal check (vehicle file, its T_r and the ideal actuator) and every
        uncertainty case with every lag; raises ControllerDesignError."""
        h = self.h if h is None else h
        ctrl = self.discrete(h)
        T0 = self.params.semi_active_damper.time_constant
        nominal = check_closed_loop(self.model, ctrl, what=f"H-infinity {self.name}",
                                    time_constants=(0.0, T0))
        worst, worst_case, n_cases = 0.0, "", 0
        for label, variant, lags in self.uncertainty_cases():
            n_cases += len(lags)
            r = check_closed_loop(variant, ctrl, what=f"H-infinity {self.name} ({label})",
                                  time_constants=lags)
            for T, rho in r.items():
                if rho > worst:
                    worst, worst_case = rho, f"{label}, T_r {1e3 * T:g} ms"
        out = {"nominal": nominal, "uncertain_max_radius": worst, "uncertain_worst": worst_case,
               "cases": n_cases, "lag_margin_s": lag_margin(self.model, ctrl, t_max=LAG_SEARCH_S),
               "lag_search_limit_s": LAG_SEARCH_S}
        self.checks[h] = out
        return out

    def summary(self) -> dict:
        """The design's numbers, each under what it is: ``synthesis_gamma`` the
        gamma SB10AD was given, ``gamma_min`` the smallest one a controller
        meets on the same generalised plant (:func:`minimum_gamma`; only where
        the design bisected it: the designs with a given performance gain), ``closed_loop_hinf_norm`` that of the
        reduced controller on ``P``; the lag margin of the nominal linear loop
        (``lag_margin_s``, unstable just above it) or, when the loop is stable
        at every T_r of the search, ``lag_margin_s_at_least`` = the search limit."""
        c = self.checks.get(self.h) or self.check()
        margin = lag_margin_entry(c["lag_margin_s"], c["lag_search_limit_s"])
        gmin = {} if self.gamma_min is None else {"gamma_min": self.gamma_min}
        return {"controller": self.name, "kind": self.kind, "design_model": self.model.kind,
                "order": self.order, "full_order": self.full_order,
                "performance_gain": self.performance_gain, "gain_limit": self.gain_limit,
                "synthesis_gamma": self.synthesis_gamma, **gmin,
                "closed_loop_hinf_norm": self.norm,
                "lag_robust_by_small_gain": bool(self.norm < 1), "settings": self.settings,
                "lag_weight": self.plant.channels["lag_weight"],
                "stability": {"nominal": {f"{1e3 * k:g} ms": v for k, v in c["nominal"].items()},
                              "uncertain_max_radius": c["uncertain_max_radius"],
                              "uncertain_worst": c["uncertain_worst"], **margin}}


def _largest_gain(build, lo=1e-6, hi=1.0, steps=14):
    """Largest performance gain (log bisection) for which ``||T_zw|| < 1`` is feasible."""
    if synthesise(build(lo)) is None:
        return None
    if synthesise(build(hi)) is not None:
        return hi
    a, b = np.log10(lo), np.log10(hi)
    for _ in range(steps):
        mid = 0.5 * (a + b)
        if synthesise(build(10**mid)) is not None:
            a = mid
        else:
            b = mid
    return 10**a


def design_hinf(params: VehicleParams, *, name: str = "hinf", design_model: str = "coupling",
                speed: float = 230 / 3.6, noise: NoiseModel = NoiseModel(),
                controller_rate: float = 1000.0, peak_gain: float = 10.0,
                band_low_hz: float = BAND_HZ[0], band_high_hz: float = BAND_HZ[1],
                lag_min_s: float = LAG_RANGE[0], lag_max_s: float = LAG_RANGE[1],
                payload_min: float = PAYLOAD_RANGE[0], payload_max: float = PAYLOAD_RANGE[1],
                yaw_uncertainty: float = YAW_UNCERTAINTY, parametric_weight: float = 0.0,
                performance_gain: float = 0.0, gain_margin: float = 0.3,
                effort_corner_hz: float = 0.5, effort_dc_gain: float = 100.0,
                rolloff_hz: float = ROLLOFF_HZ, rolloff_gain: float = ROLLOFF_GAIN,
                model_error: float = 0.0, order: int = 0) -> HinfDesign:
    """Synthesise, reduce, discretise and check the H-infinity controller.

    With ``performance_gain = 0`` (the built-in ``hinf``) the controller is
    SB10AD's central controller at gamma = 1 for ``k = gain_margin`` x the
    largest k that admits gamma < 1: the small-gain theorem then guarantees
    stability for every lag of ``W_T``; k is halved (at most three times)
    until the design also passes the checks of the parametric box.  With a
    given ``performance_gain`` (the tuned presets) it is the central
    controller near the smallest achievable gamma, which may exceed 1: robust
    stability then rests on the checks over the uncertainty box alone
    (:meth:`HinfDesign.check`).  Every design passes the checks before it is
    returned.

    Parameters (numbers, so a preset of models/controllers.toml can hold them)
    ----------
    peak_gain, band_low_hz, band_high_hz : float
        The performance weight ``Wp`` (module docstring).
    lag_min_s, lag_max_s : float
        Range of the damper lag covered by ``W_T``.
    payload_min, payload_max : float
        Payload shares of the mass range (centre = synthesis point).
    yaw_uncertainty : float
        Relative uncertainty of K_ed and C_ed (0.5 = +-50 %).
    parametric_weight : float
        > 0 puts the mass/yaw channels into the synthesis, scaled.
    performance_gain : float
        ``k``; 0 = ``gain_margin`` x the largest with gamma < 1.
    effort_corner_hz, effort_dc_gain : float
        Low-frequency effort weight ``(s + w_a)/(s + w_a/g)``: a semi-active
        damper gives no static force, so the controller is kept from
        demanding one (and from slow loops that drift).
    rolloff_hz, rolloff_gain : float
        High-frequency roll-off of the effort weight, ``W_r`` of the module
        docstring: corner ``f_r`` [Hz] and high-frequency gain ``g_r``
        (>= 1; 1 = none); ``f_r sqrt(g_r)`` must lie below the controller's
        Nyquist frequency.
    model_error : float
        ``e`` [m/s²] of the model-error weight ``W_m`` (module docstring),
        high-pass from ``rolloff_hz``; 0 = none.  The default is 0 because
        the small-gain design (``performance_gain = 0``, gamma < 1) with it
        leaves so small a performance gain that it is worse than passive on
        the reduced plant (measured: 2.20 against 2.04 centre, 230 km/h, 20 s,
        seed 2); the tuned presets hold :data:`MODEL_ERROR`.
    order : int
        Controller order after balanced truncation; 0 = the smallest whose
        ``||T_zw||∞`` is within 5 % of the full controller's and which passes
        the checks.

    Raises
    ------
    ControllerDesignError
        No controller, or none that passes the checks.
    """
    h = 1.0 / controller_rate
    settings = {"band_hz": (band_low_hz, band_high_hz), "peak_gain": peak_gain,
                "lag_range": (lag_min_s, lag_max_s), "payload_range": (payload_min, payload_max),
                "yaw_uncertainty": yaw_uncertainty, "parametric_weight": parametric_weight,
                "design_speed_kmh": speed * 3.6, "gain_margin": gain_margin,
                "effort_corner_hz": effort_corner_hz, "effort_dc_gain": effort_dc_gain,
                "rolloff_hz": rolloff_hz, "rolloff_gain": rolloff_gain, "model_error": model_error}
    if not (0 < gain_margin <= 1):
        raise SapsInputError("gain margin must be in (0, 1]", key="gain_margin", value=gain_margin)
    if order < 0 or int(order) != order:
        raise SapsInputError("controller order must be an integer >= 0", key="order", value=order)
    if not (performance_gain >= 0) or not np.isfinite(performance_gain):
        raise SapsInputError("performance gain must be >= 0 (0 = automatic)",
                             key="performance_gain", value=performance_gain)

    def build(k):
        return generalised_plant(
            params, performance_gain=k, design_model=design_model, speed=speed, noise=noise, h=h,
            peak_gain=peak_gain, band_hz=(band_low_hz, band_high_hz),
            lag_range=(lag_min_s, lag_max_s), payload_range=(payload_min, payload_max),
            yaw_uncertainty=yaw_uncertainty, parametric_weight=parametric_weight,
            effort_corner_hz=effort_corner_hz, effort_dc_gain=effort_dc_gain,
            rolloff_hz=rolloff_hz, rolloff_gain=rolloff_gain, model_error=model_error)

    _check_rolloff(rolloff_hz, rolloff_gain, h, model_error)
    limit = 0.0
    if performance_gain == 0:
        limit = _largest_gain(lambda k: build(k)[0])
        if limit is None:
            raise ControllerDesignError(
                "refused: no H-infinity controller reaches ||T_zw|| < 1 even with a negligible "
                "performance weight: the robustness channels alone cannot be met "
                f"(parametric_weight {parametric_weight:g}, lag {lag_min_s:g}-{lag_max_s:g} s)")
        # the central controller at gamma = 1 (small-gain robust to the lag); if it
        # misses a check of the parametric box, the gain is halved (at most 3 times)
        tries = [(gain_margin / 2**i * limit, 1.0) for i in range(4)]
    else:
        tries = [(performance_gain, None)]
    nominal = build_reduced(params, design_model, semi_active=True)
    error = None
    for k, gamma in tries:
        P, lft, _ = build(k)
        gamma_min = None
        if gamma is None:
            found = _near_optimal(P)
            K, gamma, gamma_min = found if found is not None else (None, None, None)
        else:
            K = synthesise(P, gamma)
        if K is None:
            error = ControllerDesignError(f"refused: SB10AD finds no stabilising H-infinity "
                                          f"controller at performance gain {k:g}")
            continue
        try:
            return _reduce_and_check(K, P, lft, nominal, order, name=name, performance_gain=k,
                                     gain_limit=limit, synthesis_gamma=gamma,
                                     gamma_min=gamma_min, settings=settings,
                                     params=params, h=h)
        except ControllerDesignError as exc:
            error = exc
    raise error


def _reduce_and_check(K, P, lft, nominal, order, **design) -> HinfDesign:
    """Balanced truncation to the smallest order within 5 % of the full
    controller's ``||T_zw||∞`` that passes the checks (or the given order)."""
    full = K[0].shape[0]
    full_norm = hinf_norm(*P.closed_loop(*K))
    orders = [int(order)] if order else list(range(6, full, 2)) + [full]
    last_error = None
    for n in orders:
        Kr = K if n >= full else _balanced_truncation(K, n)
        if Kr is None:
            continue
        norm = hinf_norm(*P.closed_loop(*Kr))
        if not norm <= 1.05 * full_norm:
            last_error = f"order {n}: ||T_zw|| = {norm:.4g} against {full_norm:.4g} at full order"
            continue
        Ak, Bk, Ck, Dk = Kr
        d = HinfDesign(model=nominal, lft=lft, plant=P, K=(Ak, Bk, U_SCALE * Ck, U_SCALE * Dk),
                       full_order=full, norm=norm, **design)
        try:
            d.check()
        except ControllerDesignError as exc:
            last_error = f"order {n}: {exc}"
            continue
        return d
    raise ControllerDesignError(f"refused: no H-infinity controller of order {orders[0]}..{full} "
                                f"passes its checks ({last_error})")


def _balanced_truncation(K, n):
    """Balanced truncation of ``K`` to order n (python-control ``balred``,
    unstable part kept); ``None`` if it fails."""
    import warnings

    import control
    try:
        with warnings.catch_warnings():
            # SLICOT warns when n exceeds the minimal order and truncates there:
            # harmless, the result is checked like any other
            warnings.simplefilter("ignore")
            r = control.balred(control.ss(*K), n, method="truncate")
    except Exception:          # slycot errors for an order it cannot reach
        return None
    return tuple(np.asarray(x) for x in (r.A, r.B, r.C, r.D))


#: what tune_hinf tunes, and where its scans are centred
TUNED_PARAMETERS = {"performance_gain": 0.01, "peak_gain": 10.0}
#: what tune_hinf holds fixed (and stores with the result): the high-frequency
#: weights are a statement about where the design model is valid, not a tuning
#: knob -- the coupling plant it is tuned on cannot reward them
HELD_PARAMETERS = {"rolloff_hz": ROLLOFF_HZ, "rolloff_gain": ROLLOFF_GAIN,
                   "model_error": MODEL_ERROR}


def tune_hinf(params: VehicleParams, settings=None, **fixed) -> dict:
    """Tune the performance gain and the 8-16 Hz peak of ``Wp`` by the paper's
    procedure (:func:`saps.tune.tune_parameters`) on the plant
    ``settings.model`` (any plant of the run registry), every other
    parameter of :func:`design_hinf` at ``fixed`` or its default.  A design
    that fails its robustness checks is an infeasible point, so the result
    is robustly stable over the stated uncertainty box.  Returns the
    ``saps tune`` result (kind ``hinf``)."""
    from .tune import TuneSettings, tune_parameters
    settings = TuneSettings(preset="Q1") if settings is None else settings
    return tune_parameters(params, settings, "hinf", TUNED_PARAMETERS,
                           fixed={**HELD_PARAMETERS, **fixed}, absent=TUNED_PARAMETERS)
