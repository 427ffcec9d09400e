r"""Modal skyhook on bogie bounce and pitch, from the 4 bogie-frame accelerometers.

The paper's conclusion (§6): car-body vibration at 8-16 Hz is reduced not
only by controlling bending but also by controlling bogie pitch or bounce,
so a simple modal skyhook on the bogies "could also be effective ... with a
reduced set of sensors".  This is that controller.  No car-body sensor is
used: only ``sensor_bogie1_front/rear``, ``sensor_bogie2_front/rear``
(indices 3..6 of the 7 accelerations, at ``x_f, x_r`` =
``sensors.bogie_positions`` from the bogie centre)::

         a_f (x_f)                 a_r (x_r)          bogie i, speeds z_t, th_t
      ====[acc]========[ CG ]========[acc]====        a = z_t'' + x th_t''
           |  u_f (axle at +Lw)        |  u_r (axle at -Lw)
         damper pair                damper pair       F_z = u_f + u_r
         (o) wheelset              (o) wheelset       M   = Lw (u_f - u_r)

1. Modal accelerations of bogie i:  ``[z'', th''] = [[1, x_f], [1, x_r]]^-1 [a_f, a_r]``.
2. Leaky integrators to velocities: ``v(s) = a(s) / (s + w_c)``, exact for
   f >> f_c, with ``w_c = 2 pi f_c``.  The corner ``f_c`` (default 1 Hz)
   is set by three needs: (i) an accelerometer offset ``b`` gives a bounded
   velocity error ``b / w_c`` (1.6 mm/s per 0.01 m/s^2 at 1 Hz) instead of
   a drift; (ii) at the controlled modes (bogie bounce ~7 Hz, bogie pitch
   and car-body bending 10-12 Hz) the phase lead of ``jw / (jw + w_c)``,
   ``atan(f_c/f)``, is 8.1° at 7 Hz and 5.0° at 11.5 Hz, the gain error
   <= 1 %; (iii) below ~1 Hz the bogie follows the rail (long-wave track,
   car-body rigid modes behind the secondary suspension), where a sky damper
   would only spend damper range fighting the track.  The sensitivity is
   measured in docs/control.md.
   Discretisation at the controller period h: ``v[k] = e^{-w_c h} v[k-1]
   + (1 - e^{-w_c h}) / w_c a[k]`` (exact for ``a`` held over the step
   ending at k).  Taking ``a[k]`` over the step that ends at k leads by a
   further ``w h / 2``: the sampled estimate leads the velocity at ``t_k``
   by ``atan(f_c/f) + w h / 2``, 9.4° at 7 Hz and 7.0° at 11.5 Hz at 1 kHz;
   the demand held over the next step lags by ``w h / 2`` (its fundamental),
   so the force the dampers are asked for leads by ``atan(f_c/f)`` again.
3. Skyhook demands per bogie: ``F_z = -c_z z_t'``, ``M = -c_th th_t'``.
4. Split onto the axles (front axle at +Lw): ``u_f = F_z/2 + M/(2 Lw)``,
   ``u_r = F_z/2 - M/(2 Lw)``; each wheelset force is shared equally by its
   two dampers and applied through the semi-active law of Eq. 2 with the
   Eq. 3 lag (:class:`saps.damper.SemiActiveDampers`).

The gains are tuned by the paper's procedure (:func:`tune_skyhook`, a
:class:`saps.tune.Tuner` on any plant of the run registry).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import SapsInputError
from .linear_controller import (N_INPUTS, N_SENSORS, DiscreteController, LinearDesign,
                                check_closed_loop, lag_margin, lag_margin_entry)
from .params import VehicleParams
from .reduced import build_reduced
from .uncertainty import LAG_RANGE

#: indices of the bogie-frame accelerometers in the 7-sensor vector (Fig. 9)
BOGIE_SENSORS = (3, 4, 5, 6)
ESTIMATES = ("dZt1", "dtht1", "dZt2", "dtht2")
#: built-in skyhook: defaults from the vehicle file (see design_skyhook)
SKYHOOK_DEFAULT: dict = {}
DEFAULT_ZETA = 0.5
DEFAULT_CORNER_HZ = 1.0
GAIN_NAMES = ("c_z", "c_theta")


def bogie_modal_matrix(params: VehicleParams) -> np.ndarray:
    """``S`` (4 x 7): ``[z1'', th1'', z2'', th2''] = S ys`` from the 4 bogie sensors."""
    xf, xr = params.sensors.bogie_positions
    if xf == xr:
        raise SapsInputError("the two bogie sensors must be at different positions",
                             key="sensors.bogie_positions", value=[xf, xr])
    T = np.linalg.inv(np.array([[1.0, xf], [1.0, xr]]))
    S = np.zeros((4, N_SENSORS))
    for i in range(2):
        S[2 * i:2 * i + 2, BOGIE_SENSORS[2 * i]:BOGIE_SENSORS[2 * i] + 2] = T
    return S


def axle_split_matrix(params: VehicleParams) -> np.ndarray:
    """``G`` (4 x 4): wheelset forces ``U = G [F_z1, M1, F_z2, M2]``."""
    Lw = params.bogie.half_wheelbase
    G = np.zeros((4, 4))
    for i in range(2):
        G[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[0.5, 0.5 / Lw], [0.5, -0.5 / Lw]]
    return G


def default_gains(params: VehicleParams, zeta: float = DEFAULT_ZETA) -> dict:
    """Untuned gains: ``zeta`` of critical damping of bogie bounce and pitch on
    the primary springs, ``c = 2 zeta sqrt(k m)`` with ``k_z = 2 K_pz``,
    ``k_th = 2 K_pz Lw^2`` per bogie."""
    kz = 2 * params.primary.vertical_stiffness
    kth = kz * params.bogie.half_wheelbase ** 2
    return {"c_z": 2 * zeta * np.sqrt(kz * params.bogie.mass),
            "c_theta": 2 * zeta * np.sqrt(kth * params.bogie.pitch_inertia)}


@dataclass
class SkyhookDesign(LinearDesign):
    """A modal skyhook: gains, corner frequency, and its checked discrete form."""

    name: str
    c_z: float
    c_theta: float
    corner_hz: float
    model: object = field(repr=False)
    params: VehicleParams = field(repr=False)
    h: float = 1e-3
    checks: dict = field(default_factory=dict)
    kind: str = "skyhook"

    def discrete(self, h: float | None = None) -> DiscreteController:
        """The controller at period h: state = the 4 modal velocity estimates."""
        h = self.h if h is None else h
        wc = 2 * np.pi * self.corner_hz
        a = float(np.exp(-wc * h))
        b = (1 - a) / wc
        S = bogie_modal_matrix(self.params)
        C = -np.diag([self.c_z, self.c_theta, self.c_z, self.c_theta])
        Gc = axle_split_matrix(self.params) @ C                    # uref = Gc v
        Sw = np.hstack([S, np.zeros((4, N_INPUTS))])              # on w = [ys; u_prev]
        return DiscreteController(a * np.eye(4), b * Sw, a * Gc, b * Gc @ Sw, h,
                                  estimate_names=ESTIMATES, estimate_matrix=np.eye(4))

    def check(self, h: float | None = None) -> dict:
        h = self.h if h is None else h
        ctrl = self.discrete(h)
        r = check_closed_loop(self.model, ctrl, what=f"skyhook {self.name}")[0.0]
        self.checks[h] = {"radius": r,
                          "lag_margin_s": lag_margin(self.model, ctrl, t_max=LAG_RANGE[1])}
        return self.checks[h]

    def summary(self) -> dict:
        c = self.checks.get(self.h) or self.check()
        return {"controller": self.name, "kind": self.kind, "design_model": self.model.kind,
                "gains": {"c_z": self.c_z, "c_theta": self.c_theta}, "corner_hz": self.corner_hz,
                "sensors": [f"sensor_{self.model.sensors[i]}" for i in BOGIE_SENSORS],
                "stability": {"spectral_radius": c["radius"],
                              **lag_margin_entry(c["lag_margin_s"], LAG_RANGE[1])}}


def design_skyhook(params: VehicleParams, c_z: float | None = None, c_theta: float | None = None,
                   corner_hz: float = DEFAULT_CORNER_HZ, *, name: str = "skyhook",
                   design_model: str = "coupling", controller_rate: float = 1000.0) -> SkyhookDesign:
    """A modal skyhook (module docstring), checked on its design model.

    Parameters
    ----------
    c_z, c_theta : float, optional
        Sky-damper gains per bogie [N s/m] and [N m s/rad], >= 0; default
        :func:`default_gains`.
    corner_hz : float
        Corner frequency of the leaky integrators [Hz], 0.01..5.

    Raises
    ------
    SapsInputError
        Gains < 0 or not finite, a corner out of range.
    ControllerDesignError
        The loop on the design model would be unstable.
    """
    d = default_gains(params)
    c_z = d["c_z"] if c_z is None else c_z
    c_theta = d["c_theta"] if c_theta is None else c_theta
    for key, v in (("c_z", c_z), ("c_theta", c_theta)):
        if not (np.isfinite(v) and v >= 0):
            raise SapsInputError("skyhook gain must be finite and >= 0", key=key, value=v,
                                 allowed=">= 0")
    if not (0.01 <= corner_hz <= 5.0):
        raise SapsInputError("leaky-integrator corner frequency out of range", key="corner_hz",
                             value=corner_hz, allowed="0.01..5 Hz (below the bogie modes)")
    if not (controller_rate > 0):
        raise SapsInputError("controller rate must be > 0", key="rate", value=controller_rate)
    model = build_reduced(params, design_model, semi_active=True)
    design = SkyhookDesign(name=name, c_z=float(c_z), c_theta=float(c_theta),
                           corner_hz=float(corner_hz), model=model, params=params,
                           h=1.0 / controller_rate)
    design.check()
    return design


def tune_skyhook(params: VehicleParams, settings=None,
                 corner_hz: float = DEFAULT_CORNER_HZ) -> dict:
    """Tune ``c_z, c_theta`` by the paper's procedure (:func:`saps.tune.tune_parameters`).

    1. one at a time: each gain alone on the log grid of :data:`saps.tune.GRID`
       around :func:`default_gains`;
    2. combine the one-at-a-time optima and refine by coordinate descent.

    Objective as for LQG: mean N_MVz ratio to passive at the car-body front
    and centre over the seeds at the tuning speed, peak damper force below
    5 kN.  The plant is ``settings.model``, any plant of the run registry
    (:func:`saps.run.register_plant`); ``settings`` a
    :class:`saps.tune.TuneSettings` (its ``preset`` is not used).  Returns the
    ``saps tune`` result (kind ``skyhook``, ``weights`` = ``c_z, c_theta,
    corner_hz``).
    """
    from .tune import TuneSettings, tune_parameters
    settings = TuneSettings(preset="Q1") if settings is None else settings
    return tune_parameters(params, settings, "skyhook", default_gains(params),
                           fixed={"corner_hz": corner_hz})
