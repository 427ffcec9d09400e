r"""Hexahedral finite elements, a rectilinear box mesher and sparse assembly.

Pure numpy/scipy (no exudyn), used by :mod:`saps.detailed.carbody` and by
the tests.  Every node carries 3 translational DOF; global vectors are
node-major, ``[u0, v0, w0, u1, v1, w1, ...]``, which is the layout that
``exudyn.FEM.FEMinterface`` and ``ObjectFFRFreducedOrder`` expect.

Element
-------
8-node hexahedron with the 9 incompatible (bubble) modes of Wilson et al.
(1973) in the form of Taylor, Beresford and Wilson (1976), "QM6":

.. math::

    u = \sum_{a=1}^{8} N_a u_a + \sum_{k=1}^{3} (1 - \xi_k^2)\,\alpha_k ,

the derivatives of the bubbles are taken with the Jacobian at the element
centre, :math:`J_0`, and scaled by :math:`\det J_0/\det J`, so the element
passes the patch test.  The 9 internal :math:`\alpha` are condensed
statically, :math:`K = K_{cc} - K_{ci} K_{ii}^{-1} K_{ic}`.  A rectangular
element then represents pure bending exactly, so a thin wall meshed with one
element through its thickness does not lock (a plain trilinear hex8 would be
too stiff by a factor of order (length/thickness)^2 in bending).  2x2x2 Gauss
integration; consistent mass :math:`M = \int \rho N^T N\,dV` (the bubbles
carry no mass).

Mesher
------
:func:`box_mesh` fills a tensor-product (rectilinear) grid of lines with
cells, activates the cells whose centres lie in given boxes and drops the
rest.  The mesh is conforming by construction, and a point is a node exactly
when it lies on an x-, a y- and a z-line of the grid, which is how the
car-body model places nodes at the suspension mounts.

Example
-------
>>> import numpy as np
>>> from saps.detailed import fe
>>> xs = fe.grid_lines([0.0, 1.0], 0.5); ys = zs = fe.grid_lines([0.0, 0.1], 0.1)
>>> mesh = fe.box_mesh(xs, ys, zs, [("add", (0, 1, 0, 0.1, 0, 0.1), 0)])
>>> mesh.nodes.shape, mesh.hexes.shape
((12, 3), (2, 8))
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

#: natural coordinates of the 8 corners, in Abaqus C3D8 / exudyn 'Hex8' order
HEX8_CORNERS = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                         [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], dtype=float)

#: the 6 faces of a hex8 (outward normals for a positive Jacobian)
HEX8_FACES = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4],
                       [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])

_G = 1.0 / np.sqrt(3.0)
_GAUSS = np.array([[i, j, k] for k in (-_G, _G) for j in (-_G, _G) for i in (-_G, _G)])


def isotropic_elasticity(E, nu):
    """Isotropic 3D elasticity matrix in Voigt order (xx, yy, zz, xy, yz, zx),
    engineering shear strains.  ``E`` and ``nu`` may be arrays (one per
    element); the result then has shape ``(n, 6, 6)``."""
    E = np.atleast_1d(np.asarray(E, dtype=float))
    nu = np.broadcast_to(np.asarray(nu, dtype=float), E.shape)
    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E / (2 * (1 + nu))
    D = np.zeros(E.shape + (6, 6))
    D[..., :3, :3] = lam[..., None, None]
    for i in range(3):
        D[..., i, i] += 2 * mu
        D[..., i + 3, i + 3] = mu
    return D


def _shape(p):
    t = 1.0 + HEX8_CORNERS * p
    N = t.prod(axis=1) / 8.0
    dN = np.empty((8, 3))
    dN[:, 0] = HEX8_CORNERS[:, 0] * t[:, 1] * t[:, 2] / 8.0
    dN[:, 1] = HEX8_CORNERS[:, 1] * t[:, 0] * t[:, 2] / 8.0
    dN[:, 2] = HEX8_CORNERS[:, 2] * t[:, 0] * t[:, 1] / 8.0
    return N, dN


def _strain_matrix(G):
    """B (ne, 6, 3m) from shape-function gradients G (ne, m, 3)."""
    ne, m, _ = G.shape
    B = np.zeros((ne, 6, 3 * m))
    B[:, 0, 0::3] = G[:, :, 0]
    B[:, 1, 1::3] = G[:, :, 1]
    B[:, 2, 2::3] = G[:, :, 2]
    B[:, 3, 0::3] = G[:, :, 1]
    B[:, 3, 1::3] = G[:, :, 0]
    B[:, 4, 1::3] = G[:, :, 2]
    B[:, 4, 2::3] = G[:, :, 1]
    B[:, 5, 0::3] = G[:, :, 2]
    B[:, 5, 2::3] = G[:, :, 0]
    return B


def hex8_matrices(X, E, nu, rho, incompatible=True):
    """Stiffness and mass matrices of hex8 elements (vectorised).

    Parameters
    ----------
    X : array (ne, 8, 3)
        Corner coordinates in :data:`HEX8_CORNERS` order.
    E, nu, rho : float or array (ne,)
        Young's modulus, Poisson ratio and density of each element.
    incompatible : bool
        Add and condense the 9 incompatible modes (default); ``False`` gives
        the plain trilinear element (locks in bending; kept for comparison).

    Returns
    -------
    K : array (ne, 24, 24)
        Element stiffness, DOF order node-major (u, v, w of corner 0, ...).
    Ms : array (ne, 8, 8)
        Scalar consistent mass, :math:`\\int \\rho N_a N_b dV`; the element
        mass matrix is ``kron(Ms, eye(3))``.
    """
    X = np.asarray(X, dtype=float)
    ne = X.shape[0]
    E = np.broadcast_to(np.asarray(E, dtype=float), (ne,))
    rho = np.broadcast_to(np.asarray(rho, dtype=float), (ne,))
    D = isotropic_elasticity(E, nu)
    _, dN0 = _shape(np.zeros(3))
    J0 = np.einsum("ai,eaj->eij", dN0, X)
    det0 = np.linalg.det(J0)
    if np.any(det0 <= 0):
        raise ValueError("hex8 element with non-positive Jacobian (corner order or geometry)")
    inv0T = np.linalg.inv(J0).transpose(0, 2, 1)
    nd = 33 if incompatible else 24
    K = np.zeros((ne, nd, nd))
    Ms = np.zeros((ne, 8, 8))
    for p in _GAUSS:
        N, dN = _shape(p)
        J = np.einsum("ai,eaj->eij", dN, X)
        det = np.linalg.det(J)
        if np.any(det <= 0):
            raise ValueError("hex8 element with non-positive Jacobian at a Gauss point")
        G = np.einsum("ai,eij->eaj", dN, np.linalg.inv(J).transpose(0, 2, 1))
        B = _strain_matrix(G)
        if incompatible:
            dP = np.diag(-2.0 * p)                       # d(1 - xi_k^2)/d xi_j
            Gi = np.einsum("ki,eij->ekj", dP, inv0T) * (det0 / det)[:, None, None]
            B = np.concatenate([B, _strain_matrix(Gi)], axis=2)
        K += np.einsum("eki,ekl,elj->eij", B, D, B, optimize=True) * det[:, None, None]
        Ms += (rho * det)[:, None, None] * np.outer(N, N)[None]
    if incompatible:
        Kcc, Kci, Kii = K[:, :24, :24], K[:, :24, 24:], K[:, 24:, 24:]
        K = Kcc - Kci @ np.linalg.solve(Kii, Kci.transpose(0, 2, 1))
    K = 0.5 * (K + K.transpose(0, 2, 1))
    return K, Ms


def hex8_volumes(X):
    """Volumes of hex8 elements, (ne,), by 2x2x2 Gauss integration (exact
    for trilinear geometry)."""
    X = np.asarray(X, dtype=float)
    V = np.zeros(X.shape[0])
    for p in _GAUSS:
        _, dN = _shape(p)
        V += np.linalg.det(np.einsum("ai,eaj->eij", dN, X))
    return V


def element_dofs(hexes):
    """Global DOF numbers (ne, 24) of hex8 elements, node-major."""
    hexes = np.asarray(hexes, dtype=np.int64)
    return (3 * hexes[:, :, None] + np.arange(3)).reshape(hexes.shape[0], 24)


def assemble(nodes, hexes, E, nu, rho, incompatible=True):
    """Assemble global stiffness K and consistent mass M (scipy CSR).

    Elements with the same shape (up to translation) and material are
    computed once, which makes a rectilinear mesh cheap to assemble.

    Returns
    -------
    K, M : scipy.sparse.csr_matrix (3n, 3n), symmetric
    """
    nodes = np.asarray(nodes, dtype=float)
    hexes = np.asarray(hexes, dtype=np.int64)
    ne, n = hexes.shape[0], nodes.shape[0]
    E = np.broadcast_to(np.asarray(E, dtype=float), (ne,))
    nu = np.broadcast_to(np.asarray(nu, dtype=float), (ne,))
    rho = np.broadcast_to(np.asarray(rho, dtype=float), (ne,))
    X = nodes[hexes]
    rel = X - X[:, :1, :]
    scale = max(float(np.ptp(nodes)), 1e-12)
    key = np.column_stack([np.round(rel.reshape(ne, -1) / scale, 10), E, nu, rho])
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    Ku, Msu = hex8_matrices(rel[first], E[first], nu[first], rho[first], incompatible)
    dofs = element_dofs(hexes)
    rows = np.repeat(dofs, 24, axis=1).ravel()
    cols = np.tile(dofs, (1, 24)).ravel()
    K = sp.csr_matrix((Ku[inverse].ravel(), (rows, cols)), shape=(3 * n, 3 * n))
    rows8 = np.repeat(hexes, 8, axis=1).ravel()
    cols8 = np.tile(hexes, (1, 8)).ravel()
    Ms = sp.csr_matrix((Msu[inverse].ravel(), (rows8, cols8)), shape=(n, n))
    M = sp.kron(Ms, sp.identity(3, format="csr"), format="csr")
    K = (0.5 * (K + K.T)).tocsr()
    M = (0.5 * (M + M.T)).tocsr()
    K.sort_indices()
    M.sort_indices()
    return K, M


def rigid_body_modes(nodes, origin=(0.0, 0.0, 0.0)):
    """The 6 rigid-body displacement fields (3n, 6): translations x, y, z,
    then small rotations about x, y, z through ``origin``."""
    r = np.asarray(nodes, dtype=float) - np.asarray(origin, dtype=float)
    n = r.shape[0]
    R = np.zeros((n, 3, 6))
    R[:, 0, 0] = R[:, 1, 1] = R[:, 2, 2] = 1.0
    # u = theta x r
    R[:, 1, 3], R[:, 2, 3] = -r[:, 2], r[:, 1]
    R[:, 0, 4], R[:, 2, 4] = r[:, 2], -r[:, 0]
    R[:, 0, 5], R[:, 1, 5] = -r[:, 1], r[:, 0]
    return R.reshape(3 * n, 6)


def rigid_mass_matrix(points, mass, cg, inertia):
    """Mass matrix (3k, 3k) of a rigid body carried by k nodes.

    The body's motion is the least-squares rigid fit of the nodes' motion,
    ``r = pinv(G) q`` with ``q = G r`` for a rigid motion, and its kinetic
    energy is ``r^T M_rb r / 2``; so the returned ``pinv(G)^T M_rb pinv(G)``
    reproduces mass, centre of gravity and inertia exactly for every rigid
    motion of the nodes and adds no stiffness.  Needs >= 3 non-collinear
    points.

    Parameters
    ----------
    points : array (k, 3)
    mass : float
    cg : array (3,)
    inertia : array (3, 3), about the centre of gravity
    """
    G = rigid_body_modes(points, origin=cg)
    if np.linalg.matrix_rank(G) < 6:
        raise ValueError("a rigid mass needs at least 3 non-collinear nodes")
    H = np.linalg.pinv(G)
    Mrb = np.zeros((6, 6))
    Mrb[:3, :3] = mass * np.eye(3)
    Mrb[3:, 3:] = inertia
    A = H.T @ Mrb @ H
    return 0.5 * (A + A.T)


def mass_properties(nodes, M):
    """Total mass, centre of gravity (3,) and inertia tensor about the
    centre of gravity (3, 3) from a consistent mass matrix."""
    R = rigid_body_modes(nodes)
    Mrr = R.T @ (M @ R)
    m = Mrr[0, 0]
    # static moments: Mrr[t_i, rot_j] = sum m (e_i . (e_j x r))
    cg = np.array([Mrr[1, 5], Mrr[2, 3], Mrr[0, 4]]) / m
    Jo = Mrr[3:, 3:]
    c = cg
    Jc = Jo - m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
    return float(m), cg, 0.5 * (Jc + Jc.T)


# ---------------------------------------------------------------- mesher

def grid_lines(required, size, tol=1e-9):
    """Sorted grid lines through all ``required`` coordinates, with the gaps
    between consecutive required lines split into equal parts not longer
    than ``size``."""
    req = np.unique(np.asarray(required, dtype=float))
    if req.size == 0:
        raise ValueError("no grid lines")
    keep = np.concatenate([[True], np.diff(req) > tol])
    req = req[keep]
    out = [req[:1]]
    for a, b in zip(req[:-1], req[1:]):
        k = max(1, int(np.ceil((b - a) / size - 1e-9)))
        out.append(a + (b - a) * np.arange(1, k + 1) / k)
    lines = np.concatenate(out)
    lines[-1] = req[-1]
    return lines


@dataclass
class BoxMesh:
    """Result of :func:`box_mesh`."""

    nodes: np.ndarray        #: (n, 3) node coordinates
    hexes: np.ndarray        #: (ne, 8) corner node indices, HEX8_CORNERS order
    group: np.ndarray        #: (ne,) group id of each element
    cell: np.ndarray         #: (ne, 3) grid cell index (i, j, k) of each element
    lines: tuple             #: (xs, ys, zs) grid lines
    grid_node: np.ndarray    #: (nx+1, ny+1, nz+1) node index at each grid point, -1 if none

    def node_at(self, point, tol=1e-7):
        """Index of the node at ``point`` (exact grid point), or -1."""
        idx = []
        for c, lines in zip(point, self.lines):
            j = int(np.argmin(np.abs(lines - c)))
            if abs(lines[j] - c) > tol:
                return -1
            idx.append(j)
        return int(self.grid_node[tuple(idx)])


def box_mesh(xs, ys, zs, operations):
    """Mesh the union of axis-aligned boxes on the rectilinear grid xs x ys x zs.

    Parameters
    ----------
    xs, ys, zs : 1D arrays
        Grid lines (see :func:`grid_lines`); box faces should lie on them.
    operations : list of tuples
        Applied in order to the cells (by their centres):
        ``("add", (x0, x1, y0, y1, z0, z1), group)`` sets the cells to
        ``group`` (later adds override earlier ones);
        ``("cut", (x0, x1, y0, y1, z0, z1), groups)`` empties the cells of
        the given groups (an iterable of ids, or ``None`` for all).

    Returns
    -------
    BoxMesh
    """
    xs, ys, zs = (np.asarray(v, dtype=float) for v in (xs, ys, zs))
    cx, cy, cz = (0.5 * (v[1:] + v[:-1]) for v in (xs, ys, zs))
    grid = -np.ones((cx.size, cy.size, cz.size), dtype=np.int64)
    for kind, box, arg in operations:
        x0, x1, y0, y1, z0, z1 = box
        sel = (((cx > x0) & (cx < x1))[:, None, None] & ((cy > y0) & (cy < y1))[None, :, None]
               & ((cz > z0) & (cz < z1))[None, None, :])
        if kind == "add":
            grid[sel] = int(arg)
        elif kind == "cut":
            if arg is None:
                grid[sel] = -1
            else:
                grid[sel & np.isin(grid, list(arg))] = -1
        else:
            raise ValueError(f"unknown box operation {kind!r}")
    cell = np.argwhere(grid >= 0)
    if cell.size == 0:
        raise ValueError("the boxes contain no grid cell")
    group = grid[tuple(cell.T)]
    off = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                    [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]])
    corner = cell[:, None, :] + off[None]                     # (ne, 8, 3)
    shape = (xs.size, ys.size, zs.size)
    flat = np.ravel_multi_index(tuple(corner.reshape(-1, 3).T), shape)
    used, inv = np.unique(flat, return_inverse=True)          # sorted: x-major numbering
    hexes = inv.reshape(-1, 8)
    ii, jj, kk = np.unravel_index(used, shape)
    nodes = np.column_stack([xs[ii], ys[jj], zs[kk]])
    grid_node = -np.ones(shape, dtype=np.int64)
    grid_node[ii, jj, kk] = np.arange(used.size)
    return BoxMesh(nodes, hexes, group, cell, (xs, ys, zs), grid_node)


def boundary_faces(hexes):
    """Faces (quads, (nf, 4)) that belong to exactly one element."""
    hexes = np.asarray(hexes)
    faces = hexes[:, HEX8_FACES].reshape(-1, 4)
    key = np.sort(faces, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return faces[cnt[inv.ravel()] == 1]


def quads_to_trigs(quads):
    """Split quads (nf, 4) into triangles (2 nf, 3)."""
    quads = np.asarray(quads)
    return np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
