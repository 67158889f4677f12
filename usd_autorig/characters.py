"""Telling apart the characters standing on one stage: a read.CharacterMesh split into one per
character, each keeping its props and hidden parts.

Works on any read.CharacterMesh (not imported here: read.py offers these functions under its own
name, and a stage lower than the reader must not import it).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pxr import Sdf


# Parts closer than this (fraction of the stage's height) belong to one body: the gaps between a
# character's own pieces (eyes, gloves, armour plates) are far smaller than between two characters.
_SAME_BODY_GAP = 0.02
# A group of parts at least this tall (fraction of the tallest group) is a character of its own;
# smaller groups are its props and go with the nearest character.
_CHARACTER_SIZE = 0.5


def split_characters(mesh):
    """Split a stage's meshes into characters standing apart (each rigged under its own SkelRoot).

    Parts whose bounding boxes, grown by 2 % of the height, touch are one body; bodies at least
    half as tall as the tallest are characters; smaller bodies (a prop on the floor) and hidden
    parts join the nearest character.  A stage with one character comes back whole.
    """
    up = 1 if mesh.up_axis.upper() == "Y" else 2
    lo = np.array([p.points_world.min(axis=0) for p in mesh.parts])
    hi = np.array([p.points_world.max(axis=0) for p in mesh.parts])
    shaping = np.array([p.shapes_skeleton for p in mesh.parts])
    height = float(hi[shaping, up].max() - lo[shaping, up].min())
    grow = _SAME_BODY_GAP * height
    touch = np.all((lo[:, None] - grow <= hi[None]) & (lo[None] - grow <= hi[:, None]), axis=2)
    touch &= shaping[:, None] & shaping[None]
    from scipy.sparse.csgraph import connected_components

    _, label = connected_components(touch, directed=False)
    bodies = sorted({int(label[i]) for i in np.flatnonzero(shaping)})
    body_height = {b: float(hi[label == b, up].max() - lo[label == b, up].min()) for b in bodies}
    tallest = max(body_height.values())
    characters = [b for b in bodies if body_height[b] >= _CHARACTER_SIZE * tallest]
    if len(characters) <= 1:
        return [mesh]
    centers = 0.5 * (lo + hi)
    char_lo = np.array([lo[label == b].min(axis=0) for b in characters])
    char_hi = np.array([hi[label == b].max(axis=0) for b in characters])
    owner = np.empty(len(mesh.parts), dtype=int)
    for i in range(len(mesh.parts)):  # parts, a handful to a few hundred
        if shaping[i] and label[i] in characters:
            owner[i] = characters.index(int(label[i]))
        else:
            gap = np.maximum(0.0, np.maximum(char_lo - centers[i], centers[i] - char_hi))
            owner[i] = int(np.argmin(np.linalg.norm(gap, axis=1)))
    return [subset(mesh, np.flatnonzero(owner == k)) for k in range(len(characters))]


def subset(mesh, part_indices):
    """The character made of some of ``mesh``'s parts, in their original order."""
    parts = tuple(mesh.parts[int(i)] for i in sorted(part_indices))
    offsets = np.cumsum([0] + [p.point_count for p in parts])
    # Everything else (axis, units, source, time, notes) as the whole stage's.
    return dataclasses.replace(
        mesh,
        parts=parts,
        vertices=np.concatenate([p.points_world for p in parts]),
        faces=np.concatenate([p.triangles + offsets[i] for i, p in enumerate(parts)]),
        shaping_faces=np.concatenate([np.full(len(p.triangles), p.shapes_skeleton) for p in parts]),
        vertex_offsets=offsets,
        root_path=_common_prefix([p.path for p in parts]),
    )


def _common_prefix(paths) -> str:
    common = Sdf.Path(paths[0])
    for p in paths[1:]:
        common = common.GetCommonPrefix(Sdf.Path(p))
    return str(common)
