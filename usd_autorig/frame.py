"""The character's frame: up, forward and left, and the similarity that normalises it.

Every later stage works in the *normalised frame*: x = the character's left, y = up, z = forward,
the feet on y = 0 and the height 1.  Scale, placement and facing of the input then cannot change
the result, and fixed tolerances mean the same thing on every character.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import facing, symmetry
from .errors import InputError, UsageError

AXES = {
    "X": np.array([1.0, 0.0, 0.0]), "+X": np.array([1.0, 0.0, 0.0]), "-X": np.array([-1.0, 0.0, 0.0]),
    "Y": np.array([0.0, 1.0, 0.0]), "+Y": np.array([0.0, 1.0, 0.0]), "-Y": np.array([0.0, -1.0, 0.0]),
    "Z": np.array([0.0, 0.0, 1.0]), "+Z": np.array([0.0, 0.0, 1.0]), "-Z": np.array([0.0, 0.0, -1.0]),
}

# Conventions used only where the geometry gives no evidence of the facing: glTF/Maya characters
# (Y-up) face +Z, Blender characters (Z-up) face -Y.
CONVENTIONAL_FORWARD = {"Y": AXES["+Z"], "Z": AXES["-Y"]}

# Below this asymmetry of the feet (fraction of height) they are no evidence: symmetric stumps and
# boots measure under 1 %, real feet 2 to 10 % (measured on the shared characters).
_WEAK_FEET = 0.015
# Face parts this far ahead of the head's middle (fraction of height) say which side is the front
# (eyes and brows measure 3 to 25 %).
_WEAK_FACE = 0.01
# A front dip under the head this much deeper than the back's (fraction of height) says which
# side is the front (measured: 2.6 to 6.2 % on the shared characters with stump feet).
_WEAK_THROAT = 0.015


@dataclass(frozen=True)
class Frame:
    up: np.ndarray
    forward: np.ndarray
    left: np.ndarray
    origin: np.ndarray  # world point mapped to the normalised origin (between the feet, on the floor)
    height: float  # world units along up
    forward_source: str = "detected"
    up_source: str = "stage upAxis"

    @property
    def rotation(self) -> np.ndarray:
        """Rows: left, up, forward (world -> normalised axes)."""
        return np.stack([self.left, self.up, self.forward])

    def to_local(self, points: np.ndarray) -> np.ndarray:
        return ((np.asarray(points, dtype=np.float64) - self.origin) @ self.rotation.T) / self.height

    def to_world(self, local: np.ndarray) -> np.ndarray:
        return (np.asarray(local, dtype=np.float64) * self.height) @ self.rotation + self.origin

    def describe(self) -> str:
        def fmt(v):
            return "(" + ", ".join(f"{c:+.3f}" for c in v) + ")"

        return f"up {fmt(self.up)} forward {fmt(self.forward)} [{self.forward_source}] left {fmt(self.left)}"


def parse_axis(text: str | None, what: str) -> np.ndarray | None:
    """'+Z', '-y', 'X' or '0,0,1' -> unit vector; None stays None."""
    if text is None:
        return None
    key = text.strip().upper()
    if key in AXES:
        return AXES[key].copy()
    try:
        vec = np.array([float(c) for c in key.split(",")], dtype=np.float64)
    except ValueError:
        raise UsageError(f"--{what} {text!r}: expected an axis (+X, -Y, Z, ...) or x,y,z") from None
    if vec.shape != (3,) or not np.isfinite(vec).all() or np.linalg.norm(vec) == 0:
        raise UsageError(f"--{what} {text!r}: expected a non-zero x,y,z")
    return vec / np.linalg.norm(vec)


def detect_frame(
    vertices: np.ndarray,
    faces: np.ndarray,
    up_axis: str = "Y",
    up: np.ndarray | None = None,
    forward: np.ndarray | None = None,
    where: str = "",
    surface: tuple[np.ndarray, np.ndarray] | None = None,
) -> Frame:
    """Find the character's frame.

    Up comes from the stage's upAxis unless given.  Left-right is the principal horizontal axis of
    the surface (the arm span, the shoulders); forward is perpendicular to it, its sign read from the
    feet (toes reach further ahead of the shins than heels behind them), the file's convention
    breaking a tie.  A given ``forward`` is only projected to the horizontal plane.

    ``surface``: where (vertices, faces) is a clustering of the character's surface, that surface
    itself (points, faces).  The height, the floor, the centre and the axes, which place every later
    stage, are then measured on it: a clustering's points fall short of the soles and the top of the
    head and its triangles cut corners, which moved the frame by 0.01 % of the height on a
    subdivided character, enough to flip pixels of the silhouette and move its hips and a hand by
    0.5-0.6 %.  The facing cues, which weld and label parts but only choose a sign, are read on
    the clustering.
    """
    up_vec = AXES[up_axis.upper()].copy() if up is None else np.asarray(up, dtype=np.float64)
    up_vec = up_vec / np.linalg.norm(up_vec)
    e1, e2 = _plane_basis(up_vec)
    centroids, areas, samples = _surface_samples(vertices, faces)
    heights = centroids @ up_vec
    if surface is None:
        # The extent comes from the vertices themselves: centroids fall short of the soles and the top.
        in_face = np.zeros(len(vertices), dtype=bool)
        in_face[faces.ravel()] = True  # (np.unique would sort every corner of millions of faces)
        vertex_heights = vertices[in_face] @ up_vec
        horizontal = centroids - np.outer(heights, up_vec)
        center = np.average(horizontal, axis=0, weights=areas)
        flat = np.stack([(horizontal - center) @ e1, (horizontal - center) @ e2], axis=1)
        spread = lambda: np.cov(flat.T, aweights=areas)  # noqa: E731  (only when forward is not given)
    else:
        vertex_heights, center, cov = _moments(*surface, up_vec, e1, e2)
        spread = lambda: cov  # noqa: E731
    low, high = float(vertex_heights.min()), float(vertex_heights.max())
    height = high - low
    if not np.isfinite(height) or height <= 0:
        raise InputError(f"{where}: the mesh has no extent along up")

    if forward is not None:
        fwd = np.asarray(forward, dtype=np.float64)
        fwd = fwd - (fwd @ up_vec) * up_vec
        if np.linalg.norm(fwd) < 1e-9:
            raise UsageError("--forward is parallel to up")
        fwd /= np.linalg.norm(fwd)
        source = "given"
    else:
        evals, evecs = np.linalg.eigh(spread())
        side = evecs[:, 1]  # largest spread: the left-right axis, where it is clearly the largest
        ratio = float(evals[1] / max(evals[0], 1e-12))
        side_world, _ = symmetry.left_right_axis(centroids, areas, e1, e2, side[0] * e1 + side[1] * e2, ratio)
        fwd = np.cross(side_world, up_vec)
        fwd /= np.linalg.norm(fwd)
        fwd, source = _facing(vertices, faces, samples, centroids, areas, heights, low, height, fwd, up_vec,
                              CONVENTIONAL_FORWARD.get(up_axis.upper()))
    left = np.cross(up_vec, fwd)
    left /= np.linalg.norm(left)
    origin = center + low * up_vec
    up_source = f"stage upAxis {up_axis.upper()}" if up is None else "given"
    return Frame(up=up_vec, forward=fwd, left=left, origin=origin, height=height, forward_source=source,
                 up_source=up_source)


def _facing(vertices, faces, samples, centroids, areas, heights, low, height, fwd, up, convention):
    """The sign of ``fwd`` from the first cue that speaks (feet, face parts, throat), else the
    file's convention; and a line that says which decided and whether the others agree."""
    cues = [
        ("feet", facing.feet(centroids, areas, heights, low, height, fwd, up), _WEAK_FEET),
        ("face parts", facing.face_parts(vertices, faces, low, height, fwd, up, samples)[0], _WEAK_FACE),
        ("throat", facing.throat(vertices, faces, low, height, fwd, up, samples), _WEAK_THROAT),
    ]
    speaking = [(name, value) for name, value, weak in cues if abs(value) >= weak]
    if speaking:
        name, value = speaking[0]
        sign = 1.0 if value > 0 else -1.0
        plural = {"feet": True, "face parts": True}
        others = [f"{other} {'agree' if (v > 0) == (value > 0) else 'disagree'}{'' if plural.get(other) else 's'}"
                  for other, v in speaking[1:]]
        spoken = {other for other, _ in speaking}
        silent = [other for other, _, _ in cues if other not in spoken]
        detail = "; ".join(others + ([", ".join(silent) + " inconclusive"] if silent else []))
        source = f"detected from the {name} ({value * 100:+.1f}% of height)" + (f"; {detail}" if detail else "")
        return sign * fwd, source
    if convention is not None and abs(fwd @ convention) > 0.5:
        return (fwd if fwd @ convention > 0 else -fwd), "file convention (feet, face parts and throat inconclusive)"
    score = cues[0][1]
    return (fwd if score >= 0 else -fwd), "feet (weak evidence)"


