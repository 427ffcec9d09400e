"""Car-body FE model: element, mesher, mass, modes, cache, Abaqus import, input errors.

References are independent of the code under test: Euler-Bernoulli beam
formulas and section centroids in closed form, box volumes of the geometry,
dense eigen-solutions, and the matrices the test itself writes to Abaqus files.
"""

import re
import time

import numpy as np
import pytest
import scipy.linalg as sl
import scipy.sparse.linalg as sla

from saps.detailed import carbody as cb
from saps.detailed import fe
from saps.errors import SapsInputError
from saps.params import load_vehicle, with_changes

P = load_vehicle()
CFG = cb.load_carbody_config()
BETA1 = 4.7300   # free-free first bending, beta_1 L


def euler_f1(EI, rhoA, L):
    return BETA1 ** 2 / (2 * np.pi * L ** 2) * np.sqrt(EI / rhoA)


def mini_case(short=False, **mesh):
    """The default car-body without openings on a coarse mesh: the same code
    paths as the default, a few seconds to solve.  ``short``: a 12 m body
    with the mass per metre of the default (for the slow Craig-Bampton)."""
    d = CFG.model_dump(exclude={"source", "digest"})
    d["windows"]["count"] = 0
    d["doors"]["centres"] = []
    d["partitions"]["x_positions"] = []
    d["cross_beams"]["x_positions"] = [1.2, -1.2]
    d["roof_ribs"]["x_positions"] = [1.2, -1.2]
    d["longitudinal_beams"]["y_positions"] = [0.7, -0.7]
    d["end_walls"]["gangway_width"] = 0.0
    d["mesh"] = {"longitudinal_size": mesh.get("dx", 1.0), "section_size": mesh.get("ds", 0.55)}
    params = P
    if short:
        s = 12.0 / P.carbody.length
        params = with_changes(P, **{"carbody.length": 12.0, "carbody.half_pivot_distance": 4.0,
                                    "carbody.mass": s * P.carbody.mass,
                                    "converter.mass": s * P.converter.mass,
                                    "sensors.carbody_positions": [4.0, 0.0, -4.0]})
    return params, cb.carbody_config_from_dict(d, source="mini")


@pytest.fixture(scope="module")
def mini(tmp_path_factory):
    """Free-free modes of the short coarse car-body, through the disk cache."""
    params, cfg = mini_case(short=True, dx=1.2, ds=0.58)
    cache = tmp_path_factory.mktemp("cache")
    t0 = time.perf_counter()
    modes = cb.carbody_modes(params, cfg, n_modes=6, cache_dir=cache)
    return {"params": params, "cfg": cfg, "cache": cache, "modes": modes,
            "time": time.perf_counter() - t0}


# ------------------------------------------------------------- element

def tube_modes(L, b, h, t, t_bot, dx, ds, n=8):
    """Rectangular tube along x, width b (y), height h (z), bottom flange
    thicker than the rest, meshed with the box mesher."""
    ys = fe.grid_lines([-b / 2, -b / 2 + t, b / 2 - t, b / 2], ds)
    zs = fe.grid_lines([-h / 2, -h / 2 + t_bot, h / 2 - t, h / 2], ds)
    xs = fe.grid_lines([0.0, L], dx)
    mesh = fe.box_mesh(xs, ys, zs, [
        ("add", (0, L, -b / 2, b / 2, -h / 2, h / 2), 0),
        ("cut", (0, L, -b / 2 + t, b / 2 - t, -h / 2 + t_bot, h / 2 - t), None)])
    E, nu, rho = 70e9, 0.3, 2700.0
    K, M = fe.assemble(mesh.nodes, mesh.hexes, E, nu, rho)
    w2, V, rigid = cb.solve_modes(K, M, n_modes=n)
    return mesh, K, M, np.sqrt(w2) / (2 * np.pi), V, rigid, (E, rho)


