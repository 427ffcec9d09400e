r"""LQG control of the semi-active primary suspension (paper §4).

LQR (Eq. 16-19).  The cost of Eq. 17 is ``J = E[Yt' Q Yt + U' R U]`` on the
outputs ``Yt = Ct X + Dt U`` of Eq. 18.  Written on the state it is::

    Qx = Ct' Q Ct,   N = Ct' Q Dt,   R_eff = R + Dt' Q Dt
    U = -K X,        K = R_eff^-1 (B' P + N')

with P the stabilising solution of the continuous algebraic Riccati
equation; it is solved by :func:`control.lqr` (python-control).  For the
paper's outputs ``Dt = 0`` and ``N = 0``; user-defined outputs (bogie
accelerations, say) make it non-zero.

Kalman filter (Eq. 14-15).  The 14 states are estimated from the 7
accelerometers ``Ys = Cs X + Ds U + Hs W + V``.  The track input W is
modelled as white noise (documented noise model, :class:`NoiseModel`):

* ``Zw'`` of each axle: two-sided intensity ``q_v = mean S(f)/2`` of the
  one-sided PSD of the wheelset velocity ``S(f) = (2 pi f)^2 S_n(f/V)/V``
  over 1-20 Hz at the design speed V, for the design track spectrum; the
  velocity PSD of slab-track spectra is close to flat there, which is what
  makes the white-noise model reasonable;
* ``Zw``: likewise from ``S_n(f/V)/V``;
* sensor noise: standard deviation sigma per accelerometer (0.02 m/s^2 by
  default, parameters.md §2.1) sampled at the controller rate, i.e.
  intensity ``sigma^2 h``.

Because W also enters the accelerations directly (``Hs``), process and
measurement noise are correlated, ``E[W (Hs W + V)'] = Qw Hs'``.  The filter
is therefore solved with the cross term by :func:`scipy.linalg.solve_continuous_are`
(python-control's ``lqe`` does not implement ``NN``).

The design is continuous; :class:`DiscreteLQG` implements the observer of
Eq. 15 by its exact zero-order-hold discretisation at the controller rate
(default 1 kHz) with the steady-state gains.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg as sl

from .errors import SapsInputError
from .linear_controller import DiscreteController, check_closed_loop, spectral_radius
from .params import VehicleParams
from .reduced import OUTPUTS_T, ReducedModel, build_reduced

_dot, _concat = np.dot, np.concatenate

#: weight names of Eq. 19 and the rows of Yt (Eq. 18) they weight
WEIGHTS = {"cz": (0,), "ctheta": (1,), "q": (2,), "tz": (3, 4), "ttheta": (5, 6)}
R_WEIGHT = 1e-4          # W_f of Eq. 19, fixed in all of §5

#: the paper's controllers (§5.1, Eq. 20)
PAPER_PRESETS = {
    "cz": {"cz": 1e7},
    "ctheta": {"ctheta": 1e6},
    "q": {"q": 2e5},
    "tz": {"tz": 1e7},
    "ttheta": {"ttheta": 1e7},
    "Q1": {"cz": 1e7, "ctheta": 1e6, "q": 2e5},
    "Q2": {"cz": 1e7, "ctheta": 1e6, "q": 2e5, "tz": 1e7, "ttheta": 1e7},
}
TUNED_FILE = Path(__file__).resolve().parent.parent / "models" / "controllers.toml"


class ControllerDesignError(SapsInputError):
    """The controller cannot be designed; the message says why."""


#: controller kinds a preset of models/controllers.toml may have (the LQG
#: presets need no kind field: entries without one are LQG weights)
PRESET_KINDS = ("lqg", "scheduled", "skyhook", "hinf")
#: the parameter table of a preset: LQG weights, or the parameters of another kind
_TABLE = {"lqg": "weights", "scheduled": "weights"}
_SCALARS = ("command", "tuned_on", "ratio_front", "ratio_centre", "peak_force_n", "saps_version",
            "weight_table")
PRESET_HEADER = """\
# Controller presets found by `saps tune` (the paper's procedure, §4-5.1).
# Written by `saps tune --write`; each entry names the command that reproduces it.
# Entries without a `kind` are LQG weights (R = 1e-4 on every wheelset force,
# Eq. 19, as in the paper); other kinds (skyhook, hinf, scheduled) say so and
# keep their parameters in a `parameters` table (LQG kinds: `weights`).
# Q1-tuned / Q2-tuned are tuned on the detailed Exudyn plant (issue 5: the
# plant the controllers are judged on), designed on the 7-DOF-Coupling model;
# *-coupling are the same procedure on the 7-DOF-Coupling plant itself.
"""


def controller_presets(path: Path | None = None) -> dict:
    """Every preset of models/controllers.toml, validated:
    ``{name: {"kind": ..., "parameters": {...}, "command": ..., ...}}``.

    Raises
    ------
    SapsInputError
        An unknown kind, or a parameter table that is missing or not numeric.

    A ``scheduled`` preset may name a ``weight_table`` file (beside this one)
    instead of its ``weights``: LQG weights per grid speed
    (:class:`saps.schedule.WeightTable`), read and validated here and given
    flattened as its parameters (``{"cz@150": ...}``).
    """
    path = TUNED_FILE if path is None else Path(path)
    if not path.exists():
        return {}
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SapsInputError(f"not a valid TOML file: {exc}", source=str(path)) from None
    out = {}
    for name, entry in data.get("preset", {}).items():
        kind = entry.get("kind", "lqg")
        if kind not in PRESET_KINDS:
            raise SapsInputError("unknown controller kind", source=str(path),
                                 key=f"preset.{name}.kind", value=kind,
                                 allowed=", ".join(PRESET_KINDS))
        table = _TABLE.get(kind, "parameters")
        if kind == "scheduled" and "weight_table" in entry:
            from .schedule import WeightTable
            wt = entry["weight_table"]
            if not isinstance(wt, str) or table in entry:
                raise SapsInputError("weight_table is a file name, given instead of weights",
                                     source=str(path), key=f"preset.{name}.weight_table", value=wt)
            out[name] = {**{k: v for k, v in entry.items() if k != "kind"}, "kind": kind,
                         "parameters": WeightTable.load(path.parent / wt).flat()}
            continue
        params = entry.get(table)
        if not isinstance(params, dict) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                for v in params.values()):
            raise SapsInputError(f"a {kind} preset needs a table of finite numbers",
                                 source=str(path), key=f"preset.{name}.{table}", value=params)
        out[name] = {**{k: v for k, v in entry.items() if k not in (table, "kind")},
                     "kind": kind, "parameters": {k: float(v) for k, v in params.items()}}
    return out


def tuned_presets(path: Path | None = None) -> dict:
    """LQG weights of the presets found by ``saps tune`` (models/controllers.toml)."""
    return {name: e["parameters"] for name, e in controller_presets(path).items()
            if e["kind"] == "lqg"}


def store_preset(name: str, entry: dict, path: Path | None = None) -> Path:
    """Write one preset into models/controllers.toml (atomically), keeping the others.

    ``entry``: ``kind`` (default ``"lqg"``), ``parameters`` (the weights for
    LQG), and the scalars ``command``, ``tuned_on``, ``ratio_front``,
    ``ratio_centre``, ``peak_force_n``, ``saps_version``.
    """
    from .io import atomic_write_text
    path = TUNED_FILE if path is None else Path(path)
    presets = controller_presets(path)
    kind = entry.get("kind", "lqg")
    if kind not in PRESET_KINDS:
        raise SapsInputError("unknown controller kind", key="kind", value=kind,
                             allowed=", ".join(PRESET_KINDS))
    presets[name] = {**entry, "kind": kind}
    lines = PRESET_HEADER.splitlines() + [""]
    for pname, e in sorted(presets.items()):
        lines.append(f'[preset."{pname}"]')
        if e["kind"] != "lqg":
            lines.append(f'kind = "{e["kind"]}"')
        for k in _SCALARS:
            if k not in e:
                continue
            v = e[k]
            lines.append(f'{k} = "{v}"' if isinstance(v, str) else f"{k} = {float(v):.6g}")
        if "weight_table" in e:                      # the weights are in that file
            lines.append("")
            continue
        lines.append(f'[preset."{pname}".{_TABLE.get(e["kind"], "parameters")}]')
        for k, v in e["parameters"].items():
            lines.append(f"{k} = {float(v):.6g}")
        lines.append("")
    return atomic_write_text(path, "\n".join(lines))


def preset_names() -> list[str]:
    return ["passive", *PAPER_PRESETS, *tuned_presets()]


def parse_weights(text: str) -> dict:
    """``"cz=1e7,q=2e5"`` -> ``{"cz": 1e7, "q": 2e5}`` with checks (a name given
    twice is refused, not overwritten; values finite and >= 0)."""
    from . import validate
    out = {}
    for part in filter(None, (s.strip() for s in text.split(","))):
        name, sep, value = part.partition("=")
        if not sep:
            raise SapsInputError("weights must be NAME=VALUE pairs", key="weights",
                                 value=part, allowed="e.g. cz=1e7,q=2e5")
        if name not in WEIGHTS:
            raise SapsInputError("unknown weight name", key="weights", value=name,
                                 allowed=", ".join(WEIGHTS))
        if name in out:
            raise SapsInputError(f"weight {name} given twice", key="weights", value=text,
                                 allowed="each weight once")
        try:
            w = float(value)
        except ValueError:
            raise SapsInputError(f"weight {name} is not a number", key="weights",
                                 value=value) from None
        try:
            out[name] = validate.non_negative("weights", w)
        except SapsInputError as exc:
            exc.message = f"weight {name}: {exc.message}"
            raise
    if not out:
        raise SapsInputError("no weights given", key="weights", value=text,
                             allowed="e.g. cz=1e7,q=2e5")
    return out


def resolve_controller(name: str, weights: str | None = None) -> dict | None:
    """Weights of a preset (``None`` for passive) or of ``--weights``."""
    if weights:
        return parse_weights(weights)
    if name == "passive":
        return None
    if name in PAPER_PRESETS:
        return dict(PAPER_PRESETS[name])
    tuned = tuned_presets()
    if name in tuned:
        return tuned[name]
    raise SapsInputError("unknown controller", key="controller", value=name,
                         allowed=", ".join(preset_names()) + " (or --weights NAME=VALUE,...)")


def q_matrix(weights: dict) -> np.ndarray:
    """Diagonal Q of Eq. 19 from named weights (missing names weigh 0)."""
    diag = np.zeros(len(OUTPUTS_T))
    for name, w in weights.items():
        if name not in WEIGHTS:
            raise ControllerDesignError("unknown weight name", key=name,
                                        allowed=", ".join(WEIGHTS))
        if not (w >= 0) or not math.isfinite(w):
            raise ControllerDesignError("weights must be finite and >= 0", key=name, value=w,
                                        allowed=">= 0")
        diag[list(WEIGHTS[name])] = w
    return np.diag(diag)


def lqr_on_outputs(A, B, Ct, Dt, Q, R):
    """LQR for ``J = int Yt'Q Yt + U'R U``, ``Yt = Ct X + Dt U`` (with cross term).

    Returns K (``U = -K X``), the Riccati solution P, and the closed-loop
    eigenvalues.  Raises :class:`ControllerDesignError` with the reason
    when the problem has no stabilising solution.
    """
    import control
    Q, R = np.atleast_2d(Q), np.atleast_2d(R)
    if np.any(np.linalg.eigvalsh((R + R.T) / 2) <= 0):
        raise ControllerDesignError("R must be positive definite", key="R",
                                    value=np.diag(R).tolist(), allowed="> 0")
    Qx = Ct.T @ Q @ Ct
    N = Ct.T @ Q @ Dt
    Reff = R + Dt.T @ Q @ Dt
    _check_pbh(A, B, "stabilisable", "(A, B)", "no control force reaches an unstable mode")
    try:
        # method="scipy": the same Riccati solver whether or not slycot is
        # installed (python-control prefers slycot's SB02MD when it is, and
        # SB02MD refuses some of the paper's badly scaled problems, e.g. cz)
        K, P, E = control.lqr(A, B, (Qx + Qx.T) / 2, Reff, N, method="scipy")
    except Exception as exc:  # python-control raises several types
        raise ControllerDesignError(f"the LQR Riccati equation has no stabilising solution: {exc}") from None
    return np.asarray(K), np.asarray(P), np.asarray(E)


def _check_pbh(A, B, what, pair, why, tol=1e-9):
    """PBH eigenvector test on the modes with Re(lambda) >= 0: a mode is
    unreachable when its left eigenvector is orthogonal to every column of B
    (scale-free, unlike a rank test on [lambda I - A, B])."""
    lam, wl = sl.eig(A, left=True, right=False)
    scale = max(1.0, np.abs(lam).max())
    Bn = B / np.linalg.norm(B, axis=0, keepdims=True).clip(1e-300)
    for k in np.flatnonzero(lam.real >= -tol * scale):
        w = wl[:, k] / np.linalg.norm(wl[:, k])
        if np.abs(w.conj() @ Bn).max() < 1e-10:
            raise ControllerDesignError(f"the pair {pair} is not {what}: {why} "
                                        f"(mode with eigenvalue {lam[k]:.4g})")


@dataclass(frozen=True)
class NoiseModel:
    """Kalman noise model (see module docstring). Scales multiply the defaults."""

    spectrum: str = "chinese-ballastless"
    sensor_sigma: float = 0.02          # m/s^2 per accelerometer
    process_scale: float = 1.0
    band: tuple = (1.0, 20.0)           # Hz, where the PSD levels are averaged

    def track_intensities(self, speed: float):
        from . import track
        f = np.linspace(*self.band, 200)
        n = f / speed
        Sz = track.spectrum_psd(self.spectrum, n) / speed          # m^2/Hz, one-sided
        Sv = (2 * np.pi * f) ** 2 * Sz
        return float(Sv.mean() / 2), float(Sz.mean() / 2)


@dataclass
class LQGDesign:
    """A designed LQG controller (continuous gains) and its checks."""

    name: str
    weights: dict
    model: ReducedModel
    K: np.ndarray
    Kf: np.ndarray
    P: np.ndarray
    poles_regulator: np.ndarray
    poles_observer: np.ndarray
    poles_closed_loop: np.ndarray
    speed: float
    noise: NoiseModel
    r_weight: float = R_WEIGHT
    output_names: tuple = OUTPUTS_T
    extra: dict = field(default_factory=dict)

    def summary(self) -> dict:
        def poles(p):
            p = p[np.argsort(np.abs(p))]
            return [{"re": float(z.real), "im": float(z.imag),
                     "frequency_hz": float(abs(z) / (2 * np.pi)),
                     "damping_ratio": float(-z.real / abs(z)) if abs(z) > 0 else 1.0}
                    for z in p if z.imag >= 0]
        return {"controller": self.name, "design_model": self.model.kind,
                "weights": self.weights, "R": self.r_weight,
                "design_speed_kmh": self.speed * 3.6,
                "gain_norms": {"K_lqr": float(np.linalg.norm(self.K, 2)),
                               "K_kalman": float(np.linalg.norm(self.Kf, 2)),
                               "K_lqr_per_input": np.linalg.norm(self.K, axis=1).tolist()},
                "noise": {"spectrum": self.noise.spectrum, "sensor_sigma": self.noise.sensor_sigma,
                          "process_scale": self.noise.process_scale},
                "poles_closed_loop": poles(self.poles_closed_loop),
                "poles_observer": poles(self.poles_observer)}


def design_lqg(params: VehicleParams, weights: dict, *, design_model: str = "coupling",
               speed: float = 230 / 3.6, noise: NoiseModel = NoiseModel(),
               r_weight: float = R_WEIGHT, name: str = "custom",
               outputs: tuple | None = None, controller_rate: float = 1000.0) -> LQGDesign:
    """Design the LQG of §4 on a reduced model with SAPS fitted (no passive C_pz).

    Parameters
    ----------
    weights : dict
        Named weights of Eq. 19 (``cz, ctheta, q, tz, ttheta``).
    design_model : {"coupling", "classic"}
    speed : float
        Design speed [m/s] for the Kalman process-noise model.
    outputs : (Ct, Dt, Q), optional
        User-defined performance outputs replacing Eq. 18 (then ``weights``
        is ignored).  A non-zero Dt gives the cross term N.

    Raises
    ------
    ControllerDesignError
        Negative weights, undetectable/unstabilisable pairs, or a closed
        loop (plant + observer, continuous and discrete at
        ``controller_rate``) that would be unstable on the design model.
    """
    model = build_reduced(params, design_model, semi_active=True)
    if not (r_weight > 0):
        raise ControllerDesignError("R weight must be > 0", key="R", value=r_weight, allowed="> 0")
    if outputs is None:
        Q = q_matrix(weights)
        Ct, Dt = model.Ct, model.Dt
    else:
        Ct, Dt, Q = outputs
        if np.any(np.linalg.eigvalsh((Q + Q.T) / 2) < -1e-12):
            raise ControllerDesignError("Q must be positive semi-definite", key="Q")
    R = r_weight * np.eye(4)
    K, P, E = lqr_on_outputs(model.A, model.B, Ct, Dt, Q, R)
    Kf, Pf = kalman_gain(model, speed, noise, 1.0 / controller_rate)
    A, B, Cs = model.A, model.B, model.Cs
    Aobs = A - Kf @ Cs
    poles_obs = np.linalg.eigvals(Aobs)
    Acl = np.block([[A, -B @ K], [Kf @ Cs, A - Kf @ Cs - B @ K]])
    poles_cl = np.linalg.eigvals(Acl)
    # an undamped mode that neither the cost nor the sensors need (the bogie
    # pitch of the classic model once C_pz is removed) stays marginal: that
    # is not instability, so allow Re(lambda) up to round-off
    marginal = 1e-7 * max(1.0, np.abs(poles_cl).max())
    if poles_cl.real.max() > marginal:
        raise ControllerDesignError(
            f"refused: the LQG closed loop on its own {design_model} design model would be "
            f"unstable (pole {poles_cl[np.argmax(poles_cl.real)]:.4g})")
    design = LQGDesign(name=name, weights=dict(weights), model=model, K=K, Kf=Kf, P=P,
                       poles_regulator=E, poles_observer=poles_obs, poles_closed_loop=poles_cl,
                       speed=speed, noise=noise, r_weight=r_weight,
                       extra={"kalman_P": Pf, "Ct": Ct, "Dt": Dt})
    check_closed_loop(model, DiscreteLQG(design, 1.0 / controller_rate).as_linear(),
                      what=f"discrete LQG {name}")
    return design


def kalman_gain(model: ReducedModel, speed: float, noise: NoiseModel, h: float):
    """Steady-state Kalman gain for ``Ys`` with process/measurement cross-covariance."""
    if not (noise.sensor_sigma > 0 and noise.process_scale > 0):
        raise ControllerDesignError("noise levels must be > 0", key="noise",
                                    value=(noise.sensor_sigma, noise.process_scale), allowed="> 0")
    qv, qz = noise.track_intensities(speed)
    Qw = noise.process_scale * np.diag([qv] * 4 + [qz] * 4)
    Rv = noise.sensor_sigma**2 * h * np.eye(model.Cs.shape[0])
    G, Cs, Hs = model.G, model.Cs, model.Hs
    Rn = Rv + Hs @ Qw @ Hs.T
    Nn = Qw @ Hs.T                                    # E[w v_total']
    _check_pbh(model.A.T, Cs.T, "detectable", "(A, Cs)", "an unstable mode is not seen by the sensors")
    try:
        Pf = sl.solve_continuous_are(model.A.T, Cs.T, G @ Qw @ G.T, Rn, s=G @ Nn)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ControllerDesignError(f"the Kalman filter Riccati equation has no solution: {exc}") from None
    Kf = (Pf @ Cs.T + G @ Nn) @ np.linalg.inv(Rn)
    return Kf, Pf


class DiscreteLQG:
    """The LQG of Eq. 15-16 stepped at a fixed period h (ZOH-exact observer).

    ``step(ys, u)`` takes the 7 accelerations and the 4 applied wheelset
    forces of the current sample and returns the 4 reference forces
    ``U_ref = -K x_hat`` with the estimate advanced over the step.  It is
    one 14 x 25 matrix-vector product and one 4 x 14, cheap enough for
    Exudyn's pre-step hook.
    """

    def __init__(self, design: LQGDesign, h: float):
        self.design, self.h = design, h
        m = design.model
        Aobs = m.A - design.Kf @ m.Cs
        Bin = np.hstack([m.B - design.Kf @ m.Ds, design.Kf])      # inputs [U; Ys]
        n, k = Aobs.shape[0], Bin.shape[1]
        E = sl.expm(np.block([[Aobs, Bin], [np.zeros((k, n + k))]]) * h)
        self.Phi, self.Gam = E[:n, :n], E[:n, n:]
        self.F = np.hstack([self.Phi, self.Gam])                  # x+ = F [x; U; Ys]
        self.K = design.K
        self._mK = -design.K
        self.n = n
        self.reset()

    def reset(self, x0=None):
        self.x = np.zeros(self.n) if x0 is None else np.asarray(x0, float).copy()

    def step(self, ys, u):
        # x+ = F [x; U; Ys] (three numpy calls: one concatenation, two products;
        # a fresh array each step, never changed in place)
        self.x = x = _dot(self.F, _concat((self.x, u, ys)))
        return _dot(self._mK, x)

    def as_linear(self) -> DiscreteController:
        """The same controller as ``(Ac, Bc, Cc, Dc)`` on ``w = [ys; u_prev]``:
        ``xc`` is the estimate before the update, ``Ac = Phi``,
        ``Bc = [Gam_y, Gam_u]``, ``Cc = -K Phi``, ``Dc = -K Bc`` (then
        ``uref = -K xc[k+1]``, exactly what :meth:`step` returns)."""
        Gu, Gy = self.Gam[:, :4], self.Gam[:, 4:]
        Bc = np.hstack([Gy, Gu])
        return DiscreteController(self.Phi, Bc, -self.K @ self.Phi, -self.K @ Bc, self.h,
                                  estimate_names=self.design.model.states,
                                  estimate_matrix=np.eye(self.n), K=self.K)

    def closed_loop_spectral_radius(self, time_constant: float = 0.0) -> float:
        """Spectral radius of the sampled design plant with this controller,
        exactly as it is stepped: at sample k the sensors see the force held
        since k-1, ``step(ys_k, u_{k-1})`` gives ``u_k``, held over the next
        period; the actuator is linear (no clipping), ideal or with the
        Eq. 3 lag ``time_constant`` (:func:`saps.linear_controller.closed_loop_matrix`)."""
        return spectral_radius(self.design.model, self.as_linear(), time_constant)