def _surface_samples(vertices, faces):
    """The centroids and areas of the faces of some area, and every face's samples for the facing
    cues (computed once: each cue would otherwise gather and cross every face again)."""
    samples = facing.face_samples(vertices, faces)
    _, centroids, areas = samples
    keep = areas > 0
    return centroids[keep], areas[keep], samples


def _moments(points, faces, up, e1, e2, chunk: int = 1 << 20):
    """On a surface of millions of triangles: the heights of its points in faces, and the
    area-weighted mean of its face centroids across ``up`` with their covariance in the (e1, e2)
    plane (as detect_frame takes them on a small surface), summed a chunk of faces at a time so that
    no (faces, 3, 3) array is ever made."""
    points = np.asarray(points, dtype=np.float64)
    in_face = np.zeros(len(points), dtype=bool)
    in_face[faces.ravel()] = True
    total, first, second = 0.0, np.zeros(3), np.zeros((3, 3))
    for lo in range(0, len(faces), chunk):
        f = faces[lo:lo + chunk]
        a, b, c = points[f[:, 0]], points[f[:, 1]], points[f[:, 2]]
        area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
        centroid = (a + b + c) / 3.0
        horizontal = centroid - np.outer(centroid @ up, up)
        total += float(area.sum())
        first += area @ horizontal
        second += (horizontal * area[:, None]).T @ horizontal
    if total <= 0:
        return points[in_face] @ up, np.zeros(3), np.eye(2)
    center = first / total
    basis = np.stack([e1, e2], axis=1)  # (3, 2)
    cov = basis.T @ (second / total - np.outer(center, center)) @ basis
    return points[in_face] @ up, center, cov


def _plane_basis(normal):
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(normal, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    return e1, e2