def test_slender_tube_matches_euler_beam_and_section_centroid():
    L, b, h, t, tb = 9.0, 0.2, 0.3, 0.01, 0.02        # L/h = 30, L/b = 45
    mesh, K, M, f, V, _, (E, rho) = tube_modes(L, b, h, t, tb, dx=0.15, ds=0.05)
    # closed-form section: flanges over the full width, webs between them
    parts = [(b, tb, -h / 2 + tb / 2), (b, t, h / 2 - t / 2)]
    hw = h - tb - t
    parts += [(2 * t, hw, -h / 2 + tb + hw / 2)]
    A = sum(w * d for w, d, _ in parts)
    zc = sum(w * d * z for w, d, z in parts) / A
    Iy = sum(w * d ** 3 / 12 + w * d * (z - zc) ** 2 for w, d, z in parts)
    Iz = (tb + t) * b ** 3 / 12 + 2 * (hw * t ** 3 / 12 + t * hw * (b / 2 - t / 2) ** 2)
    infos = cb.classify_modes(mesh.nodes, V, M=M, frequencies=f)
    vert = next(m for m in infos if m.label == "vertical bending 1")
    lat = next(m for m in infos if m.label == "lateral bending 1")
    f_v, f_l = euler_f1(E * Iy, rho * A, L), euler_f1(E * Iz, rho * A, L)
    assert vert.frequency == pytest.approx(f_v, rel=0.02)
    assert lat.frequency == pytest.approx(f_l, rel=0.02)
    assert vert.symmetry == "symmetric" and vert.fractions["vertical"] > 0.9
    # neutral axis from the mode shape = the section centroid (below mid-height)
    masses = cb.nodal_masses(M, mesh.nodes.shape[0])
    na = cb.neutral_axis_from_mode(mesh.nodes, V[:, vert.index], masses, X=L / 4)
    assert zc < -0.005
    assert na == pytest.approx(zc, abs=0.01 * h)


def test_incompatible_modes_do_not_lock_in_thin_wall_bending():
    """A flat bar bending through its thickness, ONE element through it:
    the incompatible-mode hex8 gives the Euler frequency, the plain hex8
    locks (it would make thin car-body walls far too stiff)."""
    L, b, t = 1.0, 0.04, 0.01
    xs, ys, zs = fe.grid_lines([0, L], 0.05), fe.grid_lines([0, b], 0.02), np.array([0.0, t])
    mesh = fe.box_mesh(xs, ys, zs, [("add", (0, L, 0, b, 0, t), 0)])
    E, rho = 210e9, 7850.0
    ref = euler_f1(E * b * t ** 3 / 12, rho * b * t, L)
    out = {}
    for inc in (True, False):
        K, M = fe.assemble(mesh.nodes, mesh.hexes, E, 0.3, rho, incompatible=inc)
        w2 = np.sort(sla.eigsh(K, k=7, M=M, sigma=-1.0, which="LM")[0])
        out[inc] = np.sqrt(w2[6]) / (2 * np.pi)
    assert out[True] == pytest.approx(ref, rel=0.02)
    assert out[False] > 1.5 * ref


# ------------------------------------------------------------- default car-body

@pytest.fixture(scope="module")
def default_fe():
    return cb.build_carbody_fe(P, CFG), cb.build_carbody_fe(P, CFG, converter="rigid")


def test_default_mass_and_cg_against_closed_form(default_fe):
    bare, rigid = default_fe
    c = P.carbody
    X = bare.nodes[bare.elements]
    box = np.ptp(X, axis=1)                                # element edge lengths
    vol = box.prod(axis=1)
    # structural mass: config densities x box volumes
    rho_cfg = np.array([getattr(CFG, g).density for g in cb.GROUPS])[bare.element_group]
    assert bare.info["structural_mass"] == pytest.approx(np.sum(rho_cfg * vol), rel=1e-12)
    # geometry of three parts in closed form (independent of the mesher)
    L, W = c.length, CFG.shell.width
    part = {g: vol[bare.element_group == cb.GROUPS.index(g)].sum() for g in cb.GROUPS}
    assert part["floor"] == pytest.approx(L * (W - 2 * CFG.sole_bars.width) * CFG.floor.thickness)
    assert part["roof"] == pytest.approx(L * (W - 2 * CFG.side_walls.thickness)
                                         * CFG.roof.thickness)
    w, d = CFG.windows, CFG.doors
    wall = L * (CFG.shell.roof_top - CFG.shell.floor_top) - w.count * w.width * w.height \
        - len(d.centres) * d.width * d.height
    assert part["side_walls"] == pytest.approx(2 * CFG.side_walls.thickness * wall)
    # total mass exact; CG of the matrices = CG of the element boxes
    assert bare.mass == pytest.approx(c.mass - P.converter.mass, rel=1e-10)
    m_e = bare.element_density * vol
    cg_boxes = (m_e[:, None] * X.mean(axis=1)).sum(0) / m_e.sum()
    assert np.allclose(bare.cg, cg_boxes, atol=1e-9)
    assert rigid.mass == pytest.approx(c.mass, rel=1e-10)
    cg_expected = (bare.mass * bare.cg[2] + P.converter.mass * P.converter.height) / c.mass
    assert rigid.cg[2] == pytest.approx(cg_expected, abs=1e-9)
    # the tuning target: CG with the converter at carbody.cg_height
    assert rigid.cg[2] == pytest.approx(c.cg_height, abs=0.01)


