"""The bone-heat solve (Baran & Popovic 2007, section 4): (K + M H) W = M H P per batch of connected
components, on the clamped cotangent Laplacian or Sharp & Crane's (2020) robust one; optionally a
second solve that holds points lying on a larger shell to that shell's weights (weights_contact).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

# Cotangents are clamped to [0, COT_MAX]: negative ones (obtuse angles) would break the M-matrix
# property (weights could go negative or above 1), huge ones (slivers) ruin the conditioning.
COT_MAX = 1e3
# Contact springs between touching shells, in units of the mean stiffness diagonal.
CONTACT_STIFFNESS = 1e3
# Components with at least this many vertices are factorised alone, the rest together.
_BATCH_VERTICES = 5000


def _solve_heat(points, tri, active, label, heat, p, contacts=None, laplacian="cotan"):
    """Solve (K + M H) W = M H P on the active vertices; returns W (active vertices, owners).

    Components do not interact, so the system is solved per batch of components (each large one
    alone, the small ones together) and only for the owners that heat some vertex of the batch: a leg
    is solved for its four owners, not for all of them, which divides the triangular solves' cost.

    ``contacts`` (point, triangle corners, barycentric): points of one shell lying on another.  A
    point on a larger shell (a head on a neck, a sleeve on an arm) takes that shell's weights under
    it, held by a stiff spring in a second solve of its own shell; the larger shell is not changed
    (the body does not take a button's weights).
    """
    idx = np.flatnonzero(active)
    local = np.full(len(points), -1, dtype=np.int64)
    local[idx] = np.arange(len(idx))
    t = local[tri]
    m = len(idx)
    if laplacian == "robust":
        stiffness, mass = _robust_laplacian(points[idx], t)
    else:
        stiffness, mass = _cotan_laplacian(points[idx], t)
    mh = mass * heat[idx]
    system = (stiffness + sp.diags(mh)).tocsr()
    rhs = p[idx].multiply(mh[:, None]).tocsr()
    comp = np.unique(label[idx], return_inverse=True)[1].ravel()
    out = np.zeros((m, p.shape[1]))
    _solve_batches(system, rhs, comp, np.ones(comp.max() + 1, dtype=bool), out)
    if contacts is not None and len(contacts[0]):
        point, corners, bary = local[contacts[0]], local[contacts[1]], contacts[2]
        area = np.bincount(comp, weights=mass)
        onto = area[comp[point]] < area[comp[corners[:, 0]]]
        if onto.any():
            point, corners, bary = point[onto], corners[onto], bary[onto]
            target = np.einsum("pk,pkj->pj", bary, out[corners])
            strength = CONTACT_STIFFNESS * stiffness.diagonal().mean()
            held = sp.csr_matrix((np.full(len(point), strength), (point, np.zeros(len(point), int))), shape=(m, 1))
            pull = sp.csr_matrix(target * strength)
            pull = sp.csr_matrix((pull.data, pull.indices, pull.indptr), shape=(len(point), p.shape[1]))
            gather = sp.csr_matrix((np.ones(len(point)), (point, np.arange(len(point)))), shape=(m, len(point)))
            redo = np.zeros(comp.max() + 1, dtype=bool)
            redo[comp[point]] = True
            _solve_batches((system + sp.diags(held.toarray().ravel())).tocsr(), (rhs + gather @ pull).tocsr(),
                           comp, redo, out)
    return np.clip(out, 0.0, None)


def _solve_batches(system, rhs, comp, chosen, out):
    """Solve the rows of the ``chosen`` components into ``out``, batch by batch."""
    size = np.bincount(comp)
    batch = np.where(size >= _BATCH_VERTICES, np.arange(len(size)), -1)[comp]
    batch = np.where(chosen[comp], batch, -2)
    order = np.argsort(batch, kind="stable")
    cuts = np.flatnonzero(np.diff(batch[order])) + 1
    for rows in np.split(order, cuts):
        if batch[rows[0]] == -2:
            continue
        block = rhs[rows]
        cols = np.unique(block.indices)
        if len(cols) == 0:
            continue  # cannot happen (every component has heat), but never factor for nothing
        out[rows] = 0.0
        out[np.ix_(rows, cols)] = _spd_solve(system[rows][:, rows], block[:, cols].toarray())


def _spd_solve(matrix, rhs):
    """Solve a symmetric positive definite system for several right-hand sides: a sparse Cholesky
    factorisation (cholespy, CHOLMOD's supernodal kind), about twice SuperLU's speed on 50k
    triangles; SuperLU in symmetric mode where cholespy is missing."""
    try:
        from cholespy import CholeskySolverD, MatrixType
    except ImportError:
        lu = splu(matrix.tocsc(), permc_spec="COLAMD", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        return lu.solve(rhs)
    coo = matrix.tocoo()
    solver = CholeskySolverD(matrix.shape[0], coo.row.astype(np.int32), coo.col.astype(np.int32), coo.data,
                             MatrixType.COO)
    b = np.ascontiguousarray(rhs, dtype=np.float64)
    x = np.zeros_like(b)
    solver.solve(b, x)
    return x


def _robust_laplacian(points, t):
    """Sharp & Crane (2020): the intrinsic Delaunay Laplacian of the tufted cover, which holds on
    non-manifold and self-intersecting meshes.  Returns (stiffness, lumped mass)."""
    import robust_laplacian

    stiffness, mass = robust_laplacian.mesh_laplacian(np.ascontiguousarray(points), np.ascontiguousarray(t))
    mass = np.asarray(mass.diagonal()).ravel()
    return stiffness.tocsr(), np.maximum(mass, 1e-16)


def _cotan_laplacian(points, t):
    """The clamped cotangent stiffness matrix and the barycentric lumped mass."""
    corner = points[t]  # (m, 3 corners, 3)
    # Angle at corner i is opposite edge (i+1, i+2); cot = dot / |cross| (|cross| = 2 area).
    e1 = np.roll(corner, -1, axis=1) - corner
    e2 = np.roll(corner, -2, axis=1) - corner
    cross = np.linalg.norm(np.cross(e1, e2), axis=2)
    cot = np.clip(np.einsum("mik,mik->mi", e1, e2) / cross, 0.0, COT_MAX)
    i, j = np.roll(t, -1, axis=1).ravel(), np.roll(t, -2, axis=1).ravel()
    half = 0.5 * cot.ravel()
    m = len(points)
    w = sp.coo_matrix((np.concatenate([half, half]), (np.concatenate([i, j]), np.concatenate([j, i]))),
                      shape=(m, m)).tocsr()
    stiffness = sp.diags(np.asarray(w.sum(axis=1)).ravel()) - w
    # Lumped (barycentric) mass: a third of each incident triangle's area.
    mass = np.bincount(t.ravel(), weights=np.repeat(cross[:, 0] / 6.0, 3), minlength=m)
    return stiffness, mass
