"""Under-floor equipment on its own mounts ([[underfloor]], saps.detailed.underfloor).

References, independent of the code:

* the box on its 4 hangers, against a rigid free car-body of mass M and pitch
  inertia J (centre of gravity x_g), is a 2-DOF oscillator whose vertical mode is

      omega^2 = k_z (1/m + 1/M + (x - x_g)^2 / J),   k_z = m (2 pi f_mount)^2

  (the car-body's own suspension, 1.2 Hz, and the bogies are far below 16 Hz);
* mass bookkeeping: the car-body FE loses exactly the equipment mass, all of it
  from the underframe, and the rigid-converter FE has the whole carbody.mass.
"""

import numpy as np
import pytest

from saps.errors import SapsInputError
from saps.params import load_vehicle, vehicle_from_dict, with_changes

ITEM = dict(name="auxiliary converter", mass=1000.0, mount_frequency=16.0,
            mount_damping_ratio=0.05, x=3.0, height=0.9, size=[2.0, 2.0, 0.6],
            hanger_spacing=1.8)


def _with_items(p, *items, carbody_mass=None):
    d = p.model_dump(exclude={"source", "digest"})
    d["underfloor"] = [dict(ITEM, **it) for it in items]
    if carbody_mass is not None:
        d["carbody"]["mass"] = carbody_mass
    return vehicle_from_dict(d, source="test")


def test_default_vehicle_has_none_and_dumps_as_before():
    p = load_vehicle()
    assert p.underfloor == []
    assert "underfloor" not in p.model_dump()       # hashes of the default stay as they were
    q = _with_items(p, {})
    assert q.model_dump()["underfloor"][0]["mass"] == 1000.0
    assert with_changes(q, **{"underfloor.0.mass": 800.0}).underfloor[0].mass == 800.0
    with pytest.raises(SapsInputError):
        with_changes(q, **{"underfloor.1.mass": 800.0})


def test_bad_items_name_the_key():
    p = load_vehicle()
    with pytest.raises(SapsInputError, match="underfloor.x"):
        _with_items(p, {"x": 8.2})                   # hangers over the bogie
    with pytest.raises(SapsInputError, match="underfloor.mass"):
        _with_items(p, {"mass": 20000.0}, {"mass": 20000.0})
    with pytest.raises(SapsInputError, match="underfloor.size"):
        _with_items(p, {"size": [1.0, 2.0]})
    with pytest.raises(SapsInputError, match="converter.size"):
        with_changes(p, **{"converter.size": [3.0, 2.2]})


def test_fe_takes_the_mass_from_the_underframe():
    from saps.detailed.carbody.mesh import GROUPS, build_carbody_fe
    p = load_vehicle()
    q = _with_items(p, {}, {"x": -4.0, "mass": 600.0})
    fe0, fe1 = build_carbody_fe(p), build_carbody_fe(q)
    assert fe1.mass == pytest.approx(p.carbody.mass - p.converter.mass - 1600.0, rel=1e-12)
    vol = _volumes(fe0)
    for g, name in enumerate(GROUPS):
        sel = fe0.element_group == g
        dm = np.sum((fe0.element_density[sel] - fe1.element_density[sel]) * vol[sel])
        # underframe parts together lose 1600 kg, the rest nothing
        if name not in ("sole_bars", "longitudinal_beams", "cross_beams", "end_beams",
                        "bolsters"):
            assert dm == pytest.approx(0.0, abs=1e-6)
    uf = np.isin(fe0.element_group, [GROUPS.index(n) for n in
                                     ("sole_bars", "longitudinal_beams", "cross_beams",
                                      "end_beams", "bolsters")])
    assert np.sum((fe0.element_density[uf] - fe1.element_density[uf]) * vol[uf]) \
        == pytest.approx(1600.0, rel=1e-9)
    # rigid: converter and items back on their hanger nodes, at their own centres
    rig = build_carbody_fe(q, converter="rigid")
    assert rig.mass == pytest.approx(q.carbody.mass, rel=1e-12)
    m_fe = fe1.mass
    x_g = (m_fe * fe1.cg[0] + 1000.0 * 3.0 + 600.0 * -4.0) / q.carbody.mass
    assert rig.cg[0] == pytest.approx(x_g, abs=1e-9)


def _volumes(fe):
    from saps.detailed import fe as _fe
    return _fe.hex8_volumes(fe.nodes[fe.elements])