def test_mount_nodes_are_exactly_at_the_mounts(default_fe):
    bare, _ = default_fe
    Lt, n = P.carbody.half_pivot_distance, bare.nodes
    assert set(bare.mounts) == set(cb.MOUNT_NAMES)
    expect = {"secondary_1": [(Lt, 1.0), (Lt, -1.0)], "traction_1": [(Lt, 0.0)],
              "yaw_1": [(Lt, 1.35), (Lt, -1.35)], "yaw_2": [(-Lt, 1.35), (-Lt, -1.35)],
              "floor_front": [(8.75, 0.0)], "floor_centre": [(0.0, 0.0)],
              "floor_rear": [(-8.75, 0.0)]}
    for name, pts in expect.items():
        assert np.allclose(n[bare.mounts[name], :2], pts, atol=1e-12), name
    assert np.allclose(n[bare.mounts["traction_2"], 2], P.traction_link.height, atol=1e-12)
    assert np.allclose(n[bare.mounts["yaw_1"], 2], P.yaw_damper.height, atol=1e-12)
    assert np.allclose(n[bare.mounts["floor_centre"], 2], CFG.shell.floor_top, atol=1e-12)
    assert len(bare.mounts["converter"]) == 4
    for name in cb.INTERFACE_MOUNTS:
        assert all(len(p) >= 3 for p in bare.mount_patches[name]), name


def test_default_first_vertical_bending_and_the_converter_absorber():
    """The default car-body (issue 11): with the converter rigidly attached (as
    in the 7-DOF models) the first vertical bending lies in the published band
    of equipped HS car bodies, 7-12 Hz (JLFNVAC 2023, 10.1177/14613484231220189);
    the converter's vertical mount is tuned to 0.8-1.1 x the bare structure's
    bending, the absorber rule for under-floor equipment (Gong et al. 2016),
    which splits the bending into the detailed model's coupled modes.  (The
    vehicle's carbody.bending_frequency is the 7-DOF beam's, not the FE's.)
    Neutral axis and section near the paper's H_cb = 1.6 m."""
    cm = cb.carbody_modes(P, CFG, n_modes=3, converter="rigid", cache=False)
    vb = cm.first("vertical bending")
    assert vb is not None and vb.index == 0 and vb.label == "vertical bending 1"
    assert 7.0 <= vb.frequency <= 12.0
    bare = cb.carbody_modes(P, CFG, n_modes=3, converter="none", cache=False)
    f_bare = bare.first("vertical bending").frequency
    assert 0.8 <= P.converter.mount_frequency / f_bare <= 1.1
    assert cm.neutral_axis_height == pytest.approx(P.carbody.neutral_axis_height, abs=0.06)
    assert cm.info["neutral_axis_section"] == pytest.approx(P.carbody.neutral_axis_height, abs=0.05)
    assert cm.mass == pytest.approx(P.carbody.mass)


# ------------------------------------------------------------- modes, cache

