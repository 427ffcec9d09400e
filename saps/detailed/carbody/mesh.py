"""The box mesh of the car-body: layout against the vehicle, hexahedral mesh,
mount points and patches, and the rigidly mounted converter.

:func:`build_carbody_fe` returns a :class:`CarbodyFE` (nodes, elements,
sparse M and K, mounts, an ``exudyn.FEM.FEMinterface``); the meshing itself
is :mod:`saps.detailed.fe`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy.sparse as sp

from ...errors import SapsInputError
from ...params import VehicleParams
from .. import fe as _fe
from ..underfloor import box_inertia, hanger_points, underfloor_mass
from .config import CarbodyConfig, load_carbody_config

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
        ``converter.height``, box inertia of ``converter.size``) as a rigid
        mass on its 4 hanger nodes, as the 7-DOF models lump it in; no
        stiffness is added.

    Returns
    -------
    CarbodyFE
        Bare structure mass is exactly ``carbody.mass - converter.mass -
        sum(underfloor.mass)`` (the ``[[underfloor]]`` items come out of the
        underframe's non-structural mass); ``converter="rigid"`` adds them
        all back as rigid masses.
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
    m_uf = underfloor_mass(params)   # on its own mounts: out of the underframe's smear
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
        if frac > 0 or (name == "underframe" and m_uf > 0):
            v = vol[sel].sum()
            if v <= 0:
                raise _err(cfg, f"nonstructural.{name}", frac, "0 (this part has no elements)")
            m_part = frac * m_ns - (m_uf if name == "underframe" else 0.0)
            if m_part < 0:
                raise SapsInputError(
                    "the under-floor equipment is heavier than the underframe's "
                    "non-structural mass", source=params.source, key="underfloor.mass",
                    value=m_uf, allowed=f"<= nonstructural.underframe x {m_ns:.0f} kg = "
                    f"{frac * m_ns:.0f} kg ({cfg.source})")
            rho_total[sel] += m_part / v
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


def _rigid_mass(M, nodes, hangers, mass, cg, inertia):
    hangers = np.asarray(hangers, dtype=np.int64)
    A = _fe.rigid_mass_matrix(nodes[hangers], mass, np.asarray(cg, float), inertia)
    dofs = (3 * hangers[:, None] + np.arange(3)).ravel()
    r, c = np.meshgrid(dofs, dofs, indexing="ij")
    add = sp.csr_matrix((A.ravel(), (r.ravel(), c.ravel())), shape=M.shape)
    return (M + add).tocsr()


def _add_rigid_converter(M, nodes, hangers, params, cfg):
    """The converter (and every ``[[underfloor]]`` item, at its hanger nodes) as rigid masses."""
    M = _rigid_mass(M, nodes, hangers, params.converter.mass,
                    (0.0, 0.0, params.converter.height),
                    np.diag(box_inertia(params.converter.mass, params.converter.size)))
    for i, eq in enumerate(params.underfloor):
        nds = [pn[0] for _, pn in hanger_points(eq, i, nodes, hangers)]   # no patches: 1 node
        M = _rigid_mass(M, nodes, nds, eq.mass, (eq.x, 0.0, eq.height), np.diag(box_inertia(eq.mass, eq.size)))
    return M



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
