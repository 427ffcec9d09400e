r"""The detailed vehicle model in Exudyn: the stand-in for the paper's FMBS (§3.1).

One flexible car-body (``ObjectFFRFreducedOrder`` from the car-body modes),
two rigid bogie frames, four rigid wheelsets (each with its two axleboxes),
an elastically suspended converter box, and every suspension element of
the vertical/longitudinal plane as a real 3-D force element::

    side view, x forward (left), z up; vehicle frame = global frame, origin at
    the car-body centre at top-of-rail level

                     converter (rigid box on 4 elastic hangers, under the floor)
   ____________________________[=====]______________________________________
  |  car-body: ObjectFFRFreducedOrder (rigid frame Rxyz + flexible modes q)  |
  |___AS__TL__YD_____________________________________________AS__TL__YD______|
      |   |   |  air springs AS (x,y,z stiffness, z damping)  |   |   |
      |  link  Maxwell yaw damper: bogie --Kd-- o --Cd-- car-body (o: 1-D
      |   |   |                            internal point of negligible mass)
   [  bogie 1 (rigid, 6 DOF)  ]                            [  bogie 2  ]
    P    P  primary: springs (x,y,z) + vertical dampers      P     P
   (o)  (o) wheelsets (rigid, x z roll spin; y and yaw held) (o)   (o)
   ~~~~~~~~ Hertz contact per wheel + longitudinal creep ~~~~~~~~~~~~~~~~~~
            rail level z_j(t) = z(s0 + V t + X_j): the track moves, the
            vehicle stays at x = 0

Conventions
-----------
* SI units; x forward, y left, z up; heights above top of rail.  Front
  bogie at X = +Lt, axle j at X_j = [Lt+Lw, Lt-Lw, -Lt+Lw, -Lt-Lw].
* Exudyn's Tait-Bryan rotation coordinates are used for every rigid node
  (``NodeRigidBodyRxyz``; ``ComputeLinearizedSystem`` is not reliable with
  rotation-vector nodes).  A positive ``ry`` turns +z towards +x, i.e. it is
  nose-**down**: the saps pitch (positive nose-up) is ``theta = -ry``.  For
  the wheelsets, ``ry`` is the perturbation of the rolling angle (forward
  rolling positive).
* Damper sign convention as :mod:`saps.damper`: elongation speed
  ``v_P = (bogie point) - (axlebox)`` vertical speed, ``F`` is the force on
  the bogie, positive up (a passive damper gives ``F = -c v_P``).

Wheel-rail
----------
Vertical: a Hertz spring per wheel, ``delta = G P^(2/3)`` with
``G = hertz_coefficient R^-0.149``, i.e. ``P = (delta/G)^(3/2)`` for
``delta > 0`` and ``P = 0`` otherwise (loss of contact, counted and reported
by :func:`simulate_detailed`), plus a small contact damping that stands for
the track damping that a rigid rail does not have.

Longitudinal: linearised Kalker creep, ``F = -f11 v_slip / V`` per wheel.
The wheel spin is a degree of freedom (the wheelset ``ry``): the slip is the
velocity of the wheel's contact point, ``v_slip = x_w' - R ry'``, so a
wheelset can surge by rolling and the creep acts as a damper between surge
and spin (this is what a SIMPACK wheelset with 6 DOF does).  With
``wheelset_spin=False`` the rolling speed is fixed (``ry`` held) and
``v_slip`` is the wheelset surge velocity: the creep becomes a damper of
``2 f11/V`` per wheelset to the ground, which over-restrains the surge at
8-12 Hz (see :mod:`saps.detailed.linear` for the comparison).  Lateral
guidance is not modelled: the wheelset lateral and yaw coordinates are held.

Static equilibrium
------------------
:func:`build_detailed` solves the static problem under gravity, then
preloads every spring (Cartesian offsets) and the Hertz contacts so that
the rigid-body geometry at rest is the nominal one; the car-body keeps its
elastic sag (modal coordinates).  The equilibrium is the initial state of
every run and the linearisation point of :mod:`saps.detailed.linear`.

Only :mod:`saps.detailed` imports exudyn.

Layout
------
This module is the front door: it re-exports the public names of the
modules that hold them (see ``docs/detailed_layout.md``):

- :mod:`~saps.detailed.options`: :class:`DetailedOptions`,
  :func:`make_options`, :data:`CROSS_CHECK_OPTIONS`, the assumed values [A]/[R];
- :mod:`~saps.detailed.beam`: :func:`beam_carbody` (the Euler-beam car-body);
- :mod:`~saps.detailed.assembly`: :func:`build_detailed` as named build steps;
- :mod:`~saps.detailed.elements`: :func:`add_maxwell`, the element registry;
- :mod:`~saps.detailed.model`: :class:`DetailedModel`;
- :mod:`~saps.detailed.static`: the static equilibrium;
- :mod:`~saps.detailed.solve`: :func:`simulate_detailed`, :func:`detailed_track`;
- :mod:`~saps.detailed.settings`: the Exudyn solver settings;
- :mod:`~saps.detailed.fastpath`: the fast path (the default
  ``suspension="fast"``; ``"connectors"`` is the reference path);
- :mod:`~saps.detailed.ffrf`, :mod:`~saps.detailed.rail`: the car-body's
  FFRF interface (cached) and the rail input.
"""