def test_rigid_body_modes_of_the_free_free_model(mini):
    cm = mini["modes"]
    nodes, K, M = cm.nodes, cm.fem.GetStiffnessMatrix(), cm.fem.GetMassMatrix()
    R = fe.rigid_body_modes(nodes)
    KR = K @ R
    assert np.abs(KR).max() < 1e-10 * abs(K).max() * np.abs(R).max()
    MR = R.T @ (M @ R)
    assert np.allclose(np.diag(MR)[:3], cm.mass, rtol=1e-12)
    # the solver found exactly 6 zero-frequency modes below the flexible ones
    f_rigid = np.array(cm.info["rigid_frequencies"])
    assert f_rigid.size == 6 and f_rigid.max() < 0.01
    assert cm.frequencies[0] > 5.0
    # the flexible modes are M-orthogonal to all rigid motions
    assert np.abs(R.T @ (M @ cm.modes)).max() < 1e-6 * np.sqrt(cm.mass)


def test_cache_hit_is_fast_identical_and_a_change_misses(mini):
    first = mini["modes"]
    assert not first.from_cache and first.cache_path.exists()
    assert (mini["cache"] / ".gitignore").read_text().strip().endswith("*")
    assert not list(mini["cache"].glob(".tmp-*"))
    assert len(list(mini["cache"].glob("*.npy"))) == len(cb._BIG)
    t0 = time.perf_counter()
    again = cb.carbody_modes(mini["params"], mini["cfg"], n_modes=6, cache_dir=mini["cache"])
    dt = time.perf_counter() - t0
    assert again.from_cache and dt < 0.5, dt
    assert dt < 0.2 * mini["time"]
    assert np.array_equal(again.frequencies, first.frequencies)
    assert np.array_equal(again.modes, first.modes)
    assert abs(again.fem.GetMassMatrix() - first.fem.GetMassMatrix()).max() == 0
    assert abs(again.fem.GetStiffnessMatrix() - first.fem.GetStiffnessMatrix()).max() == 0
    assert [m.label for m in again.classification] == [m.label for m in first.classification]
    assert all(np.array_equal(again.mounts[k], first.mounts[k]) for k in first.mounts)
    assert again.neutral_axis_height == first.neutral_axis_height
    # one geometry value changed: a miss (and a different file)
    params, cfg = mini["params"], mini["cfg"]
    d = cfg.model_dump(exclude={"source", "digest"})
    d["shell"]["width"] = 3.1
    other = cb.carbody_modes(params, cb.carbody_config_from_dict(d), n_modes=1,
                             cache_dir=mini["cache"])
    assert not other.from_cache and other.cache_path != first.cache_path
    assert other.frequencies[0] != first.frequencies[0]


def test_modes_are_ready_for_ffrf_reduced_order(mini):
    import exudyn as exu
    from exudyn.FEM import ObjectFFRFreducedOrderInterface

    cm = mini["modes"]
    cms = ObjectFFRFreducedOrderInterface(cm.fem)
    assert cms.totalMass == pytest.approx(cm.mass, rel=1e-10)
    assert np.allclose(cms.chiU, cm.cg, atol=1e-8)
    # reduced matrices: identity mass and diagonal omega^2 stiffness (free-free modes)
    assert np.allclose(cms.massMatrixReduced, np.eye(cm.modes.shape[1]), atol=1e-8)
    assert np.allclose(np.diag(cms.stiffnessMatrixReduced), (2 * np.pi * cm.frequencies) ** 2,
                       rtol=1e-8)
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    obj = cms.AddObjectFFRFreducedOrder(mbs, positionRef=[0, 0, 0])
    assert "oFFRFreducedOrder" in obj


def test_craig_bampton_basis_has_interface_modes_and_bounds_free_free(mini, capfd):
    free = mini["modes"]
    cm = cb.carbody_modes(mini["params"], mini["cfg"], n_modes=4, method="craig-bampton",
                          cache=False)
    out, err = capfd.readouterr()
    assert out == "" and err == ""          # library code prints nothing (exudyn timers off)
    n_if = sum(len(cm.mount_patches[m]) for m in cb.INTERFACE_MOUNTS)
    assert n_if == 14
    assert cm.modes.shape[1] == 6 * (n_if - 1) + 4
    assert cm.fem.modeBasis["type"] == "HCBmodes"
    assert len(cm.interface_frequencies) == 4
    # Rayleigh-Ritz on a subspace: each reduced frequency bounds the full one
    # from above, and the lowest (vertical bending) is close.  (The second, the
    # racking of this short coarse body, was within 3 % before the issue-11 mass
    # distribution; it is 3.5 % high now, still bounded from above.)
    k = min(len(free.frequencies), len(cm.frequencies))
    assert k >= 3
    assert np.all(cm.frequencies[:k] >= free.frequencies[:k] * (1 - 1e-9))
    assert cm.frequencies[0] == pytest.approx(free.frequencies[0], rel=0.03)
    assert cm.frequencies[1] == pytest.approx(free.frequencies[1], rel=0.04)


