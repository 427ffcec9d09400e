r"""Finite-element model of the car-body structure and its modes.

The paper's FMBS car-body (§3.1) is a modal synthesis of a 3D FE model with
a cut-off near 30 Hz.  This module builds such a model without an external
mesher: a hollow, shell-like body (floor, side walls with windows and doors,
flat roof with transverse ribs, end walls, vestibule partitions) with the
underframe (sole bars, longitudinal and cross beams, end beams, bolsters) at
its real heights and stiff brackets down to the suspension mounts, meshed
with hexahedra of :mod:`saps.detailed.fe` (hex8 with incompatible modes, 3
DOF per node, one element through each wall).  Walls are equivalent
homogeneous layers of extruded aluminium double-skin panels; non-structural
mass is smeared as extra density so that the bare car-body mass is exactly
``carbody.mass - converter.mass``.  Geometry and materials:
``models/carbody_fe.toml``.

::

          z ^        roof (z = roof_top), ribs under it
            |  +---------------------------------------------------+
            |  | door |  []  []  []  []  []  []  []  []  []  [] | door |  side walls
            |  |      |                                        |      |  partitions
     floor  |  +===================================================+  floor + sole bars
            |     |bolster|   ==== converter ====    |bolster|        beams under the floor
            |     |  |  |                              |  |  |        brackets to the
            |     T  Y  S                              T  Y  S        traction link (T), yaw
         0 -+-----+-----------------------+------------+---------> x  damper (Y), air spring (S)
             rear pivot X = -Lt         X = 0        front pivot X = +Lt

Body frame: origin at the car-body centre on top-of-rail level, x forward,
y left, z up (heights above top of rail, as in the vehicle file).

Interface
---------
What the vehicle assembly (``saps.detailed.vehicle``) may use; everything
else here is internal and may change:

- :func:`load_carbody_config` ``(path=None) -> CarbodyConfig``
- :func:`build_carbody_fe` ``(params, config=None, converter="none") -> CarbodyFE``
- :func:`carbody_modes` ``(params, config=None, n_modes=None, f_max=30.0,
  method="free-free", converter="none", cache=True, cache_dir=None, fe=None)
  -> CarbodyModes``
- :func:`carbody_from_abaqus` ``(inp_path, mass_path, stiffness_path, mounts=None,
  ...) -> CarbodyFE``
- :class:`CarbodyFE` fields ``nodes, elements, M, K, mounts, mount_patches,
  mass, cg, inertia, fem``
- :class:`CarbodyModes` fields ``fem, frequencies, modes, classification,
  neutral_axis_height, mounts, mount_patches, mass, cg, inertia, method,
  converter, from_cache, info``, property ``nodes`` and method
  ``first(kind)`` (e.g. ``first("vertical bending")``); ``classification``
  is a list of :class:`ModeInfo` (``index, frequency, label, kind,
  fractions, participation, symmetry, region``).
- Free-free modes exclude the 6 rigid-body modes (as ObjectFFRFreducedOrder
  needs), are M-orthonormal and signed so that vertical bending modes lift
  the front end (Y(x) of Eq. 6 with q > 0).
- :data:`MOUNT_NAMES`: ``secondary_1/2`` (air-spring seats, [left, right]),
  ``traction_1/2`` (one node), ``yaw_1/2`` ([left, right]), ``converter``
  (4 hangers: front-left, front-right, rear-left, rear-right),
  ``floor_front/centre/rear`` (one node); index 1 is the front bogie
  (X = +Lt), 2 the rear one.  ``mounts[name]`` are node indices exactly at
  the points; ``mount_patches[name]`` the list (one per point) of the face
  nodes around each point, to spread a concentrated force
  (``MarkerSuperElementPosition`` with ``meshNodeNumbers``).
- ``CarbodyModes.fem`` is an ``exudyn.FEM.FEMinterface`` with nodes,
  elements, surface, ``massMatrix``, ``stiffnessMatrix``, ``modeBasis`` and
  ``eigenValues``: pass it to ``ObjectFFRFreducedOrderInterface(fem)``.
  With ``converter="none"`` (the default) the converter is *not* in the
  matrices: the assembly suspends it elastically at ``mounts["converter"]``.

Example
-------
>>> from saps.params import load_vehicle
>>> from saps.detailed.carbody import carbody_modes
>>> cm = carbody_modes(load_vehicle())                      # doctest: +SKIP
>>> [(round(m.frequency, 1), m.label) for m in cm.classification][:2]   # doctest: +SKIP
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from pydantic import BaseModel, ConfigDict, Field, model_validator

from ..errors import SapsInputError
from ..params import VehicleParams, load_toml_model, validate_model
from . import fe as _fe

__all__ = ["CarbodyConfig", "CarbodyFE", "CarbodyModes", "ModeInfo", "MOUNT_NAMES",
           "INTERFACE_MOUNTS", "CACHE_VERSION", "DEFAULT_CARBODY_CONFIG", "load_carbody_config",
           "carbody_config_from_dict", "build_carbody_fe", "carbody_modes", "carbody_from_abaqus",
           "solve_modes", "classify_modes", "nodal_masses", "section_properties",
           "neutral_axis_from_mode", "neutral_axis_from_mounts", "default_cache_dir"]

#: default car-body FE file shipped with saps
DEFAULT_CARBODY_CONFIG = Path(__file__).resolve().parents[2] / "models" / "carbody_fe.toml"

#: bump when the mesh, the element or the cached content changes
CACHE_VERSION = "carbody-2"

#: names of the mount node sets, see the module docstring
MOUNT_NAMES = ("secondary_1", "secondary_2", "traction_1", "traction_2", "yaw_1", "yaw_2",
               "converter", "floor_front", "floor_centre", "floor_rear")

#: mounts that carry suspension forces (Craig-Bampton interfaces)
INTERFACE_MOUNTS = ("secondary_1", "secondary_2", "traction_1", "traction_2",
                    "yaw_1", "yaw_2", "converter")

#: Craig-Bampton keeps the fixed-interface modes up to this factor times f_max
#: (usual rule of component mode synthesis: 1.5-2 times the frequency range)
CB_INTERFACE_FACTOR = 1.5

#: element groups of the box mesh
GROUPS = ("floor", "roof", "roof_ribs", "side_walls", "end_walls", "partitions", "sole_bars",
          "longitudinal_beams", "cross_beams", "end_beams", "bolsters", "brackets")
_G = {name: i for i, name in enumerate(GROUPS)}
#: groups that carry longitudinal bending stress (section properties)
LONGITUDINAL_GROUPS = ("floor", "roof", "side_walls", "sole_bars", "longitudinal_beams")
_UNDERFRAME = ("sole_bars", "longitudinal_beams", "cross_beams", "end_beams", "bolsters")

# ---------------------------------------------------------------- configuration

Len = Annotated[float, Field(gt=0, le=10.0)]
Thick = Annotated[float, Field(gt=0, le=0.5)]
Frac = Annotated[float, Field(ge=0, le=1)]


class _Cfg(BaseModel):
    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)


class Material(_Cfg):
    """Equivalent homogeneous material of a part."""

    youngs_modulus: Annotated[float, Field(gt=0, le=5e11)]
    poisson_ratio: Annotated[float, Field(ge=0, lt=0.5)]
    density: Annotated[float, Field(ge=0, le=2e4)]


class Panel(Material):
    thickness: Thick


class Shell(_Cfg):
    width: Annotated[float, Field(gt=1.0, le=4.5)]
    floor_top: Annotated[float, Field(gt=0.3, le=2.5)]
    roof_top: Annotated[float, Field(gt=1.5, le=5.5)]


class EndWalls(Panel):
    gangway_width: Annotated[float, Field(ge=0, le=4.0)]
    gangway_height: Annotated[float, Field(ge=0, le=4.0)]


class Partitions(Panel):
    x_positions: list[float]  # X of the partitions (vestibule walls), full cross-section
    passage_width: Annotated[float, Field(ge=0, le=4.0)]
    passage_height: Annotated[float, Field(ge=0, le=4.0)]


class Windows(_Cfg):
    count: Annotated[int, Field(ge=0, le=60)]
    width: Len
    pitch: Len
    sill_height: Len          # above the floor top
    height: Len


class Doors(_Cfg):
    centres: list[float]      # X of the door centres, both sides
    width: Len
    height: Len               # above the floor top


class SoleBars(Material):
    width: Thick
    height: Thick


class LongitudinalBeams(Material):
    y_positions: list[float]
    width: Thick
    height: Thick


class CrossBeams(Material):
    x_positions: list[float]
    width: Thick
    height: Thick


class RoofRibs(Material):
    x_positions: list[float]
    width: Thick
    height: Thick             # below the roof


class EndBeams(Material):
    width: Thick
    height: Thick


class Bolsters(Material):
    width: Annotated[float, Field(gt=0, le=2.0)]
    height: Thick             # below the floor bottom: the air-spring seat is its bottom face


class Brackets(Material):
    size: Thick               # square section


class Mounts(_Cfg):
    secondary_y: Len
    yaw_y: Len
    converter_x: Len
    converter_y: Len
    patch_radius: Annotated[float, Field(gt=0, le=1.0)]


class ConverterBox(_Cfg):
    size: Annotated[list[Annotated[float, Field(gt=0, le=10.0)]], Field(min_length=3, max_length=3)]


class NonStructural(_Cfg):
    floor: Frac
    roof: Frac
    side_walls: Frac
    end_walls: Frac
    underframe: Frac

    @model_validator(mode="after")
    def _sum(self):
        s = self.floor + self.roof + self.side_walls + self.end_walls + self.underframe
        if abs(s - 1.0) > 1e-6:
            raise ValueError(f"@nonstructural@{s:g} (sum of the fractions)@the fractions sum to 1")
        return self


class Mesh(_Cfg):
    longitudinal_size: Annotated[float, Field(gt=0)]
    section_size: Annotated[float, Field(gt=0)]


class Tuning(_Cfg):
    stiffness_factor: Annotated[float, Field(gt=0.1, le=10.0)] = 1.0
    match_bending_frequency: bool = False


class CarbodyConfig(_Cfg):
    """Geometry, materials and mesh of the car-body FE model (SI units).

    The length, pivot distance, mount heights and sensor positions come from
    the vehicle file; see ``models/carbody_fe.toml`` for the meaning of every
    key.
    """

    shell: Shell
    floor: Panel
    roof: Panel
    side_walls: Panel
    end_walls: EndWalls
    partitions: Partitions
    windows: Windows
    doors: Doors
    sole_bars: SoleBars
    longitudinal_beams: LongitudinalBeams
    cross_beams: CrossBeams
    roof_ribs: RoofRibs
    end_beams: EndBeams
    bolsters: Bolsters
    brackets: Brackets
    mounts: Mounts
    converter_box: ConverterBox
    nonstructural: NonStructural
    mesh: Mesh
    tuning: Tuning = Tuning()
    source: str = "<memory>"
    digest: str = ""

    @model_validator(mode="after")
    def _geometry(self):
        s = self
        hw = s.shell.width / 2
        inner_h = s.shell.roof_top - s.roof.thickness - s.shell.floor_top
        checks = [
            (s.shell.floor_top - s.floor.thickness - s.bolsters.height > 0, "bolsters.height",
             s.bolsters.height, f"< shell.floor_top - floor.thickness = "
             f"{s.shell.floor_top - s.floor.thickness:g} m (the air-spring seat stays above rail)"),
            (inner_h > 1.0, "shell.roof_top", s.shell.roof_top,
             f"> shell.floor_top + roof.thickness + 1 m = "
             f"{s.shell.floor_top + s.roof.thickness + 1.0:g} m (an interior height)"),
            (s.side_walls.thickness < hw / 4, "side_walls.thickness", s.side_walls.thickness,
             f"< shell.width/8 = {hw / 4:g} m"),
            (s.sole_bars.width < hw / 2, "sole_bars.width", s.sole_bars.width,
             f"< shell.width/4 = {hw / 2:g} m"),
            (s.sole_bars.width > s.side_walls.thickness, "sole_bars.width", s.sole_bars.width,
             f"> side_walls.thickness = {s.side_walls.thickness:g} m"),
            (s.sole_bars.height >= s.floor.thickness, "sole_bars.height", s.sole_bars.height,
             f">= floor.thickness = {s.floor.thickness:g} m"),
            (s.sole_bars.height < s.shell.floor_top, "sole_bars.height", s.sole_bars.height,
             f"< shell.floor_top = {s.shell.floor_top:g} m"),
            (s.windows.count == 0 or s.windows.width < s.windows.pitch, "windows.width",
             s.windows.width, f"< windows.pitch = {s.windows.pitch:g} m"),
            (s.windows.count == 0 or s.windows.sill_height + s.windows.height < inner_h,
             "windows.height", s.windows.height,
             f"< {inner_h - s.windows.sill_height:g} m (sill_height + height below the roof)"),
            (not s.doors.centres or s.doors.height < inner_h, "doors.height", s.doors.height,
             f"< {inner_h:g} m (below the roof)"),
            (s.end_walls.gangway_width < s.shell.width - 2 * s.side_walls.thickness,
             "end_walls.gangway_width", s.end_walls.gangway_width,
             f"< {s.shell.width - 2 * s.side_walls.thickness:g} m (inside the side walls)"),
            (s.end_walls.gangway_height < inner_h, "end_walls.gangway_height",
             s.end_walls.gangway_height, f"< {inner_h:g} m (below the roof)"),
            (s.mounts.secondary_y < hw, "mounts.secondary_y", s.mounts.secondary_y,
             f"< shell.width/2 = {hw:g} m"),
            (s.mounts.yaw_y + s.brackets.size / 2 <= hw, "mounts.yaw_y", s.mounts.yaw_y,
             f"<= shell.width/2 - brackets.size/2 = {hw - s.brackets.size / 2:g} m"),
            (s.mounts.converter_y < hw - s.sole_bars.width, "mounts.converter_y",
             s.mounts.converter_y,
             f"< shell.width/2 - sole_bars.width = {hw - s.sole_bars.width:g} m"),
            (s.mesh.section_size <= min(s.shell.width, inner_h) / 4, "mesh.section_size",
             s.mesh.section_size, f"<= min(shell.width, interior height)/4 = "
             f"{min(s.shell.width, inner_h) / 4:g} m (at least 4 elements across the section)"),
        ]
        for y in s.longitudinal_beams.y_positions:
            checks.append((abs(y) + s.longitudinal_beams.width / 2 < hw - s.sole_bars.width,
                           "longitudinal_beams.y_positions", y,
                           f"|y| + width/2 < shell.width/2 - sole_bars.width = "
                           f"{hw - s.sole_bars.width:g} m"))
        checks.append((s.roof_ribs.height < inner_h / 4, "roof_ribs.height", s.roof_ribs.height,
                       f"< interior height/4 = {inner_h / 4:g} m"))
        pa = s.partitions
        checks.append((pa.passage_height < inner_h, "partitions.passage_height",
                       pa.passage_height, f"< {inner_h:g} m (below the roof)"))
        checks.append((pa.passage_width < s.shell.width - 2 * s.side_walls.thickness,
                       "partitions.passage_width", pa.passage_width,
                       f"< {s.shell.width - 2 * s.side_walls.thickness:g} m "
                       "(inside the side walls)"))
        for ok, key, value, allowed in checks:
            if not ok:
                raise ValueError(f"@{key}@{value!r}@{allowed}")
        return self


def carbody_config_from_dict(data: dict, source: str = "<memory>") -> CarbodyConfig:
    """Validate a parsed car-body FE dict; raise :class:`SapsInputError` on any problem
    (the same checks and messages as vehicle files: :func:`saps.params.validate_model`)."""
    return validate_model(CarbodyConfig, data, source)


def load_carbody_config(path: str | Path | None = None) -> CarbodyConfig:
    """Load and validate a car-body FE file (TOML).

    Parameters
    ----------
    path : str or Path, optional
        Default ``models/carbody_fe.toml``.

    Returns
    -------
    CarbodyConfig

    Raises
    ------
    SapsInputError
        Naming the file, the key, the value and what is allowed.
    """
    return load_toml_model(CarbodyConfig,
                           Path(path) if path is not None else DEFAULT_CARBODY_CONFIG,
                           "car-body FE file")


# ---------------------------------------------------------------- FE model

@dataclass
class CarbodyFE:
    """A car-body finite-element model (3 translational DOF per node).

    Attributes
    ----------
    nodes : ndarray (n, 3)
        Node positions in the body frame [m].
    elements : ndarray (ne, 8)
        Hex8 connectivity (Abaqus C3D8 corner order); for an imported model
        the first element block.
    M, K : scipy.sparse.csr_matrix (3n, 3n)
        Consistent mass and stiffness, node-major DOF order (x, y, z).
    mounts : dict[str, ndarray]
        Node indices exactly at the mount points (see :data:`MOUNT_NAMES`).
    mount_patches : dict[str, list[ndarray]]
        Per mount point, the face nodes within ``mounts.patch_radius``.
    mass : float
        Total mass in M [kg].
    cg : ndarray (3,)
        Centre of gravity [m].
    inertia : ndarray (3, 3)
        Inertia tensor about the centre of gravity [kg m^2].
    fem : exudyn.FEM.FEMinterface
        Filled with nodes, elements, surface, mass and stiffness matrices and
        node sets named after the mounts.
    """

    nodes: np.ndarray
    elements: np.ndarray
    M: sp.csr_matrix
    K: sp.csr_matrix
    mounts: dict
    mount_patches: dict
    mass: float
    cg: np.ndarray
    inertia: np.ndarray
    fem: object
    element_group: np.ndarray | None = None
    element_youngs_modulus: np.ndarray | None = None
    element_density: np.ndarray | None = None
    converter: str = "none"
    source: str = "saps box mesh"
    info: dict = field(default_factory=dict)

    @property
    def n_dof(self) -> int:
        return 3 * self.nodes.shape[0]


def _err(cfg, key, value, allowed, message="value is not allowed"):
    return SapsInputError(message, source=cfg.source, key=key, value=value, allowed=allowed)


def _layout(params: VehicleParams, cfg: CarbodyConfig) -> dict:
    """All heights and positions of the model, checked against the vehicle."""
    c = params.carbody
    L, Lt = c.length, c.half_pivot_distance
    hw = cfg.shell.width / 2
    z_ft = cfg.shell.floor_top
    z_fb = z_ft - cfg.floor.thickness
    z_rt = cfg.shell.roof_top
    z_rb = z_rt - cfg.roof.thickness
    z_seat = z_fb - cfg.bolsters.height
    s2 = cfg.brackets.size / 2
    lay = dict(L=L, Lt=Lt, hw=hw, z_ft=z_ft, z_fb=z_fb, z_rt=z_rt, z_rb=z_rb, z_seat=z_seat,
               z_sb=z_ft - cfg.sole_bars.height, s2=s2,
               h_t=params.traction_link.height, h_y=params.yaw_damper.height)
    src_v = params.source
    for key, h in (("traction_link.height", lay["h_t"]), ("yaw_damper.height", lay["h_y"])):
        if not h < z_seat - cfg.brackets.size:
            raise SapsInputError("the bracket would not reach down to it", source=src_v, key=key,
                                 value=h, allowed=f"< air-spring seat height - brackets.size = "
                                 f"{z_seat - cfg.brackets.size:g} m ({cfg.source})")
    if not Lt + cfg.bolsters.width / 2 < L / 2 - cfg.end_walls.thickness - cfg.end_beams.width:
        raise _err(cfg, "bolsters.width", cfg.bolsters.width,
                   f"< {2 * (L / 2 - cfg.end_walls.thickness - cfg.end_beams.width - Lt):g} m "
                   "(the bolsters must lie inside the end beams)")
    if not cfg.brackets.size < cfg.bolsters.width:
        raise _err(cfg, "brackets.size", cfg.brackets.size,
                   f"< bolsters.width = {cfg.bolsters.width:g} m")
    if params.converter.height >= z_fb:
        raise SapsInputError("the converter hangs under the floor", source=src_v,
                             key="converter.height", value=params.converter.height,
                             allowed=f"< floor bottom = {z_fb:g} m ({cfg.source})")
    if not cfg.mounts.converter_x + cfg.mounts.patch_radius < Lt - cfg.bolsters.width / 2:
        raise _err(cfg, "mounts.converter_x", cfg.mounts.converter_x,
                   f"< {Lt - cfg.bolsters.width / 2 - cfg.mounts.patch_radius:g} m "
                   "(between the bolsters)")
    if cfg.mesh.longitudinal_size > L / 10:
        raise _err(cfg, "mesh.longitudinal_size", cfg.mesh.longitudinal_size,
                   f"<= carbody.length/10 = {L / 10:g} m (at least 10 elements along the body)",
                   "mesh size larger than allowed")
    w = cfg.windows
    if w.count:
        half = (w.count - 1) / 2 * w.pitch + w.width / 2
        if half >= L / 2 - cfg.end_walls.thickness:
            raise _err(cfg, "windows.count", w.count,
                       f"windows spanning < carbody.length = {L:g} m (now {2 * half:g} m)")
    for xc in cfg.doors.centres:
        if abs(xc) + cfg.doors.width / 2 >= L / 2 - cfg.end_walls.thickness:
            raise _err(cfg, "doors.centres", xc,
                       f"|X| + width/2 < {L / 2 - cfg.end_walls.thickness:g} m")
    for xc in cfg.partitions.x_positions:
        if abs(xc) + cfg.partitions.thickness / 2 >= L / 2 - cfg.end_walls.thickness:
            raise _err(cfg, "partitions.x_positions", xc,
                       f"|X| + thickness/2 < {L / 2 - cfg.end_walls.thickness:g} m")
    for sec in ("cross_beams", "roof_ribs"):
        part = getattr(cfg, sec)
        for xc in part.x_positions:
            if abs(xc) + part.width / 2 >= L / 2 - cfg.end_walls.thickness:
                raise _err(cfg, f"{sec}.x_positions", xc,
                           f"|X| + width/2 < {L / 2 - cfg.end_walls.thickness:g} m")
    return lay


def _windows_x(cfg):
    w = cfg.windows
    return [(i - (w.count - 1) / 2) * w.pitch for i in range(w.count)]


def _mesh_operations(params, cfg, lay):
    """Grid lines and box operations of the car-body mesh."""
    L, Lt, hw = lay["L"], lay["Lt"], lay["hw"]
    z_ft, z_fb, z_rt, z_rb, z_seat, z_sb = (lay[k] for k in ("z_ft", "z_fb", "z_rt", "z_rb",
                                                             "z_seat", "z_sb"))
    s2, h_t, h_y = lay["s2"], lay["h_t"], lay["h_y"]
    tw, te = cfg.side_walls.thickness, cfg.end_walls.thickness
    sbw = cfg.sole_bars.width
    m = cfg.mounts
    X = [-L / 2, L / 2, 0.0]
    Y = [-hw, hw, 0.0]
    Z = [z_ft, z_fb, z_rt, z_rb, z_seat, z_sb, h_t, h_y]
    ops = []

    def add(box, group):
        ops.append(("add", box, _G[group]))

    # underframe below the floor (added first: the sole bars override the bolster ends)
    for sx in (1, -1):
        xb = sx * Lt
        bw = cfg.bolsters.width / 2
        add((xb - bw, xb + bw, -hw, hw, z_seat, z_fb), "bolsters")
        X += [xb - bw, xb + bw, xb, xb - s2, xb + s2]
    eb = cfg.end_beams
    add((L / 2 - te - eb.width, L / 2, -hw, hw, z_fb - eb.height, z_fb), "end_beams")
    add((-L / 2, -L / 2 + te + eb.width, -hw, hw, z_fb - eb.height, z_fb), "end_beams")
    X += [L / 2 - te - eb.width, -L / 2 + te + eb.width]
    Z += [z_fb - eb.height]
    cb = cfg.cross_beams
    for xc in cb.x_positions:
        add((xc - cb.width / 2, xc + cb.width / 2, -hw, hw, z_fb - cb.height, z_fb), "cross_beams")
        X += [xc - cb.width / 2, xc + cb.width / 2]
    if cb.x_positions:
        Z += [z_fb - cb.height]
    lb = cfg.longitudinal_beams
    for yc in lb.y_positions:
        add((-L / 2, L / 2, yc - lb.width / 2, yc + lb.width / 2, z_fb - lb.height, z_fb),
            "longitudinal_beams")
        Y += [yc - lb.width / 2, yc + lb.width / 2]
    if lb.y_positions:
        Z += [z_fb - lb.height]
    # shell
    add((-L / 2, L / 2, -hw, hw, z_fb, z_ft), "floor")
    add((-L / 2, L / 2, -hw, hw, z_rb, z_rt), "roof")
    rr = cfg.roof_ribs
    for xc in rr.x_positions:
        add((xc - rr.width / 2, xc + rr.width / 2, -hw, hw, z_rb - rr.height, z_rb), "roof_ribs")
        X += [xc - rr.width / 2, xc + rr.width / 2]
    if rr.x_positions:
        Z += [z_rb - rr.height]
    for sy in (1, -1):
        y0, y1 = sorted((sy * hw, sy * (hw - tw)))
        add((-L / 2, L / 2, y0, y1, z_ft, z_rt), "side_walls")
        y0, y1 = sorted((sy * hw, sy * (hw - sbw)))
        add((-L / 2, L / 2, y0, y1, z_sb, z_ft), "sole_bars")
        Y += [sy * (hw - tw), sy * (hw - sbw)]
    for sx in (1, -1):
        x0, x1 = sorted((sx * L / 2, sx * (L / 2 - te)))
        add((x0, x1, -hw + tw, hw - tw, z_ft, z_rb), "end_walls")
        X += [sx * (L / 2 - te)]
    ew = cfg.end_walls
    if ew.gangway_width > 0 and ew.gangway_height > 0:
        for sx in (1, -1):
            x0, x1 = sorted((sx * L / 2, sx * (L / 2 - te)))
            ops.append(("cut", (x0, x1, -ew.gangway_width / 2, ew.gangway_width / 2,
                                z_ft, z_ft + ew.gangway_height), [_G["end_walls"]]))
        Y += [-ew.gangway_width / 2, ew.gangway_width / 2]
        Z += [z_ft + ew.gangway_height]
    pa = cfg.partitions
    for xc in pa.x_positions:
        add((xc - pa.thickness / 2, xc + pa.thickness / 2, -hw + tw, hw - tw, z_ft, z_rb),
            "partitions")
        X += [xc - pa.thickness / 2, xc + pa.thickness / 2]
        if pa.passage_width > 0 and pa.passage_height > 0:
            ops.append(("cut", (xc - pa.thickness / 2, xc + pa.thickness / 2,
                                -pa.passage_width / 2, pa.passage_width / 2, z_ft,
                                z_ft + pa.passage_height), [_G["partitions"]]))
    if pa.x_positions and pa.passage_width > 0 and pa.passage_height > 0:
        Y += [-pa.passage_width / 2, pa.passage_width / 2]
        Z += [z_ft + pa.passage_height]
    walls = [_G["side_walls"]]
    w = cfg.windows
    for xc in _windows_x(cfg):
        ops.append(("cut", (xc - w.width / 2, xc + w.width / 2, -hw, hw, z_ft + w.sill_height,
                            z_ft + w.sill_height + w.height), walls))
        X += [xc - w.width / 2, xc + w.width / 2]
    if w.count:
        Z += [z_ft + w.sill_height, z_ft + w.sill_height + w.height]
    d = cfg.doors
    for xc in d.centres:
        ops.append(("cut", (xc - d.width / 2, xc + d.width / 2, -hw, hw, z_ft, z_ft + d.height),
                    walls))
        X += [xc - d.width / 2, xc + d.width / 2]
    if d.centres:
        Z += [z_ft + d.height]
    # brackets to the traction links and yaw dampers
    for sx in (1, -1):
        xb = sx * Lt
        add((xb - s2, xb + s2, -s2, s2, h_t, z_seat), "brackets")
        for sy in (1, -1):
            yb = sy * m.yaw_y
            add((xb - s2, xb + s2, yb - s2, yb + s2, h_y, z_seat), "brackets")
    Y += [-s2, s2]
    for sy in (1, -1):
        Y += [sy * m.yaw_y, sy * (m.yaw_y - s2), sy * (m.yaw_y + s2), sy * m.secondary_y,
              sy * m.converter_y]
    X += [m.converter_x, -m.converter_x] + list(params.sensors.carbody_positions)
    return X, Y, Z, ops


def _mount_points(params, cfg, lay, z_conv):
    Lt = lay["Lt"]
    m = cfg.mounts
    zs = lay["z_seat"]
    fr, ce, re_ = params.sensors.carbody_positions
    pts = {}
    for i, sx in ((1, 1), (2, -1)):
        X = sx * Lt
        pts[f"secondary_{i}"] = [(X, m.secondary_y, zs), (X, -m.secondary_y, zs)]
        pts[f"traction_{i}"] = [(X, 0.0, lay["h_t"])]
        pts[f"yaw_{i}"] = [(X, m.yaw_y, lay["h_y"]), (X, -m.yaw_y, lay["h_y"])]
    cx, cy = m.converter_x, m.converter_y
    pts["converter"] = [(cx, cy, z_conv), (cx, -cy, z_conv), (-cx, cy, z_conv), (-cx, -cy, z_conv)]
    pts["floor_front"] = [(fr, 0.0, lay["z_ft"])]
    pts["floor_centre"] = [(ce, 0.0, lay["z_ft"])]
    pts["floor_rear"] = [(re_, 0.0, lay["z_ft"])]
    return pts


def _patch(nodes, point, radius, face_z, tol=1e-7):
    """Nodes on the horizontal face z = face_z within ``radius`` of ``point``."""
    d = np.hypot(nodes[:, 0] - point[0], nodes[:, 1] - point[1])
    return np.flatnonzero((np.abs(nodes[:, 2] - face_z) < tol) & (d <= radius + tol))


def _make_fem(nodes, hexes, M, K, mounts, surface_trigs, source):
    from exudyn.FEM import FEMinterface

    fem = FEMinterface()
    fem.nodes = {"Position": np.asarray(nodes, dtype=float)}
    fem.elements = [{"Name": "carbody", "Hex8": np.asarray(hexes)}]
    fem.massMatrix = M
    fem.stiffnessMatrix = K
    fem.surface = [{"Name": "carbody", "Trigs": np.asarray(surface_trigs)}]
    fem.nodeSets = [{"Name": k, "NodeNumbers": np.asarray(v),
                     "NodeWeights": np.full(len(v), 1.0 / len(v))} for k, v in mounts.items()]
    fem.metaData = {"source": source}
    return fem


def build_carbody_fe(params: VehicleParams, config: CarbodyConfig | None = None,
                     converter: Literal["none", "rigid"] = "none") -> CarbodyFE:
    """Mesh and assemble the car-body FE model.

    Parameters
    ----------
    params : VehicleParams
        The vehicle (length, pivot distance, mount heights, masses, sensors).
    config : CarbodyConfig, optional
        Geometry, materials and mesh; default :func:`load_carbody_config`.
    converter : {"none", "rigid"}
        ``"rigid"`` adds the converter box (``converter.mass`` at
        ``converter.height``, box inertia of ``converter_box.size``) as a rigid
        mass on its 4 hanger nodes, as the 7-DOF models lump it in; no
        stiffness is added.

    Returns
    -------
    CarbodyFE
        Bare structure mass is exactly ``carbody.mass - converter.mass``
        (plus ``converter.mass`` with ``converter="rigid"``).
    """
    if converter not in ("none", "rigid"):
        raise SapsInputError("unknown converter option", key="converter", value=converter,
                             allowed="'none' or 'rigid'")
    cfg = config if config is not None else load_carbody_config()
    lay = _layout(params, cfg)
    X, Y, Z, ops = _mesh_operations(params, cfg, lay)
    xs = _fe.grid_lines(X, cfg.mesh.longitudinal_size)
    ys = _fe.grid_lines(Y, cfg.mesh.section_size)
    zs = _fe.grid_lines(Z, cfg.mesh.section_size)
    mesh = _fe.box_mesh(xs, ys, zs, ops)
    nodes, hexes, group = mesh.nodes, mesh.hexes, mesh.group
    ne = hexes.shape[0]

    # materials per element, with the non-structural mass smeared in
    parts = {g: getattr(cfg, g) for g in GROUPS}
    E = cfg.tuning.stiffness_factor * np.array(
        [parts[GROUPS[g]].youngs_modulus for g in range(len(GROUPS))])[group]
    nu = np.array([parts[GROUPS[g]].poisson_ratio for g in range(len(GROUPS))])[group]
    rho = np.array([parts[GROUPS[g]].density for g in range(len(GROUPS))])[group]
    vol = _fe.hex8_volumes(nodes[hexes])
    m_struct = float(np.sum(rho * vol))
    m_bare = params.carbody.mass - params.converter.mass
    m_ns = m_bare - m_struct
    if m_ns < 0:
        raise _err(cfg, "<part>.density", f"{m_struct:.0f} kg of structure",
                   f"<= carbody.mass - converter.mass = {m_bare:.0f} kg "
                   f"(lower the equivalent densities; vehicle file {params.source})",
                   "the structure is heavier than the bare car-body")
    ns = cfg.nonstructural
    smear = {"floor": ns.floor, "roof": ns.roof, "side_walls": ns.side_walls,
             "end_walls": ns.end_walls}
    _ends = ("end_walls", "partitions")
    rho_total = rho.copy()
    for name, frac in list(smear.items()) + [("underframe", ns.underframe)]:
        members = {"underframe": _UNDERFRAME, "end_walls": _ends}.get(name, (name,))
        sel = np.isin(group, [_G[g] for g in members])
        if frac > 0:
            v = vol[sel].sum()
            if v <= 0:
                raise _err(cfg, f"nonstructural.{name}", frac, "0 (this part has no elements)")
            rho_total[sel] += frac * m_ns / v
    t0 = time.perf_counter()
    K, M = _fe.assemble(nodes, hexes, E, nu, rho_total)
    t_asm = time.perf_counter() - t0

    # mounts: nodes exactly at the points
    conv_col = (np.abs(nodes[:, 0] - cfg.mounts.converter_x) < 1e-7) & \
               (np.abs(nodes[:, 1] - cfg.mounts.converter_y) < 1e-7)
    z_conv = float(nodes[conv_col, 2].min())
    if params.converter.height >= z_conv:
        raise SapsInputError("the converter hangs below its hangers", source=params.source,
                             key="converter.height", value=params.converter.height,
                             allowed=f"< hanger height {z_conv:g} m ({cfg.source})")
    pts = _mount_points(params, cfg, lay, z_conv)
    mounts, patches = {}, {}
    for name in MOUNT_NAMES:
        plist = pts[name]
        idx = []
        for p in plist:
            k = mesh.node_at(p)
            if k < 0:   # cannot happen: the grid has lines through every mount point
                raise RuntimeError(f"no node at mount {name} {p}")
            idx.append(k)
        mounts[name] = np.array(idx, dtype=np.int64)
        if name.startswith(("traction", "yaw")):
            r = lay["s2"] * np.sqrt(2.0)        # the whole bracket end face
        elif name.startswith("floor"):
            r = 0.0
        else:
            r = cfg.mounts.patch_radius
        patches[name] = [_patch(nodes, p, r, p[2]) for p in plist]

    if converter == "rigid":
        M = _add_rigid_converter(M, nodes, mounts["converter"], params, cfg)
    mass, cg, inertia = _fe.mass_properties(nodes, M)
    trigs = _fe.quads_to_trigs(_fe.boundary_faces(hexes))
    fem = _make_fem(nodes, hexes, M, K, mounts, trigs, "saps.detailed.carbody box mesh")
    info = dict(n_nodes=int(nodes.shape[0]), n_elements=int(ne), n_dof=int(3 * nodes.shape[0]),
                structural_mass=m_struct, nonstructural_mass=m_ns, assembly_time=t_asm,
                converter_hanger_height=z_conv, grid_lines=[len(xs), len(ys), len(zs)],
                air_spring_seat_height=lay["z_seat"])
    return CarbodyFE(nodes=nodes, elements=hexes, M=M, K=K, mounts=mounts,
                     mount_patches=patches, mass=mass, cg=cg, inertia=inertia, fem=fem,
                     element_group=group, element_youngs_modulus=E, element_density=rho_total,
                     converter=converter, info=info)


def _converter_inertia(params, cfg):
    a, b, c = cfg.converter_box.size
    m = params.converter.mass
    return np.diag([m * (b * b + c * c), m * (a * a + c * c), m * (a * a + b * b)]) / 12.0


def _add_rigid_converter(M, nodes, hangers, params, cfg):
    cg = np.array([0.0, 0.0, params.converter.height])
    A = _fe.rigid_mass_matrix(nodes[hangers], params.converter.mass, cg,
                              _converter_inertia(params, cfg))
    dofs = (3 * hangers[:, None] + np.arange(3)).ravel()
    r, c = np.meshgrid(dofs, dofs, indexing="ij")
    add = sp.csr_matrix((A.ravel(), (r.ravel(), c.ravel())), shape=M.shape)
    return (M + add).tocsr()


# ---------------------------------------------------------------- eigen solver

def _v0(n):
    return np.random.default_rng(12345).standard_normal(n)


def _factor(K, M, shift):
    A = (K - shift * M).tocsc()
    lu = spla.splu(A, permc_spec="MMD_ATA", options={"SymmetricMode": True})
    return spla.LinearOperator(K.shape, matvec=lu.solve, matmat=lu.solve, dtype=float)


def solve_modes(K, M, n_modes=None, f_max=30.0, n_rigid=6, shift_hz=1.0):
    """Lowest modes of the generalised problem K phi = omega^2 M phi.

    Shift-invert Lanczos (ARPACK) about a small negative shift
    ``-(2 pi shift_hz)^2``, so ``K - shift M`` is positive definite even for
    a free-free K (a zero shift would factorise a singular matrix).

    Parameters
    ----------
    K, M : sparse (N, N)
    n_modes : int, optional
        Number of flexible modes; ``None`` gives all modes up to ``f_max``.
    f_max : float
        Cut-off [Hz] when ``n_modes`` is None.
    n_rigid : int
        Number of rigid-body modes to expect and drop (6 free-free, 0 if
        the model is supported).

    Returns
    -------
    eigenvalues : ndarray (m,)
        omega^2 of the flexible modes [rad^2/s^2], ascending.
    modes : ndarray (N, m)
        M-orthonormal mode shapes.
    rigid_eigenvalues : ndarray (n_rigid,)
    """
    N = K.shape[0]
    shift = -(2 * np.pi * shift_hz) ** 2
    op = _factor(K, M, shift)
    # each restart of ARPACK costs as much as the first run; 12 flexible modes
    # cover the default car-body up to 30 Hz (10-11 modes)
    k = (n_modes if n_modes is not None else 12) + n_rigid
    while True:
        k = min(k, N - 2)
        ncv = min(N - 1, max(3 * k, 30))
        vals, vecs = spla.eigsh(K, k=k, M=M, sigma=shift, OPinv=op, which="LM", v0=_v0(N),
                                ncv=ncv, tol=1e-10)
        order = np.argsort(vals)
        vals, vecs = vals[order], vecs[:, order]
        f = np.sqrt(np.abs(vals)) / (2 * np.pi)
        if n_modes is not None or f[-1] > f_max or k >= N - 2:
            break
        k = int(1.6 * k)
    rigid, vals, vecs = vals[:n_rigid], vals[n_rigid:], vecs[:, n_rigid:]
    if n_modes is None:
        keep = np.sqrt(np.abs(vals)) / (2 * np.pi) <= f_max
        vals, vecs = vals[keep], vecs[:, keep]
    return np.abs(vals), vecs, rigid


# ---------------------------------------------------------------- classification

@dataclass
class ModeInfo:
    """Classification of one mode.

    Attributes
    ----------
    index : int
        Position in the mode basis.
    frequency : float
        [Hz]
    label : str
        ``"vertical bending 1"``, ``"torsion 1"``, ``"lateral bending 1"``,
        ``"breathing"``, ``"breathing (racking)"`` (a y-antisymmetric
        distortion: the roof sways against the floor), ``"local (roof)"``,
        ``"longitudinal"`` (orders count the nodal points of the section motion
        along x).
    kind : str
        The label without the order.
    fractions : dict
        Shares of the modal kinetic energy: ``vertical`` (section heave and
        pitch), ``lateral`` (sway and yaw), ``torsion`` (roll of the
        sections), ``longitudinal`` and ``distortion`` (deformation of the
        cross-sections); they sum to 1.
    participation : float
        Fraction of nodes that take part (inverse participation ratio of the
        nodal kinetic energy, 1 = uniform): small for local modes.
    symmetry : str
        ``"symmetric"`` or ``"antisymmetric"`` about X = 0 for beam-like
        modes (of the dominant section motion); ``"y-symmetric"`` or
        ``"y-antisymmetric"`` (about y = 0) for breathing modes of a
        mirror-symmetric mesh; else ``""``.
    region : str
        The part holding most of the kinetic energy (e.g. ``"roof"``), when
        the model has named parts.
    """

    index: int
    frequency: float
    label: str
    kind: str
    fractions: dict
    participation: float
    symmetry: str = ""
    region: str = ""

    def to_json(self) -> dict:
        return {"index": self.index, "frequency": self.frequency, "label": self.label,
                "kind": self.kind, "fractions": self.fractions,
                "participation": self.participation, "symmetry": self.symmetry,
                "region": self.region}

    @classmethod
    def from_json(cls, d: dict) -> "ModeInfo":
        return cls(**d)


def nodal_masses(M, n_nodes):
    """Lumped nodal masses (row sums of M per node), (n,)."""
    return np.asarray(M.sum(axis=1)).ravel().reshape(n_nodes, 3).mean(axis=1)


def _slices(x, max_slices=400, tol=1e-6):
    """Group node indices by their x: exact planes for a structured mesh,
    else equal-width bins."""
    ux, inv = np.unique(np.round(x / tol).astype(np.int64), return_inverse=True)
    if ux.size <= max_slices:
        return [np.flatnonzero(inv == i) for i in range(ux.size)], ux * tol
    edges = np.linspace(x.min(), x.max(), 81)
    b = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, 79)
    out = [np.flatnonzero(b == i) for i in range(80)]
    keep = [i for i in range(80) if out[i].size >= 3]
    return [out[i] for i in keep], 0.5 * (edges[:-1] + edges[1:])[keep]


def _section_fit(nodes, w, idx, U):
    """Mass-weighted rigid-section fit of the displacements U (k, 3, m) of
    the nodes idx.  Returns centroid (3,), parameters P (6, m) about the
    centroid (t_x, t_y, t_z, rot_x, rot_y, rot_z) and the rigid part."""
    ww = w[idx]
    c = (ww[:, None] * nodes[idx]).sum(0) / ww.sum()
    G = _fe.rigid_body_modes(nodes[idx], origin=c).reshape(idx.size, 3, 6)
    A = np.einsum("k,kia,kib->ab", ww, G, G)
    b = np.einsum("k,kia,kim->am", ww, G, U)
    P = np.linalg.lstsq(A, b, rcond=1e-10)[0]
    return c, P, G


def _mirror_pairs(nodes, tol=1e-6):
    """Index pairs (i, j) of nodes mirrored about the plane y = 0, or None if
    the mesh is not mirror-symmetric."""
    n = nodes.shape[0]
    key = np.round(nodes / tol).astype(np.int64)
    _, inv = np.unique(np.vstack([key, key * np.array([1, -1, 1])]), axis=0,
                       return_inverse=True)
    inv = inv.ravel()
    lookup = np.full(inv.max() + 1, -1)
    lookup[inv[:n]] = np.arange(n)
    j = lookup[inv[n:]]
    hit = j >= 0
    if hit.mean() < 0.99:
        return None
    return np.flatnonzero(hit), j[hit]


def _sign_changes(v, rel=0.05):
    big = np.abs(v) > rel * np.abs(v).max()
    s = np.sign(v[big])
    return int(np.count_nonzero(s[1:] != s[:-1]))


def classify_modes(nodes, modes, M=None, masses=None, frequencies=None, exclude=None,
                   local_threshold=0.1, regions=None):
    """Classify car-body mode shapes from the motion of their cross-sections.

    Each cross-section (nodes at one x) is fitted, mass-weighted, by a rigid
    section motion; its parts give the energy shares ``vertical`` (heave
    t_z and pitch rot_y, i.e. u_x linear in z), ``lateral`` (t_y, rot_z),
    ``torsion`` (rot_x) and ``longitudinal`` (t_x); the residual is the
    ``distortion`` of the sections.  The label is the largest share; a
    distortion mode is ``"local"`` when few nodes take part
    (participation < ``local_threshold``), else ``"breathing"``.

    Parameters
    ----------
    nodes : ndarray (n, 3)
    modes : ndarray (3n, m)
    M : sparse (3n, 3n), optional
        For the nodal masses (or give ``masses``).
    masses : ndarray (n,), optional
    frequencies : ndarray (m,), optional
    exclude : ndarray of bool (n,), optional
        Nodes left out of the section fits (e.g. brackets).
    local_threshold : float
    regions : dict[str, ndarray of bool (n,)], optional
        Named node sets; the one with the largest energy share of a mode is
        its ``region`` (``"local (roof)"``).

    Returns
    -------
    list of ModeInfo
    """
    n = nodes.shape[0]
    w = masses if masses is not None else nodal_masses(M, n)
    w = np.maximum(np.asarray(w, dtype=float), 0.0)
    U = np.asarray(modes).reshape(n, 3, -1)
    m = U.shape[2]
    sel = np.ones(n, bool) if exclude is None else ~np.asarray(exclude)
    slices, xs = _slices(nodes[sel, 0])
    base = np.flatnonzero(sel)
    e = {k: np.zeros(m) for k in ("vertical", "lateral", "torsion", "longitudinal",
                                  "distortion")}
    prof = {k: np.zeros((len(slices), m)) for k in ("tz", "ty", "rx", "tx")}
    parts_idx = {"longitudinal": [0], "lateral": [1, 5], "vertical": [2, 4], "torsion": [3]}
    for s, loc in enumerate(slices):
        idx = base[loc]
        c, P, G = _section_fit(nodes, w, idx, U[idx])
        rigid = np.einsum("kia,am->kim", G, P)
        ww = w[idx][:, None]
        for name, cols in parts_idx.items():
            part = np.einsum("kia,am->kim", G[:, :, cols], P[cols])
            e[name] += (ww * (part ** 2).sum(1)).sum(0)
        e["distortion"] += (ww * ((U[idx] - rigid) ** 2).sum(1)).sum(0)
        prof["tz"][s], prof["ty"][s], prof["rx"][s], prof["tx"][s] = P[2], P[1], P[3], P[0]
    mirror = _mirror_pairs(nodes)
    en = w[:, None] * (U ** 2).sum(1)                 # nodal kinetic energy (n, m)
    pr = en.sum(0) ** 2 / (n * (en ** 2).sum(0) + 1e-300)
    total = sum(e.values()) + 1e-300
    out = []
    names = {"vertical": ("vertical bending", "tz", 1), "lateral": ("lateral bending", "ty", 1),
             "torsion": ("torsion", "rx", 0), "longitudinal": ("longitudinal", "tx", 0)}
    for j in range(m):
        fr = {k: float(v[j] / total[j]) for k, v in e.items()}
        kind = max(fr, key=fr.get)
        sym = ""
        if kind == "distortion":
            kind = "local" if pr[j] < local_threshold else "breathing"
            label = kind
            if kind == "breathing" and mirror is not None:
                a, b = U[mirror[0], :, j], U[mirror[1], :, j] * np.array([1.0, -1.0, 1.0])
                ww = w[mirror[0]][:, None]
                sym = "y-symmetric" if (ww * (a - b) ** 2).sum() < (ww * (a + b) ** 2).sum() \
                    else "y-antisymmetric"
                if sym == "y-antisymmetric":
                    label = "breathing (racking)"
        else:
            text, key, offset = names[kind]
            p = prof[key][:, j]
            order = max(_sign_changes(p) - offset, 0) if kind != "longitudinal" else 0
            kind = text
            label = f"{text} {order}" if kind != "longitudinal" else text
            rev = p[::-1]
            sym = "symmetric" if np.abs(p - rev).sum() < np.abs(p + rev).sum() else "antisymmetric"
        region = ""
        if regions:
            share = {r: float(en[mask, j].sum()) for r, mask in regions.items()}
            region = max(share, key=share.get)
            if kind == "local" and share[region] > 0.5 * en[:, j].sum():
                label = f"{kind} ({region})"
        f = float(frequencies[j]) if frequencies is not None else float("nan")
        out.append(ModeInfo(index=j, frequency=f, label=label, kind=kind, fractions=fr,
                            participation=float(pr[j]), symmetry=sym, region=region))
    return out


# ---------------------------------------------------------------- neutral axis

def section_properties(fe: CarbodyFE, X: float = 0.0, groups=LONGITUDINAL_GROUPS) -> dict:
    """Bending section properties of the box mesh at the plane x = X.

    Sums over the elements cut by the plane that carry longitudinal stress
    (``groups``; cross beams, bolsters and brackets do not):
    ``EA = sum E dy dz``, neutral axis ``z_n = sum E A z / EA`` and
    ``EI = sum E (A (z - z_n)^2 + dy dz^3 / 12)`` about the y axis.

    Returns
    -------
    dict with ``EA`` [N], ``EI`` [N m^2], ``neutral_axis_height`` [m],
    ``area`` [m^2], ``X``.
    """
    if fe.element_group is None:
        raise SapsInputError("section properties need a saps box mesh", key="fe",
                             value=fe.source)
    P = fe.nodes[fe.elements]
    lo, hi = P[:, :, 0].min(1), P[:, :, 0].max(1)
    sel = (lo <= X + 1e-9) & (hi > X + 1e-9) & np.isin(fe.element_group,
                                                     [_G[g] for g in groups])
    if not sel.any():
        raise SapsInputError("no element is cut by the plane", key="X", value=X)
    dy = np.ptp(P[sel, :, 1], axis=1)
    dz = np.ptp(P[sel, :, 2], axis=1)
    zc = P[sel, :, 2].mean(1)
    E = fe.element_youngs_modulus[sel]
    A = dy * dz
    EA = float(np.sum(E * A))
    zn = float(np.sum(E * A * zc) / EA)
    EI = float(np.sum(E * (A * (zc - zn) ** 2 + dy * dz ** 3 / 12)))
    return {"X": float(X), "EA": EA, "EI": EI, "neutral_axis_height": zn,
            "area": float(A.sum())}


def neutral_axis_from_mode(nodes, mode, masses, X, exclude=None, tol=1e-6):
    """Height where the longitudinal displacement of a section changes sign.

    Fits ``u_x = a + b_z (z - z_c) + b_y (y - y_c)`` (mass-weighted least
    squares) over the nodes of the cross-section x = X (within ``tol``;
    for an unstructured mesh give a larger ``tol``) and returns
    ``z_c - a / b_z``.

    Parameters
    ----------
    nodes : ndarray (n, 3)
    mode : ndarray (3n,)
    masses : ndarray (n,)
    X : float
    exclude : ndarray of bool (n,), optional
        Nodes not part of the section (brackets).
    """
    sel = np.abs(nodes[:, 0] - X) <= tol
    if exclude is not None:
        sel &= ~exclude
    idx = np.flatnonzero(sel)
    if idx.size < 3:
        raise SapsInputError("too few nodes in the section", key="X", value=X)
    w = masses[idx]
    ux = np.asarray(mode).reshape(-1, 3)[idx, 0]
    c = (w[:, None] * nodes[idx]).sum(0) / w.sum()
    A = np.column_stack([np.ones(idx.size), nodes[idx, 2] - c[2], nodes[idx, 1] - c[1]])
    sw = np.sqrt(w)
    a, bz, _ = np.linalg.lstsq(A * sw[:, None], ux * sw, rcond=None)[0]
    return float(c[2] - a / bz)


def neutral_axis_from_mounts(nodes, mode, mounts, floor_nodes_x, Lt):
    """Effective neutral-axis height seen at the traction-link and yaw-damper
    mounts, as the paper identifies H_cb (Eq. 1): ``u_x(mount) =
    (H - h) dw/dX`` with the slope ``dw/dX`` of the floor centre line at the
    pivot (central difference).  Returns the least-squares H over the mounts
    of both bogies."""
    U = np.asarray(mode).reshape(-1, 3)
    xs, ws = floor_nodes_x
    num = den = 0.0
    for name, X in (("traction_1", Lt), ("yaw_1", Lt), ("traction_2", -Lt), ("yaw_2", -Lt)):
        slope = np.interp(X, xs, np.gradient(ws, xs))
        for k in mounts[name]:
            h = nodes[k, 2]
            # u = (H - h) s  ->  H s = u + h s
            num += slope * (U[k, 0] + h * slope)
            den += slope * slope
    return float(num / den)


# ---------------------------------------------------------------- modes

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


def default_cache_dir() -> Path:
    """``$SAPS_CACHE/carbody`` if SAPS_CACHE is set, else ``~/.cache/saps/carbody``."""
    root = os.environ.get("SAPS_CACHE")
    base = Path(root).expanduser() if root else Path.home() / ".cache" / "saps"
    return base / "carbody"


def _vehicle_values(params: VehicleParams, cfg: CarbodyConfig | None) -> dict:
    c = params.carbody
    d = {"length": c.length, "half_pivot_distance": c.half_pivot_distance, "mass": c.mass,
         "converter_mass": params.converter.mass, "converter_height": params.converter.height,
         "traction_link_height": params.traction_link.height,
         "yaw_damper_height": params.yaw_damper.height,
         "sensors": list(params.sensors.carbody_positions)}
    if cfg is not None and cfg.tuning.match_bending_frequency:
        d["bending_frequency"] = c.bending_frequency
    return d


def _hash(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=float).encode()).hexdigest()


def _fe_digest(fe: CarbodyFE) -> str:
    h = hashlib.sha256()
    for a in (fe.nodes, fe.M.data, fe.M.indices, fe.K.data, fe.K.indices):
        h.update(np.ascontiguousarray(a).tobytes())
    for k in sorted(fe.mounts):
        h.update(k.encode() + np.asarray(fe.mounts[k]).tobytes())
        for p in fe.mount_patches.get(k, []):
            h.update(np.asarray(p).tobytes())
    return h.hexdigest()


def _bare_masses(fe: CarbodyFE, M_bare=None):
    return nodal_masses(M_bare if M_bare is not None else fe.M, fe.nodes.shape[0])


def _bracket_nodes(fe: CarbodyFE):
    exc = np.zeros(fe.nodes.shape[0], bool)
    if fe.element_group is not None:
        exc[np.unique(fe.elements[fe.element_group == _G["brackets"]])] = True
    return exc


def _regions(fe: CarbodyFE):
    """Node sets per part of the box mesh (a node shared by two parts counts
    for both)."""
    if fe.element_group is None:
        return None
    out = {}
    for g, name in enumerate(GROUPS):
        sel = fe.element_group == g
        if sel.any():
            mask = np.zeros(fe.nodes.shape[0], bool)
            mask[np.unique(fe.elements[sel])] = True
            out[name] = mask
    under = np.zeros(fe.nodes.shape[0], bool)
    for name in _UNDERFRAME:
        under |= out.pop(name, False)
    out["underframe"] = under
    return out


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


def _floor_line(fe: CarbodyFE, z_floor):
    sel = (np.abs(fe.nodes[:, 1]) < 1e-7) & (np.abs(fe.nodes[:, 2] - z_floor) < 1e-7)
    idx = np.flatnonzero(sel)
    return idx[np.argsort(fe.nodes[idx, 0])]


def _na_plane_tol(nodes, X):
    d = np.sort(np.abs(nodes[:, 0] - X))
    return 1e-6 if d[min(8, d.size - 1)] < 1e-6 else float(d[min(40, d.size - 1)]) + 1e-9


def _neutral_axes(fe, params, vec, masses, exclude, cfg):
    Lt = params.carbody.half_pivot_distance
    vals = []
    for X in (Lt, -Lt):
        if not fe.nodes[:, 0].min() < X < fe.nodes[:, 0].max():
            continue
        try:
            vals.append(neutral_axis_from_mode(fe.nodes, vec, masses, X, exclude=exclude,
                                               tol=_na_plane_tol(fe.nodes, X)))
        except SapsInputError:
            pass
    na = float(np.mean(vals)) if vals else None
    info = {"neutral_axis_pivots": vals}
    if cfg is not None and fe.element_group is not None:
        info["neutral_axis_section"] = section_properties(fe, 0.0)["neutral_axis_height"]
        line = _floor_line(fe, cfg.shell.floor_top)
        U = vec.reshape(-1, 3)
        info["neutral_axis_mounts"] = neutral_axis_from_mounts(
            fe.nodes, vec, fe.mounts, (fe.nodes[line, 0], U[line, 2]), Lt)
    return na, info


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
    cfg = None
    if fe is None:
        cfg = config if config is not None else load_carbody_config()
    settings = {"method": method, "n_modes": n_modes, "f_max": float(f_max),
                "converter": converter}
    if fe is None:
        key_src = {"version": CACHE_VERSION,
                   "config": cfg.model_dump(exclude={"source", "digest"}),
                   "vehicle": _vehicle_values(params, cfg), "settings": settings}
    else:
        key_src = {"version": CACHE_VERSION, "fe": _fe_digest(fe), "settings": settings,
                   "converter_mass": params.converter.mass,
                   "converter_height": params.converter.height}
    key = _hash(key_src)[:24]
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = folder / f"carbody-{key}.npz"
    if cache and path.exists():
        try:
            out = _load_cache(path)
            out.cache_path, out.key = path, key
            return out
        except Exception:          # damaged or foreign file: rebuild and overwrite
            pass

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
    t_build = time.perf_counter() - t0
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
        # K is linear in E: scaling every E by a factor scales omega^2 by it
        # and leaves the mode shapes unchanged
        reuse = converter == "rigid" and method == "free-free" and n_modes is not None
        ref = model if converter == "rigid" else build_carbody_fe(params, cfg, converter="rigid")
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
        if reuse:
            pre = (sol[0][:n_modes] * factor, sol[1][:, :n_modes], sol[2] * factor)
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
                       from_cache=False, cache_path=None, key=key,
                       interface_frequencies=interface_f, info=info)
    if cache:
        try:
            _save_cache(path, out, model)
            out.cache_path = path
        except OSError:
            pass                  # a read-only cache folder only costs the rebuild
    return out


def _rigid_converter_part(model: CarbodyFE, params, cfg):
    M0 = sp.csr_matrix(model.M.shape)
    return _add_rigid_converter(M0, model.nodes, model.mounts["converter"], params, cfg)


def _with_rigid_converter(fe: CarbodyFE, params, config):
    if "converter" not in fe.mounts:
        raise SapsInputError("converter='rigid' needs the converter hanger nodes",
                             key="mounts", value=sorted(fe.mounts), allowed="a 'converter' set")
    cfg = config if config is not None else load_carbody_config()
    M = _add_rigid_converter(fe.M, fe.nodes, np.asarray(fe.mounts["converter"]), params, cfg)
    mass, cg, inertia = _fe.mass_properties(fe.nodes, M)
    fem = _copy_fem(fe.fem, M)
    return CarbodyFE(nodes=fe.nodes, elements=fe.elements, M=M, K=fe.K, mounts=fe.mounts,
                     mount_patches=fe.mount_patches, mass=mass, cg=cg, inertia=inertia,
                     fem=fem, converter="rigid", source=fe.source, info=dict(fe.info))


def _copy_fem(fem, M):
    from exudyn.FEM import FEMinterface

    new = FEMinterface()
    new.nodes = dict(fem.nodes)
    new.elements = list(fem.elements)
    new.surface = list(fem.surface)
    new.nodeSets = list(fem.nodeSets)
    new.metaData = dict(fem.metaData)
    new.massMatrix = M
    new.stiffnessMatrix = fem.stiffnessMatrix
    return new


# ---------------------------------------------------------------- cache

#: large arrays of a cache entry, stored as plain .npy files beside the .npz
#: (a plain .npy reads several times faster than a member of a zip archive)
_BIG = ("modes", "M_data", "M_indices", "K_data", "K_indices")


def _atomic_write(path: Path, write):
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=path.suffix)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.chmod(tmp, 0o644)               # mkstemp makes it private; a cache may be shared
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _save_cache(path: Path, out: CarbodyModes, model: CarbodyFE):
    """Write one cache entry: ``carbody-KEY.npz`` (small arrays and a JSON
    header) plus ``carbody-KEY.TOKEN.<name>.npy`` for the large arrays.  Every
    file is written to a temporary name and moved into place with
    ``os.replace``; the .npz, written last, names the token of its .npy files,
    so a reader never sees a half-written or mixed entry."""
    folder = path.parent
    folder.mkdir(parents=True, exist_ok=True)
    ignore = folder / ".gitignore"
    if not ignore.exists():
        _atomic_write(ignore, lambda fh: fh.write(b"# saps car-body mode cache: never commit\n*\n"))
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
    token = os.urandom(4).hex()
    meta = {"version": CACHE_VERSION, "method": out.method, "converter": out.converter,
            "mass": out.mass, "cg": out.cg.tolist(), "inertia": out.inertia.tolist(),
            "neutral_axis_height": out.neutral_axis_height,
            "classification": [m.to_json() for m in out.classification],
            "mounts": list(out.mounts), "info": out.info,
            "mode_type": out.fem.modeBasis.get("type", "NormalModes"),
            "element_type": model.info.get("element_type", "Hex8"), "source": model.source,
            "token": token}
    for name in _BIG:
        a = np.ascontiguousarray(arrays.pop(name))
        _atomic_write(_big_path(path, token, name), lambda fh, a=a: np.save(fh, a))
    arrays["meta"] = np.array(json.dumps(meta, default=_json_default))
    _atomic_write(path, lambda fh: np.savez(fh, **arrays))
    for old in folder.glob(f"{path.stem}.*.npy"):      # files of a replaced entry
        if f".{token}." not in old.name:
            try:
                old.unlink()
            except OSError:
                pass


def _big_path(path: Path, token: str, name: str) -> Path:
    return path.with_name(f"{path.stem}.{token}.{name}.npy")


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o))


def _load_cache(path: Path) -> CarbodyModes:
    from exudyn.FEM import FEMinterface

    with np.load(path, allow_pickle=False) as npz:
        z = {k: npz[k] for k in npz.files}
    meta = json.loads(str(z["meta"]))
    if meta.get("version") != CACHE_VERSION:
        raise ValueError("cache version")
    for name in _BIG:
        z[name] = np.load(_big_path(path, meta["token"], name), allow_pickle=False)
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


# ---------------------------------------------------------------- user FE matrices

def _read_matrix(reader, path, n3, what):
    try:
        reader(str(path))
    except FileNotFoundError:
        raise SapsInputError(f"{what} matrix file not found", source=str(path)) from None
    except (ValueError, IndexError) as exc:
        raise SapsInputError(f"cannot read the {what} matrix: {exc}", source=str(path),
                             allowed="lines 'row col value', 1-based DOF numbers (Abaqus "
                             "*MATRIX OUTPUT, FORMAT=COORDINATE)") from None


def _square_symmetric(A, n3, path, what):
    A = sp.csr_matrix(A)
    if A.shape[0] > n3 or A.shape[1] > n3:
        raise SapsInputError(f"the {what} matrix is larger than 3 DOF per node",
                             source=str(path), value=A.shape, allowed=f"({n3}, {n3}): "
                             "3 translational DOF per node, solid elements")
    A.resize((n3, n3))
    A.sum_duplicates()
    coo = A.tocoo()
    off = coo.row != coo.col
    if off.any() and (np.all(coo.row[off] > coo.col[off]) or np.all(coo.row[off] < coo.col[off])):
        A = (A + A.T - sp.diags(A.diagonal())).tocsr()     # one triangle stored
    asym = abs(A - A.T).max() if A.nnz else 0.0
    if asym > 1e-8 * max(abs(A).max(), 1e-300):
        raise SapsInputError(f"the {what} matrix is not symmetric", source=str(path),
                             value=float(asym))
    A = (0.5 * (A + A.T)).tocsr()
    A.sort_indices()
    return A


def carbody_from_abaqus(inp_path, mass_path, stiffness_path, mounts: dict | None = None, *,
                        type_name: str = "Part", name: str = "Part-1",
                        patch_radius: float = 0.25, tolerance: float = 1e-3) -> CarbodyFE:
    """A car-body FE model of your own, from Abaqus files, via ``exudyn.FEM``.

    Uses ``FEMinterface.ImportFromAbaqusInputFile`` (nodes and one block of
    C3D4/C3D8(R)/C3D10/C3D20(R) elements of one ``*Part`` or ``*Instance``)
    and ``ReadMassMatrixFromAbaqus`` / ``ReadStiffnessMatrixFromAbaqus``
    (``*MATRIX GENERATE, STIFFNESS, MASS`` and ``*MATRIX OUTPUT, STIFFNESS,
    MASS, FORMAT=COORDINATE``: lines ``row col value`` with 1-based DOF
    numbers, 3 per node in node order).  A matrix given as one triangle is
    completed symmetrically.  The model must use the saps body frame (x
    forward, y left, z up, metres, origin at the car-body centre on top of
    rail).

    Parameters
    ----------
    inp_path, mass_path, stiffness_path : str or Path
    mounts : dict, optional
        ``name -> list of points`` (each ``(x, y, z)``, matched to the nearest
        node within ``tolerance``) or ``name -> list of node indices``
        (0-based).  Use :data:`MOUNT_NAMES` for the vehicle assembly.
    type_name, name : str
        Passed to ``ImportFromAbaqusInputFile`` (``"Part"`` or ``"Instance"``).
    patch_radius : float
        Nodes within this distance of a mount point form its patch.
    tolerance : float
        Largest distance [m] between a mount point and its node.

    Returns
    -------
    CarbodyFE
    """
    from exudyn.FEM import FEMinterface

    fem = FEMinterface()
    src = str(inp_path)
    try:
        nodes = np.asarray(fem.ImportFromAbaqusInputFile(src, typeName=type_name, name=name),
                           dtype=float)
    except FileNotFoundError:
        raise SapsInputError("Abaqus input file not found", source=src) from None
    except (ValueError, IndexError) as exc:
        raise SapsInputError(f"cannot read the Abaqus input file: {exc}", source=src) from None
    if nodes.ndim != 2 or nodes.shape[0] < 4:
        raise SapsInputError("no nodes read", source=src, key=f"*{type_name}")
    n3 = 3 * nodes.shape[0]
    _read_matrix(fem.ReadMassMatrixFromAbaqus, mass_path, n3, "mass")
    _read_matrix(fem.ReadStiffnessMatrixFromAbaqus, stiffness_path, n3, "stiffness")
    M = _square_symmetric(fem.massMatrix, n3, mass_path, "mass")
    K = _square_symmetric(fem.stiffnessMatrix, n3, stiffness_path, "stiffness")
    fem.massMatrix, fem.stiffnessMatrix = M, K
    elem_block = fem.elements[0]
    etype = next(k for k in elem_block if k != "Name")
    mounts_idx, patches = {}, {}
    for mname, items in (mounts or {}).items():
        idx, pats = [], []
        for it in items:
            if np.ndim(it) == 0:
                k = int(it)
                if not 0 <= k < nodes.shape[0]:
                    raise SapsInputError("node index out of range", key=f"mounts.{mname}",
                                         value=k, allowed=f"0..{nodes.shape[0] - 1}")
            else:
                p = np.asarray(it, dtype=float)
                d = np.linalg.norm(nodes - p, axis=1)
                k = int(np.argmin(d))
                if d[k] > tolerance:
                    raise SapsInputError("no node at the mount point", source=src,
                                         key=f"mounts.{mname}", value=p.tolist(),
                                         allowed=f"a node within {tolerance:g} m "
                                         f"(nearest is {d[k]:.3g} m away)")
            idx.append(k)
            pats.append(np.flatnonzero(np.linalg.norm(nodes - nodes[k], axis=1)
                                       <= patch_radius + 1e-12))
        mounts_idx[mname] = np.array(idx, dtype=np.int64)
        patches[mname] = pats
    fem.nodeSets = [{"Name": k, "NodeNumbers": v, "NodeWeights": np.full(len(v), 1.0 / len(v))}
                    for k, v in mounts_idx.items()]
    mass, cg, inertia = _fe.mass_properties(nodes, M)
    return CarbodyFE(nodes=nodes, elements=np.asarray(elem_block[etype]), M=M, K=K,
                     mounts=mounts_idx, mount_patches=patches, mass=mass, cg=cg,
                     inertia=inertia, fem=fem, source=f"abaqus: {src}",
                     info={"element_type": etype})
