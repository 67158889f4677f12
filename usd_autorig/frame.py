"""The character's frame: up, forward and left, and the similarity that normalises it.

Every later stage works in the *normalised frame*: x = the character's left, y = up, z = forward,
the feet on y = 0 and the height 1.  Scale, placement and facing of the input then cannot change
the result, and fixed tolerances mean the same thing on every character.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError, UsageError

AXES = {
    "X": np.array([1.0, 0.0, 0.0]), "+X": np.array([1.0, 0.0, 0.0]), "-X": np.array([-1.0, 0.0, 0.0]),
    "Y": np.array([0.0, 1.0, 0.0]), "+Y": np.array([0.0, 1.0, 0.0]), "-Y": np.array([0.0, -1.0, 0.0]),
    "Z": np.array([0.0, 0.0, 1.0]), "+Z": np.array([0.0, 0.0, 1.0]), "-Z": np.array([0.0, 0.0, -1.0]),
}

# Conventions used only where the geometry gives no evidence of the facing: glTF/Maya characters
# (Y-up) face +Z, Blender characters (Z-up) face -Y.
CONVENTIONAL_FORWARD = {"Y": AXES["+Z"], "Z": AXES["-Y"]}

# Bands of height (fractions) where the feet and the shins are sampled to read the facing.
_FOOT_BAND = (0.0, 0.04)
_SHIN_BAND = (0.04, 0.12)
# Below this asymmetry of the feet (fraction of height) they are no evidence: symmetric stumps and
# boots measure under 1 %, real feet 2 to 10 % (measured on the shared characters).
_WEAK_FEET = 0.015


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
) -> Frame:
    """Find the character's frame.

    Up comes from the stage's upAxis unless given.  Left-right is the principal horizontal axis of
    the surface (the arm span, the shoulders); forward is perpendicular to it, its sign read from the
    feet (toes reach further ahead of the shins than heels behind them), the file's convention
    breaking a tie.  A given ``forward`` is only projected to the horizontal plane.
    """
    up_vec = AXES[up_axis.upper()].copy() if up is None else np.asarray(up, dtype=np.float64)
    up_vec = up_vec / np.linalg.norm(up_vec)
    centroids, areas = _surface_samples(vertices, faces)
    heights = centroids @ up_vec
    # The extent comes from the vertices themselves: centroids fall short of the soles and the top.
    in_face = np.zeros(len(vertices), dtype=bool)
    in_face[faces.ravel()] = True  # (np.unique would sort every corner of millions of faces)
    vertex_heights = vertices[in_face] @ up_vec
    low, high = float(vertex_heights.min()), float(vertex_heights.max())
    height = high - low
    if not np.isfinite(height) or height <= 0:
        raise InputError(f"{where}: the mesh has no extent along up")

    horizontal = centroids - np.outer(heights, up_vec)
    center = np.average(horizontal, axis=0, weights=areas)

    if forward is not None:
        fwd = np.asarray(forward, dtype=np.float64)
        fwd = fwd - (fwd @ up_vec) * up_vec
        if np.linalg.norm(fwd) < 1e-9:
            raise UsageError("--forward is parallel to up")
        fwd /= np.linalg.norm(fwd)
        source = "given"
    else:
        e1, e2 = _plane_basis(up_vec)
        flat = np.stack([(horizontal - center) @ e1, (horizontal - center) @ e2], axis=1)
        cov = np.cov(flat.T, aweights=areas)
        evals, evecs = np.linalg.eigh(cov)
        side = evecs[:, 1]  # largest spread: the left-right axis
        side_world = side[0] * e1 + side[1] * e2
        fwd = np.cross(side_world, up_vec)
        fwd /= np.linalg.norm(fwd)
        score = _feet_forward_offset(centroids, areas, heights, low, height, fwd, up_vec) / height
        convention = CONVENTIONAL_FORWARD.get(up_axis.upper())
        if abs(score) >= _WEAK_FEET:
            fwd = fwd if score > 0 else -fwd
            source = f"detected from the feet ({score * 100:+.1f}% of height)"
        elif convention is not None and abs(fwd @ convention) > 0.5:
            fwd = fwd if fwd @ convention > 0 else -fwd
            source = "file convention (feet inconclusive)"
        else:
            fwd = fwd if score >= 0 else -fwd
            source = "feet (weak evidence)"
    left = np.cross(up_vec, fwd)
    left /= np.linalg.norm(left)
    origin = center + low * up_vec
    up_source = f"stage upAxis {up_axis.upper()}" if up is None else "given"
    return Frame(up=up_vec, forward=fwd, left=left, origin=origin, height=height, forward_source=source,
                 up_source=up_source)


def _feet_forward_offset(centroids, areas, heights, low, height, fwd, up) -> float:
    """How much further the feet reach ahead of the shins than behind them (world units)."""
    t = (heights - low) / height
    foot = (t >= _FOOT_BAND[0]) & (t <= _FOOT_BAND[1])
    if foot.sum() < 3:
        return 0.0
    lateral = centroids @ np.cross(up, fwd)
    lo, hi = np.percentile(lateral[foot], [5, 95])
    # Only shins straight above the feet: hands hanging at shin height must not move the reference.
    shin = (t > _SHIN_BAND[0]) & (t < _SHIN_BAND[1]) & (lateral > lo) & (lateral < hi)
    if shin.sum() < 3:
        return 0.0
    along = centroids @ fwd
    foot_along = along[foot] - np.average(along[shin], weights=areas[shin])
    return float(np.percentile(foot_along, 98) + np.percentile(foot_along, 2))


def _surface_samples(vertices, faces):
    tri = vertices[faces]
    centroids = tri.mean(axis=1)
    areas = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    keep = areas > 0
    return centroids[keep], areas[keep]


def _plane_basis(normal):
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(normal, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    return e1, e2
