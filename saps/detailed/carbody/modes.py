"""Modes of the car-body FE model: free-free normal modes or a Craig-Bampton
basis, classified, signed and with the neutral axis, through the disk cache.

:func:`carbody_modes` is the entry point (see :mod:`saps.detailed.carbody`
for the interface it promises to the vehicle assembly).
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import scipy.sparse as sp

from ...errors import SapsInputError
from ...params import VehicleParams
from .. import fe as _fe
from .cache import content_key, default_cache_dir, load_entry, save_entry
from .classify import (ModeInfo, _bare_masses, _bracket_nodes, _neutral_axes, _regions,
                       classify_modes)
from .config import CarbodyConfig, load_carbody_config
from .mesh import (INTERFACE_MOUNTS, CarbodyFE, _rigid_converter_part, _with_rigid_converter,
                   build_carbody_fe)
from .solver import solve_modes

#: bump when the mesh, the element or the cached content changes
CACHE_VERSION = "carbody-2"
#: the last entry read from the disk cache, ``{path: ((mtime_ns, size), CarbodyModes)}``:
#: a sweep worker builds the same car-body for every case, and reading its
#: ~80 MB (mesh matrices and modes) took 0.04-0.2 s CPU and 0.2-0.8 s wall
#: per build on the shared machine.  One entry only: it stays what a build
#: holds anyway.  The returned object is shared: callers never change it.
_MEMORY: dict = {}

#: Craig-Bampton keeps the fixed-interface modes up to this factor times f_max
#: (usual rule of component mode synthesis: 1.5-2 times the frequency range)
CB_INTERFACE_FACTOR = 1.5


@dataclass
class CarbodyModes:
    """Modes of the car-body, ready for ``ObjectFFRFreducedOrderInterface``.

    Attributes
    ----------
    fem : exudyn.FEM.FEMinterface
        Nodes, elements, surface, mass and stiffness matrices and the mode
        basis (``fem.modeBasis``, ``fem.eigenValues``).
    frequencies : ndarray (m,)
        Free-free natural frequencies [Hz] of the flexible modes (for
        ``method="craig-bampton"``: of the reduced model, rigid modes
        dropped).
    modes : ndarray (3n, k)
        The mode basis, ``fem.modeBasis["matrix"]`` (free-free: M-orthonormal
        mode shapes; Craig-Bampton: static interface modes, then the
        fixed-interface modes).
    classification : list of ModeInfo
        One per frequency.
    neutral_axis_height : float or None
        Height [m] where the longitudinal displacement of the cross-sections
        at the bogie pivots (X = +-Lt) changes sign in the first vertical
        bending mode.
    mounts, mount_patches : dict
        As :class:`CarbodyFE`.
    mass, cg, inertia :
        Of the matrices used (with the converter if ``converter="rigid"``).
    method : str
        ``"free-free"`` or ``"craig-bampton"``.
    converter : str
        ``"none"`` or ``"rigid"``.
    from_cache : bool
        True when read from the disk cache (no meshing, no solving).
    info : dict
        ``neutral_axis_section`` (section properties at X = 0),
        ``neutral_axis_mounts`` (the paper's definition from the mounts),
        ``stiffness_factor``, ``n_dof``, timings, ``rigid_frequencies``, ...
    """

    fem: object
    frequencies: np.ndarray
    modes: np.ndarray
    classification: list
    neutral_axis_height: float | None
    mounts: dict
    mount_patches: dict
    mass: float
    cg: np.ndarray
    inertia: np.ndarray
    method: str
    converter: str
    from_cache: bool = False
    cache_path: Path | None = None
    key: str = ""
    interface_frequencies: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    @property
    def nodes(self) -> np.ndarray:
        return self.fem.nodes["Position"]

    def first(self, kind: str = "vertical bending") -> ModeInfo | None:
        """The lowest mode of a kind (e.g. ``"vertical bending"``), or None."""
        return next((m for m in self.classification if m.kind == kind), None)


def _normalise_signs(nodes, vecs, infos, masses):
    """Deterministic signs: vertical bending modes move the front end up
    (like Y(x) of Eq. 6 with q > 0), the others have a positive projection
    on a fixed pseudo-random field."""
    U = vecs.reshape(nodes.shape[0], 3, -1)
    front = nodes[:, 0] >= nodes[:, 0].max() - 1e-6
    r = np.random.default_rng(7).standard_normal(vecs.shape[0])
    for j, mi in enumerate(infos):
        if mi.kind == "vertical bending":
            s = np.sign(np.sum(masses[front] * U[front, 2, j]))
        else:
            s = np.sign(r @ vecs[:, j])
        if s < 0:
            vecs[:, j] *= -1.0
    return vecs


def _craig_bampton(fe: CarbodyFE, n_modes, f_max):
    from exudyn.FEM import HCBstaticModeSelection

    missing = [m for m in INTERFACE_MOUNTS if m not in fe.mount_patches]
    if missing:
        raise SapsInputError("Craig-Bampton needs the suspension mount patches", key="mounts",
                             value=missing, allowed=", ".join(INTERFACE_MOUNTS))
    boundaries = [np.asarray(p, dtype=np.int64) for m in INTERFACE_MOUNTS
                  for p in fe.mount_patches[m]]
    for b in boundaries:
        if b.size < 3:
            raise SapsInputError("an interface patch needs >= 3 nodes", key="mount_patches",
                                 value=int(b.size), allowed=">= 3 non-collinear nodes")
    fem = fe.fem
    f_fixed = CB_INTERFACE_FACTOR * f_max
    k = n_modes if n_modes is not None else 30
    while True:
        fem.ComputeHurtyCraigBamptonModes(boundaryNodesList=boundaries, nEigenModes=k,
                                          useSparseSolver=True,
                                          computationMode=HCBstaticModeSelection.RBE2,
                                          verboseMode=False, timerTreshold=2**62)
        ev = np.abs(np.asarray(fem.eigenValues, dtype=float))
        if n_modes is not None or np.sqrt(ev.max()) / (2 * np.pi) > f_fixed \
                or k > fe.n_dof // 4:
            break
        k = int(1.6 * k)
    order = np.argsort(ev)
    ev = ev[order]
    basis = fem.modeBasis["matrix"]
    n_static = basis.shape[1] - k
    basis = np.hstack([basis[:, :n_static], basis[:, n_static:][:, order]])
    fi = np.sqrt(ev) / (2 * np.pi)
    if n_modes is None:
        keep = int(np.count_nonzero(fi <= f_fixed))
        basis, ev, fi = basis[:, :n_static + keep], ev[:keep], fi[:keep]
    fem.modeBasis = {"matrix": basis, "type": "HCBmodes"}
    fem.eigenValues = ev
    # free-free frequencies of the reduced model: rigid modes + the basis
    B = np.hstack([_fe.rigid_body_modes(fe.nodes), basis])
    Kr = B.T @ (fe.K @ B)
    Mr = B.T @ (fe.M @ B)
    import scipy.linalg as sl
    w2, v = sl.eigh(0.5 * (Kr + Kr.T), 0.5 * (Mr + Mr.T))
    w2, v = w2[6:], v[:, 6:]
    f = np.sqrt(np.abs(w2)) / (2 * np.pi)
    keep = f <= f_max
    ritz = B @ v[:, keep]
    return basis, fi, f[keep], ritz, n_static


def carbody_modes(params: VehicleParams, config: CarbodyConfig | None = None,
                  n_modes: int | None = None, f_max: float = 30.0,
                  method: Literal["free-free", "craig-bampton"] = "free-free",
                  converter: Literal["none", "rigid"] = "none", cache: bool = True,
                  cache_dir: str | Path | None = None,
                  fe: CarbodyFE | None = None) -> CarbodyModes:
    """Modes of the car-body FE model (built, or read from the disk cache).

    Parameters
    ----------
    params : VehicleParams
    config : CarbodyConfig, optional
        Default :func:`load_carbody_config`; ignored when ``fe`` is given.
    n_modes : int, optional
        Number of flexible modes (Craig-Bampton: of fixed-interface modes);
        default: all up to ``f_max``.
    f_max : float
        Cut-off frequency [Hz]; the paper's FMBS model uses about 30 Hz.
    method : {"free-free", "craig-bampton"}
        ``"free-free"``: the lowest free-free normal modes (6 rigid-body modes
        dropped).  ``"craig-bampton"``: Hurty-Craig-Bampton basis of
        ``FEMinterface.ComputeHurtyCraigBamptonModes`` (RBE2), one interface
        per suspension mount point (air-spring seats, traction-link and
        yaw-damper brackets, converter hangers: their ``mount_patches``); the
        static modes represent the concentrated mount forces that free-free
        modes represent poorly.  The reference frame follows the first
        interface (``secondary_1``, left).
    converter : {"none", "rigid"}
        See :func:`build_carbody_fe`.
    cache : bool
        Read/write the disk cache (key: geometry, material, mesh, the vehicle
        values used, the mode settings and :data:`CACHE_VERSION`).
    cache_dir : str or Path, optional
        Default :func:`default_cache_dir`.
    fe : CarbodyFE, optional
        A model of your own (e.g. :func:`carbody_from_abaqus`); the cache key
        then hashes its matrices.

    Returns
    -------
    CarbodyModes
    """
    _check_settings(method, converter, f_max, n_modes)
    cfg = None
    if fe is None:
        cfg = config if config is not None else load_carbody_config()
    settings = {"method": method, "n_modes": n_modes, "f_max": float(f_max),
                "converter": converter}
    key = _cache_key(params, cfg, fe, settings)
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = folder / f"carbody-{key}.npz"
    if cache and path.exists():
        stamp = _stamp(path)
        hit = _MEMORY.get(path)
        if hit is not None and hit[0] == stamp:
            return hit[1]
        try:
            out = _from_entry(*load_entry(path, CACHE_VERSION, _BIG))
            out.cache_path, out.key = path, key
            _MEMORY.clear()
            _MEMORY[path] = (stamp, out)
            return out
        except Exception:          # damaged or foreign file: rebuild and overwrite
            pass
    out, model = _compute_modes(params, cfg, config, fe, settings)
    out.key = key
    if cache:
        try:
            save_entry(path, *_to_entry(out, model), big=_BIG)
            out.cache_path = path
        except OSError:
            pass                  # a read-only cache folder only costs the rebuild
    return out


def _stamp(path: Path) -> tuple:
    """``(mtime_ns, size)`` of a cache entry: a rewritten entry is read again."""
    st = path.stat()
    return st.st_mtime_ns, st.st_size


def _check_settings(method, converter, f_max, n_modes):
    if method not in ("free-free", "craig-bampton"):
        raise SapsInputError("unknown mode method", key="method", value=method,
                             allowed="'free-free' or 'craig-bampton'")
    if converter not in ("none", "rigid"):
        raise SapsInputError("unknown converter option", key="converter", value=converter,
                             allowed="'none' or 'rigid'")
    if not (f_max > 0):
        raise SapsInputError("cut-off frequency must be positive", key="f_max", value=f_max,
                             allowed="> 0 Hz")
    if n_modes is not None and not (isinstance(n_modes, int) and n_modes >= 1):
        raise SapsInputError("number of modes", key="n_modes", value=n_modes, allowed=">= 1")


def _cache_key(params, cfg, fe, settings) -> str:
    """What the modes depend on: the FE file and the vehicle values it uses
    (or the user's own matrices), the mode settings and :data:`CACHE_VERSION`."""
    if fe is None:
        key_src = {"version": CACHE_VERSION,
                   "config": cfg.model_dump(exclude={"source", "digest"}),
                   "vehicle": _vehicle_values(params, cfg), "settings": settings}
    else:
        key_src = {"version": CACHE_VERSION, "fe": _fe_digest(fe), "settings": settings,
                   "converter_mass": params.converter.mass,
                   "converter_height": params.converter.height}
    if params.underfloor and settings["converter"] == "rigid":   # rigid: where they hang too
        key_src["underfloor"] = [e.model_dump() for e in params.underfloor]
    return content_key(key_src)


def _vehicle_values(params: VehicleParams, cfg: CarbodyConfig | None) -> dict:
    c = params.carbody
    d = {"length": c.length, "half_pivot_distance": c.half_pivot_distance, "mass": c.mass,
         "converter_mass": params.converter.mass, "converter_height": params.converter.height,
         "traction_link_height": params.traction_link.height,
         "yaw_damper_height": params.yaw_damper.height,
         "sensors": list(params.sensors.carbody_positions)}
    if cfg is not None and cfg.tuning.match_bending_frequency:
        d["bending_frequency"] = c.bending_frequency
    if params.underfloor:       # (absent without: the default keys stay as they were)
        d["underfloor_mass"] = sum(e.mass for e in params.underfloor)
    return d



def _fe_digest(fe: CarbodyFE) -> str:
    h = hashlib.sha256()
    for a in (fe.nodes, fe.M.data, fe.M.indices, fe.K.data, fe.K.indices):
        h.update(np.ascontiguousarray(a).tobytes())
    for k in sorted(fe.mounts):
        h.update(k.encode() + np.asarray(fe.mounts[k]).tobytes())
        for p in fe.mount_patches.get(k, []):
            h.update(np.asarray(p).tobytes())
    return h.hexdigest()


def _fe_model(params, cfg, config, fe, converter):
    """The FE model to solve and the bare nodal masses' matrix (the converter
    excluded), with the time it took."""
    t0 = time.perf_counter()
    if fe is None:
        model = build_carbody_fe(params, cfg, converter=converter)
        M_bare = None
        if converter == "rigid":
            M_bare = model.M - _rigid_converter_part(model, params, cfg)
    else:
        model = fe
        M_bare = fe.M
        if converter == "rigid":
            model = _with_rigid_converter(fe, params, config)
    return model, M_bare, time.perf_counter() - t0


def _match_bending_frequency(params, cfg, model, settings, masses, exclude):
    """Scale K so that the first vertical bending mode of the car-body with a
    rigid converter has ``carbody.bending_frequency``.  K is linear in E:
    scaling every E by a factor scales omega^2 by it and leaves the mode
    shapes unchanged.  Returns the factor and, when the solution of the
    reference model is the one wanted, that solution rescaled (else None)."""
    method, n_modes, converter = settings["method"], settings["n_modes"], settings["converter"]
    reuse = converter == "rigid" and method == "free-free" and n_modes is not None
    # (the same mesh with the converter added rigidly: identical K and M to
    # build_carbody_fe(converter="rigid"), without meshing and assembling again)
    ref = model if converter == "rigid" else _with_rigid_converter(model, params, cfg)
    sol = solve_modes(ref.K, ref.M, n_modes=max(n_modes or 0, 8) if reuse else 8)
    cl = classify_modes(ref.nodes, sol[1], masses=masses,
                        frequencies=np.sqrt(sol[0]) / (2 * np.pi), exclude=exclude)
    vb = next((m for m in cl if m.kind == "vertical bending"), None)
    if vb is None:
        raise SapsInputError("no vertical bending mode among the lowest 8 modes; cannot "
                             "match carbody.bending_frequency", source=cfg.source,
                             key="tuning.match_bending_frequency", value=True)
    factor = (params.carbody.bending_frequency / vb.frequency) ** 2
    model.K = (model.K * factor).tocsr()
    model.fem.stiffnessMatrix = model.K
    model.element_youngs_modulus = model.element_youngs_modulus * factor
    pre = None
    if reuse:
        pre = (sol[0][:n_modes] * factor, sol[1][:, :n_modes], sol[2] * factor)
    return factor, pre


def _compute_modes(params, cfg, config, fe, settings):
    """Build (or take) the FE model, solve and classify its modes: the
    :class:`CarbodyModes` without cache attributes, and the FE model."""
    method, n_modes, f_max = settings["method"], settings["n_modes"], settings["f_max"]
    converter = settings["converter"]
    model, M_bare, t_build = _fe_model(params, cfg, config, fe, converter)
    masses = _bare_masses(model, M_bare)
    exclude = _bracket_nodes(model)
    regions = _regions(model)
    info = {"n_nodes": int(model.nodes.shape[0]), "n_dof": int(model.n_dof),
            "n_elements": int(len(model.elements)), "build_time": t_build,
            "source": model.source}
    info.update({k: v for k, v in model.info.items() if k not in info})

    factor = 1.0
    pre = None            # a free-free solution that only needs rescaling
    if cfg is not None and cfg.tuning.match_bending_frequency:
        factor, pre = _match_bending_frequency(params, cfg, model, settings, masses, exclude)
    info["stiffness_factor"] = factor * (cfg.tuning.stiffness_factor if cfg else 1.0)

    t1 = time.perf_counter()
    fem = model.fem
    interface_f = None
    if method == "free-free":
        w2, vecs, rigid = pre if pre is not None else solve_modes(model.K, model.M,
                                                                  n_modes=n_modes, f_max=f_max)
        freqs = np.sqrt(w2) / (2 * np.pi)
        infos = classify_modes(model.nodes, vecs, masses=masses, frequencies=freqs,
                               exclude=exclude, regions=regions)
        vecs = _normalise_signs(model.nodes, vecs, infos, masses)
        fem.modeBasis = {"matrix": vecs, "type": "NormalModes"}
        fem.eigenValues = w2
        info["rigid_frequencies"] = (np.sqrt(np.abs(rigid)) / (2 * np.pi)).tolist()
        basis, ritz = vecs, vecs
    else:
        basis, interface_f, freqs, ritz, n_static = _craig_bampton(model, n_modes, f_max)
        infos = classify_modes(model.nodes, ritz, masses=masses, frequencies=freqs,
                               exclude=exclude, regions=regions)
        ritz = _normalise_signs(model.nodes, ritz, infos, masses)
        info["n_static_modes"] = int(n_static)
    info["solve_time"] = time.perf_counter() - t1
    vb = next((m for m in infos if m.kind == "vertical bending"), None)
    na = None
    if vb is not None:
        na, extra = _neutral_axes(model, params, ritz[:, vb.index], masses, exclude, cfg)
        info.update(extra)
    out = CarbodyModes(fem=fem, frequencies=np.asarray(freqs), modes=basis,
                       classification=infos, neutral_axis_height=na, mounts=model.mounts,
                       mount_patches=model.mount_patches, mass=model.mass, cg=model.cg,
                       inertia=model.inertia, method=method, converter=converter,
                       from_cache=False, cache_path=None,
                       interface_frequencies=interface_f, info=info)
    return out, model


# ---------------------------------------------------------------- cache entry

#: large arrays of a cache entry, stored as plain .npy files beside the .npz
_BIG = ("modes", "M_data", "M_indices", "K_data", "K_indices")


def _to_entry(out: CarbodyModes, model: CarbodyFE) -> tuple[dict, dict]:
    """The arrays and the JSON header of a cache entry (``carbody-KEY``)."""
    arrays = {"nodes": model.nodes, "elements": np.asarray(model.elements),
              "modes": out.modes, "eigenvalues": np.asarray(model.fem.eigenValues, dtype=float),
              "frequencies": out.frequencies,
              "trigs": np.asarray(model.fem.GetSurfaceTriangles(), dtype=np.int64).reshape(-1, 3)}
    for name, A in (("M", model.M), ("K", model.K)):
        A = A.tocsr()
        arrays[f"{name}_data"], arrays[f"{name}_indices"] = A.data, A.indices
        arrays[f"{name}_indptr"] = A.indptr
    if out.interface_frequencies is not None:
        arrays["interface_frequencies"] = out.interface_frequencies
    for name, idx in out.mounts.items():
        arrays[f"mount__{name}"] = np.asarray(idx, dtype=np.int64)
        for i, p in enumerate(out.mount_patches.get(name, [])):
            arrays[f"patch__{name}__{i}"] = np.asarray(p, dtype=np.int64)
    meta = {"version": CACHE_VERSION, "method": out.method, "converter": out.converter,
            "mass": out.mass, "cg": out.cg.tolist(), "inertia": out.inertia.tolist(),
            "neutral_axis_height": out.neutral_axis_height,
            "classification": [m.to_json() for m in out.classification],
            "mounts": list(out.mounts), "info": out.info,
            "mode_type": out.fem.modeBasis.get("type", "NormalModes"),
            "element_type": model.info.get("element_type", "Hex8"), "source": model.source}
    return arrays, meta


def _from_entry(z: dict, meta: dict) -> CarbodyModes:
    from exudyn.FEM import FEMinterface

    nodes = z["nodes"]
    n3 = 3 * nodes.shape[0]
    mats = {name: sp.csr_matrix((z[f"{name}_data"], z[f"{name}_indices"], z[f"{name}_indptr"]),
                                shape=(n3, n3)) for name in ("M", "K")}
    mounts = {m: z[f"mount__{m}"] for m in meta["mounts"]}
    patches = {}
    for m in meta["mounts"]:
        lst, i = [], 0
        while f"patch__{m}__{i}" in z:
            lst.append(z[f"patch__{m}__{i}"])
            i += 1
        patches[m] = lst
    modes, eig, freqs = z["modes"], z["eigenvalues"], z["frequencies"]
    fi = z.get("interface_frequencies")
    trigs, elements = z["trigs"], z["elements"]
    fem = FEMinterface()
    fem.nodes = {"Position": nodes}
    fem.elements = [{"Name": "carbody", meta.get("element_type", "Hex8"): elements}]
    fem.massMatrix, fem.stiffnessMatrix = mats["M"], mats["K"]
    fem.surface = [{"Name": "carbody", "Trigs": trigs}]
    fem.nodeSets = [{"Name": k, "NodeNumbers": v, "NodeWeights": np.full(len(v), 1.0 / len(v))}
                    for k, v in mounts.items()]
    fem.modeBasis = {"matrix": modes, "type": meta["mode_type"]}
    fem.eigenValues = eig
    fem.metaData = {"source": meta.get("source", "saps cache")}
    return CarbodyModes(fem=fem, frequencies=freqs, modes=modes,
                        classification=[ModeInfo.from_json(d) for d in meta["classification"]],
                        neutral_axis_height=meta["neutral_axis_height"], mounts=mounts,
                        mount_patches=patches, mass=meta["mass"], cg=np.array(meta["cg"]),
                        inertia=np.array(meta["inertia"]), method=meta["method"],
                        converter=meta["converter"], from_cache=True,
                        interface_frequencies=fi, info=meta["info"])
