"""Mirror-symmetric weights on a mirror-symmetric character.

The heat solve sees our skeleton, which a raycast placed: its left and right sides differ by a
fraction of a percent of height, and on a coarse mesh that tips a vertex on a segment boundary to
one bone on the left and to the other bone at its mirror image on the right (Quaternius_Cowboy: the
shoulder's top vertex is the chest's on the left, the arm's on the right).  An artist's rig of a
symmetric character is symmetric (mirror painting), and an animator expects the two sides to bend
alike.  So each vertex whose mirror image is a vertex of the mesh takes the mean of its own weights
and its mirror's (left and right joints swapped); a part with no mirror image (a holster, a face's
asymmetric detail) keeps its own.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

# A vertex's mirror image must land this close to another vertex (fraction of height) to be its pair.
MIRROR_MATCH = 1e-3
# The plane is refit this many times to the vertices whose mirror images land within REFINE_MATCH.
REFINE_ROUNDS = 3
REFINE_MATCH = 0.02
_SIDES = (("Left", "Right"),)


def mirror_joints(names):
    """(J,) index of each joint's mirror joint (itself for a midline joint), and the (L, 2) left/right
    pairs; None when the names have no left/right pairs."""
    if names is None:
        return None
    leaf = [str(n).rsplit("/", 1)[-1].rsplit(":", 1)[-1] for n in names]
    index = {n: j for j, n in enumerate(leaf)}
    mirror = np.arange(len(leaf))
    pairs = []
    for j, n in enumerate(leaf):
        for left, right in _SIDES:
            if n.startswith(left) and right + n[len(left):] in index:
                k = index[right + n[len(left):]]
                mirror[j], mirror[k] = k, j
                pairs.append((j, k))
    return (mirror, np.array(pairs)) if pairs else None


def symmetrize(points, w, positions, names, owners):
    """In place on ``w`` (points, owners): the mean of each mirrored vertex's weights and its mirror's
    (module docstring).  The mirror plane is the skeleton's: normal along the mean left-minus-right
    joint offset, through the mean of the pairs' midpoints.  Returns the count of vertices paired."""
    found = mirror_joints(names)
    if found is None or len(points) < 2:
        return 0
    mirror, pairs = found
    positions = np.asarray(positions, dtype=np.float64)
    col = {int(j): c for c, j in enumerate(owners)}
    if any(int(mirror[j]) not in col for j in owners):
        return 0
    perm = np.array([col[int(mirror[j])] for j in owners])
    normal = (positions[pairs[:, 0]] - positions[pairs[:, 1]]).mean(axis=0)
    if np.linalg.norm(normal) < 1e-9:
        return 0
    normal /= np.linalg.norm(normal)
    centre = (positions[pairs[:, 0]] + positions[pairs[:, 1]]).mean(axis=0) / 2
    tree = cKDTree(points)
    for _ in range(REFINE_ROUNDS):
        # The skeleton's plane is only near the mesh's: refit it to the vertex pairs it nearly mirrors.
        dist, partner = tree.query(points - 2.0 * ((points - centre) @ normal)[:, None] * normal)
        near = (dist <= REFINE_MATCH) & ((points - centre) @ normal > REFINE_MATCH)
        if near.sum() < 3:
            break
        span = points[near] - points[partner[near]]
        normal = span.mean(axis=0) / max(np.linalg.norm(span.mean(axis=0)), 1e-12)
        centre = np.median((points[near] + points[partner[near]]) / 2, axis=0)
    offset = (points - centre) @ normal
    dist, partner = tree.query(points - 2.0 * offset[:, None] * normal)
    paired = np.flatnonzero(dist <= MIRROR_MATCH)
    if not len(paired):
        return 0
    source = w.copy()
    w[paired] = 0.5 * (source[paired] + source[partner[paired]][:, perm])
    return len(paired)