def test_too_heavy_for_the_underframe():
    from saps.detailed.carbody.mesh import build_carbody_fe
    p = _with_items(load_vehicle(), {"mass": 2500.0}, {"mass": 2500.0, "x": -3.0})
    with pytest.raises(SapsInputError, match="underfloor.mass"):
        build_carbody_fe(p)


def test_hangers_clear_of_the_converter():
    from saps.detailed.carbody import carbody_modes
    from saps.detailed.underfloor import hanger_points
    p = load_vehicle()
    cb = carbody_modes(p)
    q = _with_items(p, {"x": 2.0})                   # hanger at 1.1 m: on the converter's
    with pytest.raises(SapsInputError, match="underfloor.0.x"):
        hanger_points(q.underfloor[0], 0, cb.nodes, cb.mounts["converter"],
                      cb.mount_patches["converter"])
    pts = hanger_points(_with_items(p, {}).underfloor[0], 0, cb.nodes, cb.mounts["converter"],
                        cb.mount_patches["converter"])
    xs = sorted({round(float(pt[0]), 6) for pt, _ in pts})
    assert len(pts) == 4 and len(xs) == 2
    assert abs(xs[0] - 2.1) <= 0.15 and abs(xs[1] - 3.9) <= 0.15   # nearest grid line
    r = max(np.max(np.hypot(*(cb.nodes[pn][:, :2] - cb.nodes[k][:2]).T))
            for k, pn in zip(cb.mounts["converter"], cb.mount_patches["converter"]))
    for pt, nd in pts:                               # patches as the converter's: same face, radius
        assert len(nd) >= 3 and np.allclose(cb.nodes[nd, 2], cb.nodes[cb.mounts["converter"][0], 2])
        assert np.max(np.hypot(*(cb.nodes[nd][:, :2] - pt[:2]).T)) <= r + 0.16


def test_mount_frequency_against_the_two_dof_closed_form():
    """The item on a rigid (stiffened) car-body: its vertical mode at
    f sqrt(1 + m/M + m dx^2/J) for the 2-DOF oscillator above, damping ratio
    zeta f_coupled / f (k and c see the same reduced mass).

    The car-body's flexible modes are raised 5 x (bending 48 Hz) and the
    converter hangers stiffened 10 x; the flexible modes still lower the item's
    frequency by about (f / 48 Hz)^2 x m / M_modal ~ 0.3 %, hence 0.5 %.  Planar:
    the item's roll (18.6 Hz) and yaw modes are held."""
    from saps.detailed.carbody import carbody_modes
    from saps.detailed.linear import detailed_modes
    p = load_vehicle()
    cb = carbody_modes(p)                            # the default FE: the car is 1 t heavier
    m = ITEM["mass"]
    q = _with_items(p, {}, carbody_mass=p.carbody.mass + m)
    modes = detailed_modes(q, carbody=cb, speed=230 / 3.6, fmax=30.0, converter="stiff",
                           carbody_frequency_scale=5.0, planar=True)
    near = [md for md in modes if 12.0 < md.frequency_hz < 20.0]
    f = max(near, key=lambda md: md.participation.get("underfloor", 0.0))
    # rigid car-body: FE + stiff converter, as a vertical force at x sees it
    mc, hc = p.converter.mass, p.converter.height
    M = cb.mass + mc
    cg = (cb.mass * np.asarray(cb.cg) + mc * np.array([0.0, 0.0, hc])) / M
    L, _, H = p.converter.size
    J = (cb.inertia[1, 1] + cb.mass * ((cb.cg[0] - cg[0]) ** 2 + (cb.cg[2] - cg[2]) ** 2)
         + mc * (L ** 2 + H ** 2) / 12 + mc * (cg[0] ** 2 + (hc - cg[2]) ** 2))
    x_item = np.mean([pt[0] for pt in _hanger_xs(q, cb)])
    ratio = np.sqrt(1 + m / M + m * (x_item - cg[0]) ** 2 / J)
    assert f.participation["underfloor"] > 0.9
    assert f.frequency_hz == pytest.approx(ITEM["mount_frequency"] * ratio, rel=5e-3)
    assert f.damping_ratio == pytest.approx(ITEM["mount_damping_ratio"] * ratio, rel=0.03)


def _hanger_xs(q, cb):
    from saps.detailed.underfloor import hanger_points
    return [pt for pt, _ in hanger_points(q.underfloor[0], 0, cb.nodes, cb.mounts["converter"],
                                          cb.mount_patches["converter"])]
