"""The skeleton as the later stages see it: names, hierarchy, positions and joint frames.

Joint frames follow one documented convention (Mixamo's, and the axis Blender's USD importer takes
as the bone direction): a joint's local +Y points to its child -- where it has several, the child
that continues its chain (``template.MAIN_CHILD``) -- and a leaf copies its parent's axes.  Roll:
local +Z is the character's forward made perpendicular to +Y; for a bone within 25 degrees of
forward (toes) it is the character's up instead.  +X = Y x Z, so every frame is a proper rotation.
Mirrored left and right joints then have mirrored +Y and +Z axes and opposite +X axes: the mirror
image of a proper frame is improper, and that one flipped axis is the price of det = +1 (the same
choice Blender makes for symmetric bone roll).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import template

_TOE_LIKE = np.cos(np.radians(25.0))


@dataclass(frozen=True)
class Skeleton:
    names: tuple[str, ...]
    parents: tuple[int, ...]  # -1 for the root
    positions: np.ndarray  # (J, 3) world (stage) coordinates
    axes: np.ndarray  # (J, 3, 3) rows: the joint's local x, y, z axes in world coordinates

    @property
    def paths(self) -> tuple[str, ...]:
        out: list[str] = []
        for name, parent in zip(self.names, self.parents):
            out.append(name if parent < 0 else f"{out[parent]}/{name}")
        return tuple(out)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def world_matrices(self) -> np.ndarray:
        """(J, 4, 4) joint-to-world matrices in Gf's row-vector convention (translation in row 3)."""
        mats = np.zeros((len(self.names), 4, 4))
        mats[:, :3, :3] = self.axes
        mats[:, 3, :3] = self.positions
        mats[:, 3, 3] = 1.0
        return mats

    def local_matrices(self) -> np.ndarray:
        """(J, 4, 4) joint-to-parent matrices (the rest pose, equal to the bind pose)."""
        world = self.world_matrices()
        local = world.copy()
        for j, parent in enumerate(self.parents):
            if parent >= 0:
                local[j] = world[j] @ np.linalg.inv(world[parent])
        return local


def main_children(names, parents) -> list[int]:
    """Index of the child each joint aims at (-1 for a leaf)."""
    children: dict[int, list[int]] = {}
    for j, p in enumerate(parents):
        if p >= 0:
            children.setdefault(p, []).append(j)
    out = []
    for j, name in enumerate(names):
        kids = children.get(j, [])
        if not kids:
            out.append(-1)
        elif name in template.MAIN_CHILD and template.MAIN_CHILD[name] in names:
            out.append(names.index(template.MAIN_CHILD[name]))
        else:
            out.append(kids[0])
    return out


def joint_axes(positions: np.ndarray, names, parents, forward: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Joint frames by the convention in the module docstring; (J, 3, 3) rows x, y, z."""
    positions = np.asarray(positions, dtype=np.float64)
    forward = np.asarray(forward, dtype=np.float64) / np.linalg.norm(forward)
    up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    kids = main_children(names, parents)
    axes = np.zeros((len(names), 3, 3))
    # Parents come first, so a leaf's parent frame is ready when the leaf is reached.
    for j in range(len(names)):
        child = kids[j]
        bone = positions[child] - positions[j] if child >= 0 else np.zeros(3)
        length = np.linalg.norm(bone)
        if child < 0 or length < 1e-12:
            axes[j] = axes[parents[j]] if parents[j] >= 0 else np.eye(3)
            continue
        y = bone / length
        ref = up if abs(y @ forward) > _TOE_LIKE else forward
        z = ref - (ref @ y) * y
        if np.linalg.norm(z) < 1e-9:
            ref = up if ref is forward else forward
            z = ref - (ref @ y) * y
        z /= np.linalg.norm(z)
        x = np.cross(y, z)
        axes[j] = np.stack([x, y, z])
    return axes


def build(positions: np.ndarray, forward: np.ndarray, up: np.ndarray,
          names=template.JOINT_NAMES, parents=template.PARENT_INDEX) -> Skeleton:
    positions = np.asarray(positions, dtype=np.float64)
    return Skeleton(
        names=tuple(names),
        parents=tuple(parents),
        positions=positions,
        axes=joint_axes(positions, names, parents, forward, up),
    )
