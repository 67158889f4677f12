"""The ground a character stands on, when it is modelled as a part of its own: a figurine's base, a
plinth, a floor patch or a shadow disc.

Scans and figurines come on a base, generated characters often on a disc.  A base is no body part,
and read as one it breaks the frame: the facing cue takes a disc for the feet (a disc has no toes
ahead of the shins, only an edge further out on one side), the floor drops below the soles, and the
silhouette fills in between the feet.  It is found before the frame, from the up axis alone: a
connected surface at the very bottom, thin against the height, mostly flat, whose footprint
reaches well past the feet standing on it.  A pair of feet modelled as one block is not one: its
footprint is the feet's own.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from . import welding

# A base is at most this tall (fraction of the whole height): a figurine's plinth measures 3-8 %.
PLATE_THICKNESS = 0.1
# Its bottom is the scene's bottom, within this (fraction of height).
_AT_BOTTOM = 0.01
# Its footprint reaches at least this far (fraction of height) past the feet on every side: a
# pair of feet modelled as one block reaches nowhere past itself.
_REACH_PAST_FEET = 0.03
# The soles may hover this far above it (fraction of height): a shadow disc under the feet.
_GAP = 0.02
# The feet: the body's surface within this of its own bottom (fraction of height).
_FEET_BAND = 0.05
# The share of its area facing up or down (a thin slab: top and bottom; a pedestal's sides are less).
_FLAT_SHARE = 0.5
# What stands on it is most of the height: a base under a body, not a body on a stand.
_BODY_SHARE = 0.6


def ground_plate(vertices: np.ndarray, faces: np.ndarray, up: np.ndarray) -> np.ndarray:
    """The faces (bool per face) of a ground the character stands on, all False where there is none.

    Only the bottom band a ground can lie in is searched for connected parts (a scan's millions of
    faces are not all welded and labelled): a part there that shares no point with a face above
    the band is whole.
    """
    none = np.zeros(len(faces), dtype=bool)
    if len(faces) < 4:
        return none
    up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    heights = vertices @ up
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    low, high = float(heights[used].min()), float(heights[used].max())
    height = high - low
    if not np.isfinite(height) or height <= 0:
        return none
    top_of_band = low + (PLATE_THICKNESS + _AT_BOTTOM) * height
    in_band = heights <= top_of_band
    corners_in = in_band[faces]
    touching = np.flatnonzero(corners_in.any(axis=1))  # the faces with a corner in the band: few
    whole = corners_in[touching].all(axis=1)
    band_faces = touching[whole]
    if len(band_faces) == 0:
        return none
    near = np.flatnonzero(used & in_band)
    weld = np.full(len(vertices), -1, dtype=np.int64)
    weld[near] = welding.weld_rounded((vertices[near] - low) / height, 5)
    # A part sharing a point (by index or at the same place) with a face that leaves the band goes
    # on up: it is no whole part of the band.
    climbs = np.zeros(int(weld.max()) + 1, dtype=bool)
    leaving = faces[touching[~whole]].ravel()
    climbs[weld[leaving[in_band[leaving]]]] = True
    part = _parts(weld[faces[band_faces]], int(weld.max()) + 1)
    open_part = np.zeros(int(part.max()) + 1, dtype=bool)
    np.logical_or.at(open_part, part, climbs[weld[faces[band_faces]]].any(axis=1))
    corner_h = heights[faces[band_faces]]
    # Whole parts reaching the bottom and thin enough: one or two, not one per face.
    order = np.argsort(part, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(part[order]) != 0])
    ids = part[order][starts]
    part_low = np.minimum.reduceat(corner_h.min(axis=1)[order], starts)
    part_high = np.maximum.reduceat(corner_h.max(axis=1)[order], starts)
    thin = (part_low <= low + _AT_BOTTOM * height) & (part_high - part_low <= PLATE_THICKNESS * height)
    candidates = ids[thin & ~open_part[ids]]
    if len(candidates) == 0:
        return none
    for plate_id in candidates:
        plate = np.zeros(len(faces), dtype=bool)
        plate[band_faces[part == plate_id]] = True
        if _is_ground(vertices, faces, heights, used, plate, low, height, up):
            return plate
    return none


def _is_ground(vertices, faces, heights, used, plate, low, height, up) -> bool:
    plate_v = np.zeros(len(vertices), dtype=bool)
    plate_v[faces[plate].ravel()] = True
    plate_low, plate_top = float(heights[plate_v].min()), float(heights[plate_v].max())
    if plate_low > low + _AT_BOTTOM * height or plate_top - plate_low > PLATE_THICKNESS * height:
        return False
    rest_v = used & ~plate_v
    if not rest_v.any():
        return False
    rest_low, rest_high = float(heights[rest_v].min()), float(heights[rest_v].max())
    if rest_high - rest_low < _BODY_SHARE * height:
        return False
    tri = vertices[faces[plate]]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    areas = np.linalg.norm(normals, axis=1)
    if areas.sum() <= 0 or np.abs(normals @ up).sum() < _FLAT_SHARE * areas.sum():
        return False
    # The feet stand on it: the body's bottom in its upper half, or above it by a hair.
    sunk = plate_top - 0.5 * (plate_top - plate_low) - _AT_BOTTOM * height
    if not sunk <= rest_low <= plate_top + _GAP * height:
        return False
    feet = rest_v & (heights <= rest_low + _FEET_BAND * height)
    margin = _REACH_PAST_FEET * height
    basis = np.stack(_plane_basis(up), axis=1)
    lo_feet, hi_feet = (vertices[feet] @ basis).min(axis=0), (vertices[feet] @ basis).max(axis=0)
    lo_plate, hi_plate = (vertices[plate_v] @ basis).min(axis=0), (vertices[plate_v] @ basis).max(axis=0)
    return bool((lo_plate <= lo_feet - margin).all() and (hi_plate >= hi_feet + margin).all())


def without_ground(character, up: np.ndarray):
    """The character (a ``read.CharacterMesh``) with a ground it stands on taken out of its shaping
    geometry, the ground's points (bool per vertex) and a line naming its prims; the character as it
    is and None, None where there is none."""
    shaping = np.flatnonzero(character.shaping_faces)
    plate = ground_plate(character.vertices, character.faces[shaping], up)
    if not plate.any():
        return character, None, None
    mask = character.shaping_faces.copy()
    mask[shaping[plate]] = False
    first_vertex = character.faces[shaping[plate], 0]
    parts = np.unique(np.searchsorted(character.vertex_offsets, first_vertex, side="right") - 1)
    prims = ", ".join(character.parts[k].path for k in parts)
    points = np.zeros(len(character.vertices), dtype=bool)
    points[character.faces[shaping[plate]].ravel()] = True
    line = (f"a ground it stands on ({prims}: thin, flat, reaching past the feet) is no body part: "
            "it shapes nothing and follows the root joint rigidly")
    return dataclasses.replace(character, shaping_faces=mask), points, line


def follow_root(skin, points: np.ndarray, root: int = 0):
    """``skin`` (a ``weights.SkinWeights``) with every point of the ground bound to the root joint
    alone: a base must not bend with the foot or the hand nearest it."""
    indices, weights = skin.indices.copy(), skin.weights.copy()
    indices[points] = root
    weights[points] = 0.0
    weights[points, 0] = 1.0
    return dataclasses.replace(skin, indices=indices, weights=weights)


def _parts(faces: np.ndarray, n: int) -> np.ndarray:
    """The connected surface each face belongs to (``faces`` index welded points, below ``n``)."""
    rows = np.repeat(faces[:, 0], 2)
    graph = coo_matrix((np.ones(len(rows)), (rows, faces[:, 1:].ravel())), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    return label[faces[:, 0]]


def _plane_basis(normal):
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(normal, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(normal, e1)
