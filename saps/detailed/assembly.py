r"""The assembly of the detailed vehicle model, as named build steps.

:func:`build_detailed` reads as the list of its steps.  Each step adds one
part of the vehicle to the Exudyn system, in the manner of Exudyn's
``Create*`` helpers, and returns the :class:`Part` it made (the named
nodes, objects and sensors, and the force elements it registered)::

    b = Builder(params, carbody, options, ...)   # ground, empty model
    add_carbody(b)       # ObjectFFRFreducedOrder, modal damping, surge/planar conditions
    add_bogies(b)        # 2 rigid frames
    add_wheelsets(b)     # 4 rigid wheelsets, Hertz contact + creep per wheel (or prescribed)
    add_primary(b)       # springs (x, y, z) and vertical dampers per axlebox
    add_secondary(b)     # air springs, traction links, yaw dampers (Maxwell)
    add_converter(b)     # the converter box on its elastic hangers
    add_underfloor(b)    # further under-floor equipment on its own hangers (if any)
    add_sensors(b)       # 7 accelerometers, damper speed/force, contact and yaw-damper forces
    finish(b)            # patch nodes, Assemble, coordinate names, groups,
                         # kinematic maps, static equilibrium, the fast path

The :class:`Builder` holds what the steps share: the model being built, its
geometry (pivots, axles, sides), the coordinate names per node and the
car-body's patch nodes, and the helpers that add an item and record it in
the current part (:meth:`Builder.rigid_body`, :meth:`~Builder.hold`,
:meth:`~Builder.cartesian`, :meth:`~Builder.carbody_marker`, ...).  Every
force element is registered with its kind in ``DetailedModel.elements``
(:mod:`saps.detailed.elements`).

To add a suspension element, write it in the step of its part with the
builder's helpers and register it with :meth:`Builder.element` (its kind
tells later analyses whether it is a constant-coefficient element); a new
part is a new ``add_*`` step called from :func:`build_detailed`.  Items are
numbered by Exudyn in the order they are added, so a step added at the end
leaves the coordinates of the existing ones unchanged.

User functions (the Hertz contact law, the prescribed rail level) are made
by module-level factories that close over the model's
:class:`~saps.detailed.rail.RailHolder` only, never over the builder or the
model (see ``DetailedModel._rail_holder``).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import numpy as np

from ..errors import SapsInputError
from ..params import VehicleParams
from ..reduced import maxwell_equivalent, secondary_vertical
from .elements import (CONSTRAINT, INPUT, LINEAR, MEASURE, NONLINEAR, Element, add_maxwell,
                       yaw_damper_names)
from .fastpath import apply_fast_path
from .ffrf import ffrf_interface
from .model import SEMI_ACTIVE_FORCE_BODIES, DetailedModel
from .options import (BOGIE_ROLL_INERTIA, BOGIE_YAW_INERTIA, CONVERTER_HORIZONTAL_RATIO,
                      PRIMARY_DAMPER_LENGTH, PRIMARY_HALF_SPACING,
                      PRIMARY_LATERAL_STIFFNESS, RIGID, WHEELSET_ROLL_INERTIA,
                      WHEELSET_SPIN_INERTIA, check_speed, make_options)
from .rail import Rail
from .static import static_equilibrium
from .underfloor import box_inertia, hanger_points, mount_coefficients, underfloor_mass

#: the car-body mounts every model needs (``converter`` too unless converter="none")
REQUIRED_MOUNTS = ("secondary_1", "secondary_2", "traction_1", "traction_2", "yaw_1", "yaw_2",
                   "floor_front", "floor_centre", "floor_rear")


@dataclass
class Part:
    """What one build step made.

    Attributes
    ----------
    name : str
        The step's part (``"carbody"``, ``"bogies"``, ``"wheelsets"``,
        ``"primary"``, ``"secondary"``, ``"converter"``, ``"sensors"``).
    nodes, objects, sensors : dict[str, int]
        Named Exudyn indices (also in ``DetailedModel.nodes`` etc.).
    elements : list[str]
        Names of the force elements and constraints it registered
        (``DetailedModel.elements``).
    """

    name: str
    nodes: dict = field(default_factory=dict)
    objects: dict = field(default_factory=dict)
    sensors: dict = field(default_factory=dict)
    elements: list = field(default_factory=list)


class Builder:
    """The state shared by the build steps of one model.

    Makes the Exudyn system, the (empty) :class:`DetailedModel` and the
    ground; the steps add to them through the helpers below, each of which
    records what it made in the current :class:`Part` (:meth:`part`).
    """

    def __init__(self, params: VehicleParams, carbody, options, *, speed: float,
                 semi_active: bool, track_profile=None, varying_speed: bool = False):
        import exudyn as exu
        import exudyn.itemInterface as eii
        self.exu, self.eii = exu, eii
        p = self.params = params
        self.opt = options
        self.carbody = carbody
        self.g = options.gravity
        c, b = p.carbody, p.bogie
        self.Lt, self.Lw, self.R = c.half_pivot_distance, b.half_wheelbase, p.wheelset.wheel_radius
        self.Hb = b.cg_height
        self.X_bogie = np.array([self.Lt, -self.Lt])
        self.X_axle = np.array([self.Lt + self.Lw, self.Lt - self.Lw, -self.Lt + self.Lw,
                                -self.Lt - self.Lw])
        self.sides = (("L", 1.0), ("R", -1.0))
        wheel_names = tuple(f"{j + 1}{s}" for j in range(4) for s, _ in self.sides)
        SC = exu.SystemContainer()
        self.mbs = mbs = SC.AddSystem()
        self.model = DetailedModel(SC=SC, mbs=mbs, params=p, options=options, speed=speed,
                                   semi_active=semi_active, carbody=carbody,
                                   track_profile=track_profile, axle_positions=self.X_axle,
                                   wheel_names=wheel_names)
        self.model._rail = Rail(4)
        self.coord_names: dict[int, list[str]] = {}      # node -> coordinate names
        self.carbody_nodes = _carbody_nodes(carbody)
        self.virtual: dict[tuple, int] = {}              # patch -> virtual mesh node
        self.ffrf = None                                 # the car-body's FFRF interface
        self.current: Part | None = None
        self.varying_speed = bool(varying_speed)
        self.static_holds: list = []                     # (part, name, node, coordinate)
        self.model.objects["ground"] = self.ground = mbs.AddObject(eii.ObjectGround())
        n_ground = mbs.AddNode(eii.NodePointGround())
        self.ground_coordinate = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=n_ground,
                                                                        coordinate=0))

    # ---- bookkeeping
    def part(self, name: str) -> Part:
        """Start the part of a build step; the helpers record into it."""
        self.current = self.model.parts[name] = Part(name)
        return self.current

    def add_node(self, name: str, node: int, coordinates=None) -> int:
        """Name a node (and its ODE2 coordinates ``name.<c>``)."""
        self.model.nodes[name] = self.current.nodes[name] = node
        if coordinates is not None:
            self.coord_names[node] = [f"{name}.{c}" for c in coordinates]
        return node

    def add_object(self, name: str, obj: int) -> int:
        self.model.objects[name] = self.current.objects[name] = obj
        return obj

    def add_sensor(self, name: str, sensor: int) -> int:
        self.model.sensors[name] = self.current.sensors[name] = sensor
        return sensor

    def element(self, name: str, kind: str, *objects: int) -> Element:
        """Register a force element or constraint (see :mod:`saps.detailed.elements`)."""
        e = self.model.elements[name] = Element(name, kind, self.current.name,
                                                tuple(int(o) for o in objects))
        self.current.elements.append(name)
        return e

    # ---- markers
    def ground_marker(self, pos) -> int:
        return self.mbs.AddMarker(self.eii.MarkerBodyPosition(bodyNumber=self.ground,
                                                              localPosition=list(pos)))

    def body_marker(self, obj: int, local) -> int:
        return self.mbs.AddMarker(self.eii.MarkerBodyPosition(bodyNumber=obj,
                                                              localPosition=list(local)))

    def carbody_marker(self, idx) -> int:
        """A position marker on the car-body at one mesh node, or at the
        average of a patch of nodes.

        A mount patch acts at the average of its face nodes.  Exudyn
        evaluates a multi-node MarkerSuperElementPosition node by node in
        every residual (~0.4 us per node and marker: 14 patches of 9-17 nodes
        made ~85 % of the residual time), so each patch gets one massless
        virtual mesh node whose reference position and mode-shape rows are
        the patch averages (:meth:`commit_carbody_nodes`).  The marker
        position x_ref + Psi zeta is linear in the nodal rows, so this is
        exact; the FFRF inertia invariants were computed from the real mass
        matrix and do not see the virtual nodes.
        """
        idx = tuple(int(i) for i in np.atleast_1d(idx))
        if len(idx) == 1:
            node = idx[0]
        elif idx in self.virtual:
            node = self.virtual[idx]
        else:
            node = self.virtual[idx] = len(self.carbody_nodes) + len(self.virtual)
        return self.mbs.AddMarker(self.eii.MarkerSuperElementPosition(
            bodyNumber=self.model.objects["carbody"], meshNodeNumbers=[node],
            weightingFactors=[1.0]))

    def commit_carbody_nodes(self) -> None:
        """Append the virtual patch nodes to the car-body's mode basis and
        reference positions (after the last :meth:`carbody_marker`)."""
        model, virtual = self.model, self.virtual
        if virtual:
            o_cb = model.objects["carbody"]
            psi0 = np.asarray(self.ffrf.modeBasis, float)
            rows = [np.mean([psi0[3 * i:3 * i + 3] for i in idx], axis=0) for idx in virtual]
            xref0 = np.asarray(self.ffrf.xRef, float).reshape(-1, 3)
            self.mbs.SetObjectParameter(o_cb, "modeBasis", np.vstack([psi0] + rows))
            self.mbs.SetObjectParameter(o_cb, "referencePositions", np.concatenate(
                [xref0.ravel()] + [xref0[list(idx)].mean(axis=0) for idx in virtual]))
        model._ffrf["virtual_nodes"] = {v: k for k, v in virtual.items()}

    def mount_points(self, name: str):
        """``[(position, mesh nodes), ...]`` of a car-body mount (see :func:`_mount_points`)."""
        return _mount_points(self.carbody, name, self.carbody_nodes)

    # ---- bodies, constraints, elements
    def hold(self, name: str, node: int, k: int, static_only: bool = False, offset: float = 0.0,
             user=0) -> int | None:
        """Hold coordinate k of a node at its reference (+offset / user function).

        ``static_only``: a hold for the static equilibrium only, added by
        :func:`finish` after every other object (returns None here), so that
        the fast path can drop it after the static solution without
        renumbering any other item."""
        if static_only:
            self.static_holds.append((self.current.name, name, node, k))
            return None
        eii = self.eii
        m = self.mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=node, coordinate=k))
        o = self.add_object(name, self.mbs.AddObject(eii.ObjectConnectorCoordinate(
            markerNumbers=[self.ground_coordinate, m], offset=offset, offsetUserFunction=user)))
        self.element(name, CONSTRAINT, o)
        return o

    def add_static_holds(self) -> None:
        """The static-only holds, each in the part of the step that asked for it."""
        for part, name, node, k in self.static_holds:
            self.current = self.model.parts[part]
            self.model._static_constraints.append(self.hold(name, node, k))
        self.current = None

    def rigid_body(self, name: str, pos, mass: float, inertia) -> tuple[int, int]:
        """A rigid body (Tait-Bryan node) under gravity; planar: y, rx, rz held."""
        eii, mbs = self.eii, self.mbs
        n = mbs.AddNode(eii.NodeRigidBodyRxyz(referenceCoordinates=list(pos) + [0, 0, 0]))
        o = mbs.AddObject(eii.ObjectRigidBody(mass=mass, inertia=list(inertia) + [0, 0, 0],
                                              nodeNumber=n))
        mm = mbs.AddMarker(eii.MarkerBodyMass(bodyNumber=o))
        mbs.AddLoad(eii.LoadMassProportional(markerNumber=mm, loadVector=[0, 0, -self.g]))
        self.add_node(name, n, RIGID)
        self.add_object(name, o)
        if self.opt.planar:
            for k in (1, 3, 5):
                self.hold(f"{name}.planar.{RIGID[k]}", n, k)
        return n, o

    def cartesian(self, name: str, m0: int, m1: int, k=(0, 0, 0), d=(0, 0, 0), uf=0,
                  kind: str = LINEAR) -> int:
        """An ``ObjectConnectorCartesianSpringDamper`` (stiffness/damping per
        global axis, or a force user function), registered as ``kind``."""
        o = self.add_object(name, self.mbs.AddObject(
            self.eii.ObjectConnectorCartesianSpringDamper(
                markerNumbers=[m0, m1], stiffness=list(map(float, k)),
                damping=list(map(float, d)), springForceUserFunction=uf)))
        self.element(name, kind, o)
        return o


# ------------------------------------------------------------------ helpers
def _hertz_G(params):
    return params.wheel_rail.hertz_coefficient * params.wheelset.wheel_radius ** (-0.149)


def _carbody_nodes(carbody) -> np.ndarray:
    nodes = getattr(carbody, "nodes", None)
    if nodes is None:
        nodes = carbody.fem.GetNodePositionsAsArray()
    return np.asarray(nodes, float)


def _mount_points(carbody, name, nodes):
    """The points of a mount: list of (position, marker node list).

    ``mounts[name]`` holds one node per point (exactly at the point); when
    the car-body provides ``mount_patches[name]`` (one list of face nodes per
    point) the marker spreads the force over that patch.
    """
    idx = [int(i) for i in np.atleast_1d(carbody.mounts[name])]
    patches = getattr(carbody, "mount_patches", None) or {}
    patch = patches.get(name) if hasattr(patches, "get") else None
    out = []
    for k, i in enumerate(idx):
        nodes_k = [i]
        if patch is not None and k < len(patch) and len(np.atleast_1d(patch[k])):
            nodes_k = [int(j) for j in np.atleast_1d(patch[k])]
        # the marker acts at the patch average: the element's other end goes there too
        out.append((nodes[nodes_k].mean(axis=0), nodes_k))
    return out


def _by_side(points):
    """{'L': point, 'R': point, 'C': point} by the sign of y."""
    out = {}
    for pt, nd in points:
        s = "L" if pt[1] > 0.05 else ("R" if pt[1] < -0.05 else "C")
        if s in out:
            raise SapsInputError("two mount points on the same side", source="carbody",
                                 key="mounts", value=s)
        out[s] = (pt, nd)
    return out


def _hertz_force(rail, j: int, G: float, c_contact: float):
    """The Hertz contact law of a wheel of axle ``j`` as a Cartesian spring
    force user function.  Closes over the rail holder only (never the model:
    see ``DetailedModel._rail_holder``)."""
    inv_G = 1.0 / G

    def uf(mbs_, t, item, d, v, k, dmp, off):
        zr, dzr = rail.current.at(t, j)
        delta = zr - d[2]          # d = (p_wheel - p_rail) - offset, offset_z = R + delta_ref
        if delta <= 0.0:
            return [0.0, 0.0, 0.0]
        F = (delta * inv_G) ** 1.5 + c_contact * (dzr - v[2])
        return [0.0, 0.0, -F if F > 0.0 else 0.0]
    return uf


def _rail_level(rail, j: int):
    """The rail level under axle ``j`` as a coordinate-offset user function
    (prescribed wheelsets).  Closes over the rail holder only."""
    def zfun(mbs_, t, item, off):
        return rail.current.at(t, j)[0]
    return zfun


# ------------------------------------------------------------------ the steps
def add_carbody(b: Builder) -> Part:
    """The flexible car-body: ``ObjectFFRFreducedOrder`` from the car-body
    modes, with modal damping and the optional frequency scale; the planar
    and fixed-surge conditions."""
    exu, eii, mbs, opt, p = b.exu, b.eii, b.mbs, b.opt, b.params
    model, c = b.model, p.carbody
    part = b.part("carbody")
    cms = b.ffrf = ffrf_interface(b.carbody)
    ffrf = cms.AddObjectFFRFreducedOrder(mbs, positionRef=[0, 0, 0], gravity=[0, 0, -b.g],
                                         name="carbody")
    # the car-body must carry exactly the mass the vehicle file gives it: with the
    # converter modelled as a body the structure is carbody.mass - converter.mass
    m_expected = c.mass - (p.converter.mass if opt.converter != "none" else 0.0) \
        - underfloor_mass(p)
    if abs(cms.totalMass - m_expected) > 0.01 * m_expected:
        raise SapsInputError(
            f"car-body FE mass {cms.totalMass:.6g} kg does not match the vehicle file",
            key="carbody.mass", value=c.mass,
            allowed=f"FE mass = {m_expected:.6g} kg +- 1 % (carbody.mass"
                    + (" - converter.mass, the converter being a separate body"
                       if opt.converter != "none" else ", converter included")
                    + (" - the [[underfloor]] masses)" if p.underfloor else ")"))
    o_cb = ffrf["oFFRFreducedOrder"]
    n_cb, n_q = ffrf["nRigidBody"], ffrf["nGenericODE2"]
    n_modes = int(cms.nModes)
    b.add_node("carbody", n_cb, RIGID)
    b.add_node("carbody_modal", n_q)
    b.coord_names[n_q] = [f"carbody.q{i + 1}" for i in range(n_modes)]
    b.add_object("carbody", o_cb)
    # modal damping of every flexible mode (the FE body has no damping of its own)
    zeta = c.bending_damping_ratio if opt.carbody_damping_ratio is None else opt.carbody_damping_ratio
    Mr, Kr = np.asarray(cms.massMatrixReduced), np.asarray(cms.stiffnessMatrixReduced)
    if opt.carbody_frequency_scale != 1.0:
        Kr = Kr * opt.carbody_frequency_scale**2
        mck = exu.MatrixContainer()
        mck.SetWithDenseMatrix(Kr, useDenseMatrix=False)
        mbs.SetObjectParameter(o_cb, "stiffnessMatrixReduced", mck)
    import scipy.linalg as sl
    w2, Vm = sl.eigh(Kr, Mr)
    wm = np.sqrt(np.clip(w2, 0, None))
    Dr = Mr @ Vm @ np.diag(2 * zeta * wm) @ Vm.T @ Mr
    Dr = 0.5 * (Dr + Dr.T)
    if zeta > 0:
        mc = exu.MatrixContainer()
        mc.SetWithDenseMatrix(Dr, useDenseMatrix=False)
        mbs.SetObjectParameter(o_cb, "dampingMatrixReduced", mc)
    model._ffrf = {"n_modes": n_modes, "frequencies_hz": wm / (2 * np.pi), "mass": cms.totalMass,
                   "cg": np.asarray(cms.chiU, float), "modeBasis": cms.modeBasis,
                   "n_rigid_coords": 6}
    if opt.planar:
        for k in (1, 3, 5):
            b.hold(f"carbody.planar.{RIGID[k]}", n_cb, k)
    if opt.carbody_surge == "fixed":
        # x of the centre of gravity: x0 + Hcg sin(ry) = 0  ->  x0 = -Hcg ry (linearised)
        m0 = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=n_cb, coordinate=0))
        m1 = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=n_cb, coordinate=4))
        o = b.add_object("carbody.surge", mbs.AddObject(eii.ObjectConnectorCoordinate(
            markerNumbers=[m0, m1], factor1=-float(cms.chiU[2]))))
        b.element("carbody.surge", CONSTRAINT, o)
    return part


def add_bogies(b: Builder) -> Part:
    """The two rigid bogie frames at the pivots (surge held if ``bogie_surge="fixed"``)."""
    bg = b.params.bogie
    part = b.part("bogies")
    inertia = (BOGIE_ROLL_INERTIA, bg.pitch_inertia, BOGIE_YAW_INERTIA)
    for i in range(2):
        name = f"bogie{i + 1}"
        n, _ = b.rigid_body(name, (b.X_bogie[i], 0.0, b.Hb), bg.mass, inertia)
        if b.opt.bogie_surge == "fixed":
            b.hold(f"{name}.surge", n, 0)
    return part


def add_wheelsets(b: Builder) -> Part:
    """The four rigid wheelsets (axleboxes included) with, per wheel, a Hertz
    contact and a longitudinal creep damper; or, prescribed, held on the rail.

    Lateral and yaw are held (no lateral guidance); the spin and (with creep)
    the front wheelset's surge are held for the static solution only.
    """
    p, opt, model = b.params, b.opt, b.model
    ws = p.wheelset
    part = b.part("wheelsets")
    m_ws = ws.mass + 2 * ws.axlebox_mass
    I_roll = WHEELSET_ROLL_INERTIA + 2 * ws.axlebox_mass * PRIMARY_HALF_SPACING**2
    G = _hertz_G(p)
    b_c = p.wheel_rail.half_contact_distance
    P0 = b.g * model.total_mass() / 8                    # first guess of the wheel load
    delta0 = G * P0 ** (2 / 3)
    k_lin0 = 1.5 * P0 ** (1 / 3) / G
    c_contact = 2 * opt.contact_damping_ratio * np.sqrt(k_lin0 * m_ws / 2)
    c_creep = p.wheel_rail.longitudinal_creep_coefficient / model.speed
    rail = model._rail_holder          # not the model: see DetailedModel._rail_holder
    for j in range(4):
        name = f"wheelset{j + 1}"
        n, o = b.rigid_body(name, (b.X_axle[j], 0.0, b.R), m_ws,
                            (I_roll, WHEELSET_SPIN_INERTIA, I_roll))
        if opt.wheelsets == "prescribed":
            for k in range(6):
                if opt.planar and k in (1, 3, 5):
                    continue
                b.hold(f"{name}.hold.{RIGID[k]}", n, k,
                       user=_rail_level(rail, j) if k == 2 else 0)
            continue
        if not opt.planar:
            b.hold(f"{name}.hold.y", n, 1)
            b.hold(f"{name}.hold.rz", n, 5)
        if opt.wheelset_longitudinal == "fixed":
            b.hold(f"{name}.hold.x", n, 0)
        elif j == 0 and opt.carbody_surge == "free" and opt.bogie_surge == "free":
            # the creep gives the surge no static stiffness, so the statics hold the
            # vehicle's longitudinal position, at one wheelset only: holding all four
            # would brake them against each other (the car-body's sag moves the
            # traction-link mounts; the free-rolling vehicle follows, with no force)
            b.hold(f"{name}.static.x", n, 0, static_only=True)
        if opt.wheelset_spin and opt.wheelset_longitudinal == "creep":
            b.hold(f"{name}.static.ry", n, 4, static_only=True)
        else:
            b.hold(f"{name}.hold.ry", n, 4)
        for s, sy in b.sides:
            wname = f"{j + 1}{s}"
            mg = b.ground_marker((b.X_axle[j], sy * b_c, 0.0))
            mw = b.body_marker(o, (0.0, sy * b_c, 0.0))
            oh = b.cartesian(f"contact_{wname}", mg, mw, uf=_hertz_force(rail, j, G, c_contact),
                             kind=NONLINEAR)
            b.mbs.SetObjectParameter(oh, "offset", [0.0, 0.0, b.R + delta0])
            if opt.wheelset_longitudinal == "creep":
                mcp = b.body_marker(o, (0.0, sy * b_c, -b.R))      # contact point (slip velocity)
                ocr = b.cartesian(f"creep_{wname}", mg, mcp, d=(c_creep, 0, 0))
                if b.varying_speed:          # f11/V(t) - f11/V0, set by set_running_speed
                    model.creep_corrections.append(b.cartesian(
                        f"creep_speed_{wname}", mg, mcp, d=(0, 0, 0), kind=NONLINEAR))
            else:
                ocr = None
            model.contacts.append((oh, ocr))
    model._hertz = {"G": G, "c_contact": c_contact, "c_creep": c_creep, "delta0": delta0}
    return part


def add_primary(b: Builder) -> Part:
    """Per axlebox a Cartesian spring (x, y, z) and a vertical damper
    (``ObjectConnectorSpringDamper``, axlebox -> bogie); semi-active: the
    dampers are force-free (kept for their speed sensors) and the forces
    enter as one generalised force vector on the bogies and wheelsets.

    Rotating-arm guidance (``primary.arm_length > 0``)::

        bogie frame  ---o pivot (rubber bush, arm_pivot_height above the axle)
                       /
        axle centre  o        the arm points to the bogie centre

    The arm turns freely about the axle (bearings) and about the pivot, so
    its bush acts as one spring ``primary.longitudinal_stiffness`` (per
    axle) along the line axle centre -> pivot
    (``ObjectConnectorSpringDamper``): with the pivot ``h`` above the axle and
    ``l`` along it, a vertical axlebox motion ``dz`` relative to the frame
    comes with a longitudinal force ``k (l dx + h dz) l / (l^2 + h^2)``.  The
    Cartesian spring then carries only the lateral and vertical stiffness.
    (Static condensation of the arm's rotation with an isotropic bush of
    radial stiffness k; the bush's torsion and the coil springs' shear, which
    would restrain the arm's rotation, are neglected.)"""
    p, opt, mbs, eii, model = b.params, b.opt, b.mbs, b.eii, b.model
    kp = p.primary
    part = b.part("primary")
    arm = kp.arm_length > 0 and opt.primary_longitudinal
    k_prim = (kp.longitudinal_stiffness / 2 if opt.primary_longitudinal and not arm else 0.0,
              PRIMARY_LATERAL_STIFFNESS / 2 if opt.primary_lateral else 0.0,
              kp.vertical_stiffness / 2)
    c_prim = 0.0 if model.semi_active else kp.vertical_damping / 2
    R, Hb = b.R, b.Hb
    for j in range(4):
        i = j // 2
        ob, ow = model.objects[f"bogie{i + 1}"], model.objects[f"wheelset{j + 1}"]
        dx = b.X_axle[j] - b.X_bogie[i]
        for s, sy in b.sides:
            y = sy * PRIMARY_HALF_SPACING
            mw = b.body_marker(ow, (0.0, y, 0.0))
            mb = b.body_marker(ob, (dx, y, R - Hb))
            b.cartesian(f"primary_spring_{j + 1}{s}", mw, mb, k=k_prim)
            if arm:
                ell = -kp.arm_length * np.sign(dx)          # towards the bogie centre
                h = kp.arm_pivot_height
                mp = b.body_marker(ob, (dx + ell, y, R + h - Hb))
                name = f"primary_arm_{j + 1}{s}"
                oa = b.add_object(name, mbs.AddObject(eii.ObjectConnectorSpringDamper(
                    markerNumbers=[mw, mp], referenceLength=float(np.hypot(ell, h)),
                    stiffness=kp.longitudinal_stiffness / 2, damping=0.0, force=0.0)))
                b.element(name, LINEAR, oa)
            mbd = b.body_marker(ob, (dx, y, R + PRIMARY_DAMPER_LENGTH - Hb))
            name = f"primary_damper_{j + 1}{s}"
            od = b.add_object(name, mbs.AddObject(eii.ObjectConnectorSpringDamper(
                markerNumbers=[mw, mbd], referenceLength=PRIMARY_DAMPER_LENGTH, stiffness=0.0,
                damping=c_prim, force=0.0)))
            b.element(name, MEASURE if model.semi_active else LINEAR, od)
            model.dampers.append(od)
    if model.semi_active:
        # The semi-active forces enter as one generalised force vector J^T f on
        # the bogie and wheelset coordinates (J: the damper elongation speeds at
        # the nominal geometry, the map the controller reads the speeds with):
        # one parameter update per step instead of eight (the hook's largest
        # cost after the controller).  The connectors above stay, force-free,
        # for the damper speed sensors.  Tested against the passive connector
        # damper (tests/test_detailed_vehicle.py).
        o = b.add_object("semi_active_forces", mbs.AddObject(eii.ObjectGenericODE2(
            nodeNumbers=[model.nodes[nm] for nm in SEMI_ACTIVE_FORCE_BODIES],
            forceVector=[0.0] * (6 * len(SEMI_ACTIVE_FORCE_BODIES)))))
        b.element("semi_active_forces", INPUT, o)
    return part


def add_secondary(b: Builder) -> Part:
    """Per bogie: two air springs, the traction link and two yaw dampers, each
    between the bogie frame and its car-body mount (patch)."""
    part = b.part("secondary")
    for i in range(2):
        ob = b.model.objects[f"bogie{i + 1}"]
        Xb = np.array([b.X_bogie[i], 0.0, b.Hb])
        _air_springs(b, i, ob, Xb)
        _traction_links(b, i, ob, Xb)
        _yaw_dampers(b, i, ob, Xb)
    return part


def _air_springs(b: Builder, i: int, ob: int, Xb) -> None:
    """Air springs of bogie i: stiffness x, y, z (x, y optional), damping z, and
    the auxiliary-reservoir branch (vertical Maxwell element, internal point
    ``air_spring_<i><s>.reservoir.s``) when ``secondary.reservoir_stiffness > 0``."""
    sp, opt = b.params.secondary, b.opt
    k_air = (sp.longitudinal_stiffness / 2 if opt.air_spring_horizontal else 0.0,
             sp.lateral_stiffness / 2 if opt.air_spring_horizontal else 0.0,
             sp.vertical_stiffness / 2)
    d_air = (0.0, 0.0, sp.vertical_damping / 2)
    reservoir = sp.reservoir_stiffness > 0 and opt.air_spring == "reservoir"
    if sp.reservoir_stiffness > 0 and not reservoir:          # Kelvin-Voigt equivalent
        K_sz, C_sz = secondary_vertical(b.params)
        k_air, d_air = k_air[:2] + (K_sz / 2,), (0.0, 0.0, C_sz / 2)
    sec = _by_side(b.mount_points(f"secondary_{i + 1}"))
    if set(sec) != {"L", "R"}:
        raise SapsInputError("secondary mount needs one point on each side", source="carbody",
                             key=f"mounts['secondary_{i + 1}']", value=sorted(sec))
    for s in ("L", "R"):
        pt, nd = sec[s]
        mbog, mcb = b.body_marker(ob, pt - Xb), b.carbody_marker(nd)
        b.cartesian(f"air_spring_{i + 1}{s}", mbog, mcb, k=k_air, d=d_air)
        if reservoir:
            # auxiliary reservoir: the extra stiffness with the orifice blocked in
            # series with the orifice damping (vertical Maxwell element)
            name = f"air_spring_{i + 1}{s}.reservoir"
            mx = add_maxwell(b.mbs, mbog, mcb, pt, sp.reservoir_stiffness / 2,
                             sp.orifice_damping / 2, axis=2)
            b.add_node(name, mx["node"], ("s",))
            b.add_object(name + ".internal", mx["body"])
            b.add_object(name + ".spring", mx["spring"])
            b.add_object(name + ".dashpot", mx["dashpot"])
            b.element(name, LINEAR, mx["spring"], mx["dashpot"])


def _traction_links(b: Builder, i: int, ob: int, Xb) -> None:
    """The traction link of bogie i: longitudinal stiffness, shared by its points."""
    tl = b.params.traction_link
    points = b.mount_points(f"traction_{i + 1}")
    n_tl = len(np.atleast_1d(b.carbody.mounts[f"traction_{i + 1}"]))
    for k, (pt, nd) in enumerate(points):
        b.cartesian(f"traction_link_{i + 1}" + (f"_{k}" if k else ""), b.body_marker(ob, pt - Xb),
                    b.carbody_marker(nd), k=(tl.stiffness / n_tl, 0, 0))


def _yaw_dampers(b: Builder, i: int, ob: int, Xb) -> None:
    """The yaw dampers of bogie i, longitudinal: Maxwell elements (series
    stiffness and dashpot, internal point ``yaw_damper_<i><s>.s``) or their
    Kelvin-Voigt equivalent at ``yaw_damper.equivalent_frequency``."""
    yd = b.params.yaw_damper
    yaw = _by_side(b.mount_points(f"yaw_{i + 1}"))
    n_yd = len(yaw)
    for s, (pt, nd) in sorted(yaw.items()):
        name = f"yaw_damper_{i + 1}{s}"
        mbog, mcb = b.body_marker(ob, pt - Xb), b.carbody_marker(nd)
        if b.opt.yaw_damper == "kelvin-voigt":
            K_ed, C_ed = maxwell_equivalent(yd.damping, yd.series_stiffness,
                                            yd.equivalent_frequency)
            b.cartesian(name, mbog, mcb, k=(K_ed / n_yd, 0, 0), d=(C_ed / n_yd, 0, 0))
        else:
            mx = add_maxwell(b.mbs, mbog, mcb, pt, yd.series_stiffness / n_yd, yd.damping / n_yd)
            b.add_node(name, mx["node"], ("s",))
            b.add_object(name + ".internal", mx["body"])
            b.add_object(name + ".spring", mx["spring"])
            b.add_object(name + ".dashpot", mx["dashpot"])
            b.element(name, LINEAR, mx["spring"], mx["dashpot"])


def add_converter(b: Builder) -> Part:
    """The converter box (rigid, 6 DOF) on its elastic hangers under the floor:
    mount frequency ``converter.mount_frequency`` (x 10 for ``"stiff"``);
    nothing for ``converter="none"``."""
    p, opt = b.params, b.opt
    part = b.part("converter")
    if opt.converter == "none":
        return part
    cv = p.converter
    hangers = b.mount_points("converter")
    nh = len(hangers)
    xc = float(np.mean([pt[0] for pt, _ in hangers]))
    pos_cv = np.array([xc, 0.0, cv.height])
    _, o = b.rigid_body("converter", pos_cv, cv.mass, box_inertia(cv.mass, cv.size))
    f_mount = cv.mount_frequency * (10.0 if opt.converter == "stiff" else 1.0)
    k, d = mount_coefficients(cv.mass, f_mount, cv.mount_damping_ratio, nh,
                              CONVERTER_HORIZONTAL_RATIO)
    for j, (pt, nd) in enumerate(hangers):
        b.cartesian(f"converter_mount_{j + 1}", b.body_marker(o, pt - pos_cv),
                    b.carbody_marker(nd), k=k, d=d)
    return part


def add_underfloor(b: Builder) -> Part:
    """The ``[[underfloor]]`` equipment (:mod:`saps.detailed.underfloor`): per
    item a rigid box (6 DOF, ``underfloor<i>``) on 4 elastic hangers on the
    converter's hanger lines; for a vehicle without such items an empty part,
    not entered in ``model.parts`` (the default model keeps its parts)."""
    p = b.params
    if not p.underfloor:
        return Part("underfloor")
    part = b.part("underfloor")
    if "converter" not in b.carbody.mounts:
        raise SapsInputError("under-floor equipment hangs on the converter's hanger lines",
                             key="carbody.mounts['converter']", value=sorted(b.carbody.mounts),
                             allowed="a car-body with a 'converter' mount")
    conv_patches = (getattr(b.carbody, "mount_patches", None) or {}).get("converter")
    for i, eq in enumerate(p.underfloor):
        name = f"underfloor{i + 1}"
        hangers = hanger_points(eq, i, b.carbody_nodes, b.carbody.mounts["converter"],
                                conv_patches)
        pos = np.array([float(np.mean([pt[0] for pt, _ in hangers])), 0.0, eq.height])
        _, o = b.rigid_body(name, pos, eq.mass, box_inertia(eq.mass, eq.size))
        k, d = mount_coefficients(eq.mass, eq.mount_frequency, eq.mount_damping_ratio,
                                  len(hangers), CONVERTER_HORIZONTAL_RATIO)
        for j, (pt, nd) in enumerate(hangers):
            b.cartesian(f"{name}_mount_{j + 1}", b.body_marker(o, pt - pos),
                        b.carbody_marker(nd), k=k, d=d)
    return part


def add_sensors(b: Builder) -> Part:
    """The 7 accelerometers of Fig. 9 (car-body floor front, centre, rear at
    the mesh node nearest y = 0; bogie frames front, rear), per wheel
    the damper elongation speed, the passive damper force and the contact
    force, and the force of each Maxwell yaw damper (all stored internally,
    read by :func:`simulate_detailed`)."""
    exu, eii, mbs, model, p = b.exu, b.eii, b.mbs, b.model, b.params
    OVT = exu.OutputVariableType
    part = b.part("sensors")
    cnodes = b.carbody_nodes
    floor_nodes = {}
    for pos in ("front", "centre", "rear"):
        idx = [int(i) for i in np.atleast_1d(b.carbody.mounts[f"floor_{pos}"])]
        floor_nodes[pos] = idx[int(np.argmin(np.abs(cnodes[idx, 1])))]
    model._ffrf["floor_nodes"] = floor_nodes
    for pos, nd in floor_nodes.items():
        b.add_sensor(f"floor_{pos}", mbs.AddSensor(eii.SensorSuperElement(
            bodyNumber=model.objects["carbody"], meshNodeNumber=nd, storeInternal=True,
            outputVariableType=OVT.Acceleration)))
    for i in range(2):
        for k, xb in zip(("front", "rear"), p.sensors.bogie_positions):
            b.add_sensor(f"bogie{i + 1}_{k}", mbs.AddSensor(eii.SensorBody(
                bodyNumber=model.objects[f"bogie{i + 1}"], localPosition=[float(xb), 0.0, 0.0],
                storeInternal=True, outputVariableType=OVT.Acceleration)))
    for d, name in zip(model.dampers, model.wheel_names):
        b.add_sensor(f"damper_{name}_velocity", mbs.AddSensor(eii.SensorObject(
            objectNumber=d, storeInternal=True, outputVariableType=OVT.Velocity)))
        if not model.semi_active:
            b.add_sensor(f"damper_{name}_force", mbs.AddSensor(eii.SensorObject(
                objectNumber=d, storeInternal=True, outputVariableType=OVT.Force)))
    for (oh, _), name in zip(model.contacts, model.wheel_names):
        b.add_sensor(f"contact_{name}", mbs.AddSensor(eii.SensorObject(
            objectNumber=oh, storeInternal=True, outputVariableType=OVT.Force)))
    for name in yaw_damper_names(model):
        # the Maxwell element's series spring: its force is the damper's (x component:
        # on the bogie, forward positive)
        b.add_sensor(f"{name}_force", mbs.AddSensor(eii.SensorObject(
            objectNumber=model.objects[name + ".spring"], storeInternal=True,
            outputVariableType=OVT.Force)))
    return part


def finish(b: Builder) -> DetailedModel:
    """Close the assembly: the static-only holds, the car-body patch nodes,
    ``Assemble``, the name of every ODE2 coordinate, the participation groups, the linear kinematic
    maps of the dampers and sensors, the static equilibrium and, with
    ``suspension="fast"``, the fast path (:mod:`saps.detailed.fastpath`)."""
    model, mbs = b.model, b.mbs
    b.add_static_holds()
    b.commit_carbody_nodes()
    b.current = None
    mbs.Assemble()
    model.coords = _coordinate_names(mbs, b.coord_names)
    model.groups = _groups(model.coords)
    model._J_damper, model._J_sensor = _kinematic_maps(model, b.carbody_nodes, b.X_axle,
                                                       b.X_bogie)
    if model.semi_active:
        model._damper_map = _semi_active_map(model)
        model._damper_object = model.objects["semi_active_forces"]
    static_equilibrium(model)
    if b.opt.suspension == "fast":
        apply_fast_path(model)
    return model


def _coordinate_names(mbs, coord_names) -> tuple:
    names = {}
    for nd, cn in coord_names.items():
        i0 = mbs.GetNodeODE2Index(nd)
        for k, nm in enumerate(cn):
            names[i0 + k] = nm
    n_ode2 = mbs.systemData.ODE2Size()
    if sorted(names) != list(range(n_ode2)):
        raise RuntimeError("internal: unnamed ODE2 coordinates")
    return tuple(names[i] for i in range(n_ode2))


def _groups(coords) -> dict:
    def sel(pred):
        return tuple(cn for cn in coords if pred(cn))
    groups = {
        "carbody_bending": sel(lambda s: s.startswith("carbody.q")),
        "carbody_rigid": sel(lambda s: s.startswith("carbody.") and s.split(".")[1] in RIGID),
        "bogie_bounce": sel(lambda s: s.startswith("bogie") and s.endswith(".z")),
        "bogie_pitch": sel(lambda s: s.startswith("bogie") and s.endswith(".ry")),
        "bogie_longitudinal": sel(lambda s: s.startswith("bogie") and s.endswith(".x")),
        "bogie_lateral": sel(lambda s: s.startswith("bogie") and s.split(".")[1] in ("y", "rx", "rz")),
        "wheelset": sel(lambda s: s.startswith("wheelset")),
        "converter": sel(lambda s: s.startswith("converter")),
        "yaw_damper_internal": sel(lambda s: s.startswith("yaw_damper")),
        "air_spring_internal": sel(lambda s: s.startswith("air_spring")),
    }
    underfloor = sel(lambda s: s.startswith("underfloor"))
    if underfloor:      # only with [[underfloor]] items: default outputs keep their keys
        groups["underfloor"] = underfloor
    return groups


def _kinematic_maps(model, cnodes, X_axle, X_bogie):
    """Linear maps (nominal geometry) for the damper speeds and the 7 sensors."""
    p = model.params
    R, Hb = p.wheelset.wheel_radius, p.bogie.cg_height
    rows = []
    for j in range(4):
        i = j // 2
        for sy in (1.0, -1.0):
            y = sy * PRIMARY_HALF_SPACING
            top = model.point_map(f"bogie{i + 1}",
                                  (X_axle[j] - X_bogie[i], y, R + PRIMARY_DAMPER_LENGTH - Hb))[2]
            bot = model.point_map(f"wheelset{j + 1}", (0.0, y, 0.0))[2]
            rows.append(top - bot)
    J_damper = np.array(rows)
    psi = model._ffrf["modeBasis"]
    iq = [model.coordinate_index(f"carbody.q{k + 1}") for k in range(model._ffrf["n_modes"])]
    sens = []
    for pos in ("front", "centre", "rear"):
        nd = model._ffrf["floor_nodes"][pos]
        r = model.point_map("carbody", cnodes[nd])[2]
        r[iq] += psi[3 * nd + 2, :]
        sens.append(r)
    for i in range(2):
        for xb in p.sensors.bogie_positions:
            sens.append(model.point_map(f"bogie{i + 1}", (float(xb), 0.0, 0.0))[2])
    return J_damper, np.array(sens)


def _semi_active_map(model) -> np.ndarray:
    """36 x 8: damper forces -> generalised forces on the bogies and wheelsets
    (``J^T`` restricted to their coordinates)."""
    mbs = model.mbs
    cols = np.concatenate([mbs.GetNodeODE2Index(model.nodes[nm]) + np.arange(6)
                           for nm in SEMI_ACTIVE_FORCE_BODIES])
    outside = np.delete(model._J_damper, cols, axis=1)
    if np.any(outside != 0):
        raise RuntimeError("internal: a damper speed depends on coordinates outside "
                           "the bogies and wheelsets")
    return np.ascontiguousarray(model._J_damper[:, cols].T)   # 36 x 8


# ------------------------------------------------------------------ entry point
def _checked_inputs(params, carbody, speed, semi_active, track_profile, opt):
    """The checked speed [m/s] and the car-body (default: the FE modes)."""
    V = check_speed(speed)
    if not isinstance(semi_active, (bool, np.bool_)):
        raise SapsInputError("semi_active must be True or False", key="semi_active",
                             value=semi_active)
    if track_profile is not None:
        from ..track import Profile
        if not isinstance(track_profile, Profile):
            raise SapsInputError("track_profile must be a saps.track.Profile", key="track_profile",
                                 value=type(track_profile).__name__)
    if carbody is None:
        from .carbody import carbody_modes
        carbody = carbody_modes(params)
    for attr in ("fem", "mounts"):
        if not hasattr(carbody, attr):
            raise SapsInputError("car-body object lacks an attribute", key=f"carbody.{attr}",
                                 allowed="fem, mounts (CarbodyModes interface)")
    needed = list(REQUIRED_MOUNTS) + (["converter"] if opt.converter != "none" else [])
    missing = [m for m in needed if m not in carbody.mounts]
    if missing:
        raise SapsInputError("car-body has no such mount", key=f"carbody.mounts['{missing[0]}']",
                             allowed=", ".join(needed))
    return V, carbody


def build_detailed(params: VehicleParams, carbody=None, *, speed: float, track_profile=None,
                   semi_active: bool = False, options=None, varying_speed: bool = False,
                   **option_kwargs) -> DetailedModel:
    """Assemble the detailed vehicle model and solve its static equilibrium.

    Parameters
    ----------
    params : VehicleParams
    carbody : CarbodyModes-like, optional
        Object with ``fem`` (an ``exudyn.FEM.FEMinterface`` holding the mode
        basis), ``nodes`` (n x 3, vehicle frame) and ``mounts`` (name ->
        node indices: ``secondary_1/2``, ``traction_1/2``, ``yaw_1/2``,
        ``converter``, ``floor_front/centre/rear``).  Default:
        ``saps.detailed.carbody.carbody_modes(params)``; see also
        :func:`~saps.detailed.beam.beam_carbody`.
    speed : float
        Running speed [m/s] (creep damping ``f11/V``, track input).
    track_profile : saps.track.Profile, optional
        The track for :func:`~saps.detailed.solve.simulate_detailed` (default:
        a perfect track).
    semi_active : bool
        Replace the passive primary vertical dampers by force elements
        whose forces the pre-step hook sets (:meth:`DetailedModel.set_damper_forces`).
    options : DetailedOptions or dict, optional
        Modelling options; also accepted as keywords (``yaw_damper=...``).
        :data:`~saps.detailed.options.CROSS_CHECK_OPTIONS` gives the
        7-DOF-Coupling configuration.
    varying_speed : bool
        For a run with a speed profile: a second creep damper per wheel,
        force-free at the build speed ``speed``, whose damping
        :meth:`DetailedModel.set_running_speed` sets to ``f11/V - f11/speed``
        (the creep dampers themselves are part of the fast path's linear
        force, fixed at the build speed).  Outside such runs it does nothing.

    Returns
    -------
    DetailedModel
        At its static equilibrium (initial state of every run);
        ``model.parts`` holds what each step made, ``model.elements`` every
        force element with its kind.

    Raises
    ------
    SapsInputError
        Bad speed, unknown option or value, incomplete car-body object.
    SimulationError
        The static equilibrium could not be found.
    """
    wall0 = _time.perf_counter()
    if not isinstance(params, VehicleParams):
        raise SapsInputError("params must be a VehicleParams (saps.params.load_vehicle)",
                             key="params", value=type(params).__name__)
    opt = make_options(options, **option_kwargs)
    V, carbody = _checked_inputs(params, carbody, speed, semi_active, track_profile, opt)
    b = Builder(params, carbody, opt, speed=V, semi_active=bool(semi_active),
                track_profile=track_profile, varying_speed=varying_speed)
    add_carbody(b)
    add_bogies(b)
    add_wheelsets(b)
    add_primary(b)
    add_secondary(b)
    add_converter(b)
    add_underfloor(b)
    add_sensors(b)
    model = finish(b)
    model.build_time_s = _time.perf_counter() - wall0
    return model
