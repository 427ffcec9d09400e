"""Static equilibrium of the detailed model under gravity, with preloads.

The equilibrium is the initial state of every run and the linearisation
point of :mod:`saps.detailed.linear`; :func:`static_equilibrium` is the last
build step of :func:`saps.detailed.assembly.build_detailed`.
"""

from __future__ import annotations

import numpy as np

from ..errors import SimulationError
from .settings import quiet_console, static_settings


def static_equilibrium(model) -> None:
    """Static equilibrium with preloads that keep the nominal rigid geometry.

    1. Solve the static problem under gravity (the wheelsets' spin held, and
       the front wheelset's surge: the creep gives them no static stiffness;
       holding one surge only fixes the vehicle's longitudinal position without
       bracing the wheelsets against each other, so the free-rolling vehicle
       starts in equilibrium, with no longitudinal force).
    2. Preload: shift every Cartesian spring's offset (and the Hertz
       contacts' reference) by its static elongation, so that at the nominal
       geometry each element carries its static force.
    3. Reset the rigid coordinates to nominal (keep the car-body sag),
       solve again (moment-arm corrections only) and store the result as
       the initial state.

    Rotating arms (``primary_arm_*``) act as longitudinal springs at the axle
    centre (their Cartesian spring's x stiffness) during steps 1-3, so that
    the weight goes through the coil springs (:func:`_arms_as_axle_springs`);
    inclined again, they are preloaded with the (longitudinal) force they
    take from the nominal state, and the state is solved once more.
    """
    import exudyn as exu
    mbs = model.mbs
    ss = static_settings()
    for o in model._static_constraints:
        mbs.SetObjectParameter(o, "activeConnector", True)

    def solve(stage):
        with quiet_console():
            try:
                ok = mbs.SolveStatic(ss, updateInitialValues=True)
            except Exception as exc:          # exudyn raises on a failed solve
                raise SimulationError(f"static equilibrium failed ({stage}): {exc}") from None
        q = np.asarray(mbs.systemData.GetODE2Coordinates())
        if not ok or not np.all(np.isfinite(q)):
            raise SimulationError(f"static equilibrium failed ({stage})")
        return q

    arms = _arms_as_axle_springs(model)
    solve("gravity")
    cart = [o for o in range(mbs.systemData.NumberOfObjects())
            if mbs.GetObject(o)["objectType"] == "ConnectorCartesianSpringDamper"]
    sag = [i for i, nm in enumerate(model.coords) if nm.startswith("carbody.q")]
    q = _preload_cartesian(model, cart)
    # 3. from the nominal state: only moment-arm corrections remain
    q = solve("preloaded")
    if arms:
        _restore_arms(model, arms)
        q = solve("arms")
        _preload_arms(model, arms, q)          # their (longitudinal) static force
        _preload_cartesian(model, cart)        # and the moments it puts on the bogies
        q = solve("arms preloaded")
    for o in model._static_constraints:
        mbs.SetObjectParameter(o, "activeConnector", False)
    loads = model.wheel_loads()
    rigid = [i for i, nm in enumerate(model.coords) if not nm.startswith("carbody.q")]
    model.static = {
        "wheel_loads_n": loads,
        "total_wheel_load_n": float(loads.sum()),
        "weight_n": float(model.options.gravity * model.total_mass()),
        "max_rigid_offset": float(np.max(np.abs(q[rigid]))) if rigid else 0.0,
        "carbody_sag_q": q[sag],
    }
    if model.contacts:
        G = model._hertz["G"]
        model.static["contact_compression_m"] = G * np.clip(loads, 0, None) ** (2 / 3)



def _arms_as_axle_springs(model) -> list:
    """Swap every rotating arm's stiffness onto the x stiffness of the axlebox's
    Cartesian spring (``primary_spring_*``), for the preload: inclined, an arm
    would take a share of the weight while the bogie sags in step 1 and, not
    preloaded, leave the nominal state off equilibrium.  Returns what
    :func:`_restore_arms` needs."""
    mbs, out = model.mbs, []
    for name, o in model.objects.items():
        if not name.startswith("primary_arm_"):
            continue
        spring = model.objects[name.replace("primary_arm_", "primary_spring_")]
        k = mbs.GetObjectParameter(o, "stiffness")
        kc = list(mbs.GetObjectParameter(spring, "stiffness"))
        mbs.SetObjectParameter(o, "stiffness", 0.0)
        mbs.SetObjectParameter(spring, "stiffness", [kc[0] + k, kc[1], kc[2]])
        out.append((o, spring, k, kc))
    return out


def _restore_arms(model, arms) -> None:
    for o, spring, k, kc in arms:
        model.mbs.SetObjectParameter(o, "stiffness", k)
        model.mbs.SetObjectParameter(spring, "stiffness", kc)


def _preload_arms(model, arms, q) -> None:
    """Give each arm the force of its elongation in the current state as a
    constant force."""
    import exudyn as exu
    mbs = model.mbs
    for o, *_ in arms:
        m0, m1 = mbs.GetObject(o)["markerNumbers"]
        p0, p1 = (np.asarray(mbs.GetMarkerOutput(m, exu.OutputVariableType.Position), float)
                  for m in (m0, m1))
        e = np.linalg.norm(p1 - p0) - mbs.GetObjectParameter(o, "referenceLength")
        k = mbs.GetObjectParameter(o, "stiffness")
        mbs.SetObjectParameter(o, "force", mbs.GetObjectParameter(o, "force") + k * e)


def _preload_cartesian(model, cart) -> np.ndarray:
    """Step 2: shift every Cartesian spring's offset so that at the nominal state
    (rigid coordinates nominal, car-body sag kept) it has its current (static)
    elongation, and set that state.  Exudyn's Displacement output of a
    Cartesian spring (and the user function's argument) is d = (p1 - p0) -
    offset, its force k d (the Hertz law for the contacts):
    offset_new = offset + d(q0) - d_static.  Returns q0."""
    import exudyn as exu
    mbs = model.mbs
    OVT = exu.OutputVariableType
    d_static = {o: np.asarray(mbs.GetObjectOutput(o, OVT.Displacement), float) for o in cart}
    q = np.asarray(mbs.systemData.GetODE2Coordinates())
    q0 = np.where([nm.startswith("carbody.q") for nm in model.coords], q, 0.0)
    for cfg in (exu.ConfigurationType.Initial, exu.ConfigurationType.Current):
        mbs.systemData.SetODE2Coordinates(list(q0), configuration=cfg)
    for o in cart:
        d0 = np.asarray(mbs.GetObjectOutput(o, OVT.Displacement), float)
        off = np.asarray(mbs.GetObjectParameter(o, "offset"), float)
        mbs.SetObjectParameter(o, "offset", list(off + d0 - d_static[o]))
    return q0