from .assembly import Builder, Part, build_detailed
from .beam import (BEAM_CONVERTER_HANGER_HEIGHT, BEAM_CONVERTER_HANGERS, BEAM_FLOOR_HEIGHT,
                   BEAM_MASS_HALF_WIDTH, BEAM_SEAT_HEIGHT, BeamCarbody, beam_carbody)
from .elements import ELEMENT_KINDS, Element, add_maxwell
from .ffrf import FFRF_CACHE_VERSION
from .model import SEMI_ACTIVE_FORCE_BODIES, DetailedModel
from .options import (AIR_SPRING_HALF_SPACING, BOGIE_ROLL_INERTIA, BOGIE_YAW_INERTIA,
                      CONTACT_DAMPING_RATIO, CONVERTER_HORIZONTAL_RATIO,
                      CONVERTER_MODELS, CROSS_CHECK_OPTIONS, GRAVITY, LONGITUDINAL_MODELS,
                      MAXWELL_INTERNAL_MASS, PRIMARY_DAMPER_LENGTH, PRIMARY_HALF_SPACING,
                      PRIMARY_LATERAL_STIFFNESS, RIGID, SPEED_RANGE_KMH, SURGE_MODELS,
                      SUSPENSION_MODELS,
                      WHEELSET_MODELS, WHEELSET_ROLL_INERTIA, WHEELSET_SPIN_INERTIA,
                      YAW_DAMPER_HALF_SPACING, YAW_DAMPER_MODELS, DetailedOptions, make_options)
from .settings import NEWTON_RELATIVE_TOLERANCE, NEWTON_TOLERANCE
from .solve import DT_RANGE, constant_damping_hook, detailed_track, simulate_detailed

__all__ = [
    "build_detailed", "simulate_detailed", "detailed_track", "constant_damping_hook",
    "DetailedModel", "DetailedOptions", "make_options", "CROSS_CHECK_OPTIONS",
    "beam_carbody", "BeamCarbody", "add_maxwell", "Element", "ELEMENT_KINDS", "Builder", "Part",
    "SEMI_ACTIVE_FORCE_BODIES", "NEWTON_TOLERANCE", "NEWTON_RELATIVE_TOLERANCE", "DT_RANGE",
    "FFRF_CACHE_VERSION", "GRAVITY", "RIGID", "SPEED_RANGE_KMH",
    "PRIMARY_HALF_SPACING", "AIR_SPRING_HALF_SPACING", "YAW_DAMPER_HALF_SPACING",
    "PRIMARY_LATERAL_STIFFNESS", "PRIMARY_DAMPER_LENGTH", "BOGIE_ROLL_INERTIA",
    "BOGIE_YAW_INERTIA", "WHEELSET_ROLL_INERTIA", "WHEELSET_SPIN_INERTIA",
    "CONVERTER_HORIZONTAL_RATIO", "MAXWELL_INTERNAL_MASS", "CONTACT_DAMPING_RATIO",
    "YAW_DAMPER_MODELS", "WHEELSET_MODELS", "LONGITUDINAL_MODELS", "CONVERTER_MODELS",
    "SURGE_MODELS", "SUSPENSION_MODELS", "BEAM_SEAT_HEIGHT", "BEAM_FLOOR_HEIGHT", "BEAM_CONVERTER_HANGERS",
    "BEAM_CONVERTER_HANGER_HEIGHT", "BEAM_MASS_HALF_WIDTH",
]