def test_payload_lowers_the_fe_bending_mode(mini):
    """The payload knob on the FE car-body (issue 14): ``payload()`` raises
    ``carbody.mass``, which the FE builder smears as non-structural mass by
    the [nonstructural] fractions, at unchanged stiffness; the modes of the
    new mass have their own cache entry.  Two references for the bare body:
    (a) the Rayleigh quotient of the nominal mode with the added mass matrix,
    f/f0 = (1 + phi^T dM phi / phi^T M phi)^-1/2 (exact to first order in the
    change of the mode shape: 0.2 %); (b) the uniform-mass formula of
    saps.uncertainty, sqrt(m / (m + F m_p)) with m the bare car-body, which
    holds when the payload is spread over the mode like the body's own mass;
    it is not (the non-structural fractions differ from the structure's
    distribution: here its modal share is 1.10 x its mass share), so 3 %.
    The mini body (12 m, 16.3 t) takes the full 7.04 t: +43 %, a hard case."""
    from saps.uncertainty import payload
    params, cfg, m0 = mini["params"], mini["cfg"], mini["modes"]
    full = payload(params, 1.0)
    m1 = cb.carbody_modes(full, cfg, n_modes=6, cache_dir=mini["cache"])
    assert m1.key != m0.key and not m1.from_cache
    assert m1.mass == pytest.approx(m0.mass + params.payload.mass, rel=1e-12)
    f0, f1 = (m.first("vertical bending").frequency for m in (m0, m1))
    fe0, fe1 = cb.build_carbody_fe(params, cfg), cb.build_carbody_fe(full, cfg)
    assert abs(fe1.K - fe0.K).max() == 0.0                       # the stiffness is unchanged
    phi = m0.modes[:, m0.first("vertical bending").index]
    rq = (phi @ ((fe1.M - fe0.M) @ phi)) / (phi @ (fe0.M @ phi))
    assert f1 / f0 == pytest.approx((1 + rq) ** -0.5, rel=2e-3)
    m_bare = params.carbody.mass - params.converter.mass
    assert f1 / f0 == pytest.approx(np.sqrt(m_bare / (m_bare + params.payload.mass)), rel=0.03)
    assert f1 / f0 < 0.9


def test_match_bending_frequency_rescales_stiffness(tmp_path):
    params, cfg = mini_case()
    d = cfg.model_dump(exclude={"source", "digest"})
    d["tuning"]["match_bending_frequency"] = True
    target = with_changes(params, **{"carbody.bending_frequency": 10.0})
    cm = cb.carbody_modes(target, cb.carbody_config_from_dict(d), n_modes=2,
                          converter="rigid", cache=False)
    assert cm.first("vertical bending").frequency == pytest.approx(10.0, rel=1e-6)
    assert cm.info["stiffness_factor"] != pytest.approx(CFG.tuning.stiffness_factor)
    # the rescaled K really has that eigenvalue
    K, M = cm.fem.GetStiffnessMatrix(), cm.fem.GetMassMatrix()
    phi = cm.modes[:, cm.first("vertical bending").index]
    assert (phi @ (K @ phi)) / (phi @ (M @ phi)) == pytest.approx((2 * np.pi * 10.0) ** 2,
                                                                  rel=1e-6)


# ------------------------------------------------------------- user FE (Abaqus)

def _write_abaqus(tmp_path, nodes, hexes, K, M, lower_only=False):
    inp = tmp_path / "block.inp"
    lines = ["*Heading", "** written by the saps test", "*Part, name=Part-1", "*Node"]
    lines += [f"{i + 1}, {x:.17g}, {y:.17g}, {z:.17g}" for i, (x, y, z) in enumerate(nodes)]
    lines += ["*Element, type=C3D8"]
    lines += [f"{e + 1}, " + ", ".join(str(k + 1) for k in h) for e, h in enumerate(hexes)]
    lines += ["*End Part"]
    inp.write_text("\n".join(lines) + "\n")
    paths = []
    for name, A in (("MASS1", M), ("STIF1", K)):
        c = A.tocoo()
        keep = c.row >= c.col if (lower_only and name == "STIF1") else slice(None)
        p = tmp_path / f"block_{name}.mtx"
        np.savetxt(p, np.column_stack([c.row[keep] + 1, c.col[keep] + 1, c.data[keep]]),
                   fmt=["%d", "%d", "%.17e"])
        paths.append(p)
    return inp, paths[0], paths[1]


@pytest.mark.parametrize("lower_only", [False, True])
def test_user_fe_from_abaqus_files(tmp_path, lower_only):
    from exudyn.FEM import FEMinterface

    xs, ys, zs = np.linspace(-0.6, 0.6, 7), np.linspace(-0.1, 0.1, 3), np.linspace(0, 0.2, 3)
    mesh = fe.box_mesh(xs, ys, zs, [("add", (-1, 1, -1, 1, -1, 1), 0)])
    K, M = fe.assemble(mesh.nodes, mesh.hexes, 2.1e11, 0.3, 7850.0)
    inp, mpath, kpath = _write_abaqus(tmp_path, mesh.nodes, mesh.hexes, K, M, lower_only)
    user = cb.carbody_from_abaqus(inp, mpath, kpath,
                                  mounts={"tip": [(0.6, 0.0, 0.2)], "root": [0]})
    assert np.allclose(user.nodes, mesh.nodes)
    assert np.array_equal(user.elements, mesh.hexes)
    assert abs(user.K - K).max() <= 1e-12 * abs(K).max()
    assert abs(user.M - M).max() <= 1e-12 * abs(M).max()
    assert user.mass == pytest.approx(7850.0 * 1.2 * 0.2 * 0.2)
    assert np.allclose(mesh.nodes[user.mounts["tip"]], [(0.6, 0.0, 0.2)])
    # modes through the public path = dense generalised eigenproblem
    cm = cb.carbody_modes(P, fe=user, n_modes=4, cache=False)
    w2 = sl.eigh(K.toarray(), M.toarray(), eigvals_only=True)
    ref = np.sqrt(np.abs(w2[6:10])) / (2 * np.pi)
    assert np.allclose(cm.frequencies, ref, rtol=1e-7)
    # and = exudyn's own FEMinterface.ComputeEigenmodes on the same matrices
    femx = FEMinterface()
    femx.ImportFromAbaqusInputFile(str(inp))
    femx.ReadMassMatrixFromAbaqus(str(mpath))
    femx.ReadStiffnessMatrixFromAbaqus(str(tmp_path / "block_STIF1.mtx"))
    if not lower_only:
        femx.ComputeEigenmodes(4, excludeRigidBodyModes=6, useSparseSolver=True)
        assert np.allclose(np.sort(femx.GetEigenFrequenciesHz()), ref, rtol=1e-6)


def test_user_fe_bad_files_are_input_errors(tmp_path):
    xs, ys, zs = np.linspace(0, 1, 3), np.linspace(0, 0.1, 2), np.linspace(0, 0.1, 2)
    mesh = fe.box_mesh(xs, ys, zs, [("add", (-1, 2, -1, 1, -1, 1), 0)])
    K, M = fe.assemble(mesh.nodes, mesh.hexes, 2.1e11, 0.3, 7850.0)
    inp, mpath, kpath = _write_abaqus(tmp_path, mesh.nodes, mesh.hexes, K, M)
    with pytest.raises(SapsInputError, match="not found"):
        cb.carbody_from_abaqus(tmp_path / "missing.inp", mpath, kpath)
    with pytest.raises(SapsInputError, match=r"mounts\.tip"):
        cb.carbody_from_abaqus(inp, mpath, kpath, mounts={"tip": [(5.0, 0.0, 0.0)]})
    bad = tmp_path / "bad.mtx"
    bad.write_text("1, 1, 3.0\n")
    with pytest.raises(SapsInputError, match=re.escape(str(bad))):
        cb.carbody_from_abaqus(inp, bad, kpath)


# ------------------------------------------------------------- bad input

BASE = cb.DEFAULT_CARBODY_CONFIG.read_text()


def edit(section, old, new):
    start = BASE.index(f"\n[{section}]") + 1
    end = BASE.find("\n[", start + 1)
    block = BASE[start:end]
    assert old in block, (section, old)
    return BASE[:start] + block.replace(old, new, 1) + BASE[end:]


@pytest.mark.parametrize("text, key, fragment", [
    (edit("floor", "thickness = 0.12", "thickness = -0.12"), "floor.thickness", "greater than 0"),
    (edit("roof", "thickness = 0.09", "thickness = 0.09\nthicknes = 0.1"), "roof.thicknes",
     "not known"),
    (edit("side_walls", "poisson_ratio = 0.3", "poisson_ratio = 0.5"),
     "side_walls.poisson_ratio", "less than 0.5"),
    (edit("mesh", "section_size = 0.25", "section_size = 2.0"), "mesh.section_size",
     "at least 4 elements"),
    (edit("floor", "youngs_modulus = 8.2e9", 'youngs_modulus = "stiff"'),
     "floor.youngs_modulus", "valid number"),
    (edit("windows", "height = 0.75", "height = 2.5"), "windows.height", "below the roof"),
    (edit("nonstructural", "floor = 0.32", "floor = 0.52"), "nonstructural", "sum to 1"),
    (BASE + "\n[converter_box]\nsize = [2.6, 2.0, 0.55]\n", "converter_box",
     "the vehicle file's [converter] size"),
])
def test_bad_config_names_file_and_key(tmp_path, text, key, fragment):
    f = tmp_path / "carbody.toml"
    f.write_text(text)
    with pytest.raises(SapsInputError) as exc:
        cb.load_carbody_config(f)
    msg = str(exc.value)
    assert str(f) in msg and key in msg and fragment in msg, msg


def test_bad_mesh_or_geometry_against_the_vehicle(tmp_path):
    f = tmp_path / "carbody.toml"
    f.write_text(edit("mesh", "longitudinal_size = 0.3", "longitudinal_size = 30.0"))
    with pytest.raises(SapsInputError) as exc:
        cb.build_carbody_fe(P, cb.load_carbody_config(f))
    msg = str(exc.value)
    assert str(f) in msg and "mesh.longitudinal_size" in msg and "carbody.length/10" in msg
    low = with_changes(P, **{"traction_link.height": 0.95})
    with pytest.raises(SapsInputError, match="traction_link.height"):
        cb.build_carbody_fe(low, CFG)
    with pytest.raises(SapsInputError, match="method"):
        cb.carbody_modes(P, CFG, method="guyan")


def test_shift_invert_factor_solves_and_gives_the_chain_modes():
    """The factor of ``K - shift M`` (no pivoting: it is positive definite)
    solves the system, and the shift-invert Lanczos gives the closed-form
    modes of a free-free chain of springs and masses."""
    import scipy.sparse as sps
    from saps.detailed.carbody.solver import _factor, solve_modes
    rng = np.random.default_rng(3)
    n = 40                                    # free-free chain of unit springs and masses
    K = sps.diags([-np.ones(n - 1), np.r_[1.0, 2 * np.ones(n - 2), 1.0], -np.ones(n - 1)],
                  [-1, 0, 1]).tocsr()
    M = sps.identity(n, format="csr")
    b = rng.standard_normal(n)
    x = _factor(K, M, -1.0).matvec(b)
    np.testing.assert_allclose((K + M) @ x, b, rtol=0, atol=1e-12)
    # closed form of the chain: omega_k^2 = 4 sin^2(k pi / (2 n)), k = 1 ..
    w2, _, rigid = solve_modes(K, M, n_modes=5, n_rigid=1, shift_hz=0.01)
    k = np.arange(1, 6)
    np.testing.assert_allclose(w2, 4 * np.sin(k * np.pi / (2 * n)) ** 2, rtol=1e-9)
    assert abs(rigid[0]) < 1e-9
