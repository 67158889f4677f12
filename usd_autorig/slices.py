"""Limb slices: 360-degree ray fans and the march of their barycenters (Lopez & Poirel 2013, sec. 3).

From a point inside a limb, a fan of rays in the plane across the limb hits the surface from
inside; the hits make the slice polygon, whose barycenter -- each vertex weighted by the length of
its two half-edges, so uneven tessellation does not pull it -- is the limb's centre there.  The
march steps from barycenter to barycenter along the limb until the next point is outside.

The paper's fans lie in the horizontal plane, right for legs and hanging arms; for arms raised
toward a T the plane is turned across the limb's own direction, which the march follows.

Inside/outside is never read from ray parity (overlapping shells, holes and flipped normals make
parity lie): a fan is *inside* when nearly all its rays hit something close, measured against the
limb's own radius so far.
"""

from __future__ import annotations

import functools
import statistics
from dataclasses import dataclass, field

import numpy as np

from .raycast import RayScene

FAN_RAYS = 48
# A fan is "inside" while this share of its rays hit the surface.
_MIN_HIT_SHARE = 0.85
# A limb whose surface has a hole (an open scan) is followed on past it, up to this far (fraction of
# height), while the fans still meet this share of the surface around them.
_HOLE_BRIDGE = 0.15
_HOLED_SHARE = 0.5
# A slice whose median radius grows beyond this multiple of the limb's running radius has left the
# limb (into the torso, or past the tip into something else).
_RADIUS_JUMP = 2.5


@dataclass(frozen=True)
class Slice:
    center: np.ndarray  # (3,) where the fan was cast from
    axis: np.ndarray  # (3,) normal of the slice plane (the march direction)
    polygon: np.ndarray  # (k, 3) the hits, in fan order
    barycenter: np.ndarray  # (3,)
    radius: float  # median hit distance
    hit_share: float
    extent: np.ndarray  # (3,) max - min of the polygon per axis


@dataclass(frozen=True)
class Chain:
    """Barycenters along a limb, from its start to where the march stopped."""

    points: np.ndarray  # (n, 3)
    slices: tuple[Slice, ...]
    stop_reason: str = ""
    notes: tuple[str, ...] = field(default=())

    def arc_length(self) -> np.ndarray:
        if len(self.points) == 0:
            return np.zeros(0)
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.points, axis=0), axis=1))])

    def at_length(self, s: float) -> np.ndarray:
        """The point at arc length s along the chain (clamped to its ends)."""
        arc = self.arc_length()
        return np.array([np.interp(s, arc, self.points[:, k]) for k in range(3)])


def fan_directions(axis: np.ndarray, n: int = FAN_RAYS) -> np.ndarray:
    """n unit vectors evenly around ``axis``, starting from the direction closest to +z (forward)."""
    axis = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    ref = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = ref - (ref @ axis) * axis
    u /= np.linalg.norm(u)
    v = np.array([axis[1] * u[2] - axis[2] * u[1], axis[2] * u[0] - axis[0] * u[2], axis[0] * u[1] - axis[1] * u[0]])
    cos, sin = _circle(n)
    return cos * u + sin * v


@functools.lru_cache(maxsize=8)
def _circle(n: int):
    """(n, 1) cosines and sines of n angles evenly round a turn (every fan of a march shares them)."""
    theta = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    cos, sin = np.cos(theta)[:, None], np.sin(theta)[:, None]
    cos.flags.writeable = sin.flags.writeable = False
    return cos, sin


def weighted_barycenter(polygon: np.ndarray) -> np.ndarray:
    """Barycenter of a closed polygon's vertices, each weighted by half its two edges' lengths."""
    edges = np.linalg.norm(np.concatenate([polygon[1:], polygon[:1]]) - polygon, axis=1)  # edge i: to vertex i + 1
    weights = 0.5 * (edges + np.concatenate([edges[-1:], edges[:-1]]))
    if weights.sum() <= 0:
        return polygon.mean(axis=0)
    return (polygon * weights[:, None]).sum(axis=0) / weights.sum()


def cast_slice(scene: RayScene, center: np.ndarray, axis: np.ndarray, n_rays: int = FAN_RAYS,
               max_distance: float | None = None, clip: float | None = None) -> Slice:
    """One fan: a single batched Embree call of n_rays rays.

    ``clip`` shortens hits beyond it (default: twice the fan's median): where the plane grazes a
    neighbouring part (the torso at the armpit, the other leg) those few far hits would drag the
    barycenter out of the limb.
    """
    dirs = fan_directions(axis, n_rays)
    hits = scene.first_hits(np.broadcast_to(center, dirs.shape), dirs, max_distance)
    ok = hits.hit
    share = float(ok.mean())
    if ok.sum() < 3:
        empty = np.zeros((0, 3))
        return Slice(np.asarray(center, float), np.asarray(axis, float), empty, np.asarray(center, float), np.inf, share, np.zeros(3))
    distance = hits.distance[ok]
    radius = float(np.median(distance))
    distance = np.minimum(distance, clip if clip is not None else 2.0 * radius)
    polygon = center + dirs[ok] * distance[:, None]
    return Slice(
        center=np.asarray(center, dtype=np.float64),
        axis=np.asarray(axis, dtype=np.float64),
        polygon=polygon,
        barycenter=weighted_barycenter(polygon),
        radius=float(np.median(distance)),
        hit_share=share,
        extent=polygon.max(axis=0) - polygon.min(axis=0),
    )


def march(
    scene: RayScene,
    start: np.ndarray,
    direction: np.ndarray,
    step: float,
    max_steps: int = 200,
    follow: bool = True,
    until=None,
    within=None,
    bridge: float = 0.0,
    n_rays: int = FAN_RAYS,
) -> Chain:
    """March barycenters from ``start`` along ``direction`` until the next point is outside.

    ``follow`` turns the slice plane with the limb (the direction of the last barycenters);
    otherwise the plane stays across ``direction``.  ``until(point) -> bool`` is an extra stop
    condition (the armpit's cross-section).  Characters built of separate parts leave gaps between
    them (a robot's knee): where the next fan is outside, the march looks up to ``bridge`` further
    along for the next part, but only while ``within(point)`` (the silhouette) says the limb goes on.
    """
    d = np.asarray(direction, dtype=np.float64)
    d /= np.linalg.norm(d)
    center = np.asarray(start, dtype=np.float64)
    points: list[np.ndarray] = []
    slices: list[Slice] = []
    reason = "max steps"
    for _ in range(max_steps):  # march steps, each one batched fan
        sl, why = _inside_slice(scene, center, d, slices, n_rays)
        if sl is None and points and bridge > 0 and within is not None:
            for k in range(1, int(_HOLE_BRIDGE / step) + 1):  # look-ahead steps over a gap
                probe = center + k * step * d
                if not within(probe):
                    break
                sl, _ = _inside_slice(scene, probe, d, slices, n_rays)
                if sl is not None:
                    break
                # Past a gap between two parts, only a hole in the limb's surface: fans that still
                # meet most of it all round.
                if k * step > bridge and _fan_share(scene, probe, d, slices, n_rays) < _HOLED_SHARE:
                    break
        if sl is None:
            reason = why
            break
        bary = sl.barycenter
        if until is not None and until(bary):
            reason = "reached the stop"
            break
        if within is not None and not within(bary):
            reason = "left the silhouette"
            break
        points.append(bary)
        slices.append(sl)
        if follow and len(points) >= 3:
            heading = points[-1] - points[max(0, len(points) - 5)]
            if np.linalg.norm(heading) > 1e-9:
                heading /= np.linalg.norm(heading)
                d = 0.5 * d + 0.5 * heading
                d /= np.linalg.norm(d)
        center = bary + step * d
    return Chain(points=np.array(points).reshape(-1, 3), slices=tuple(slices), stop_reason=reason)


def _fan_share(scene, center, d, slices, n_rays) -> float:
    radius_cap = None if not slices else 4.0 * _running_radius(slices)
    return cast_slice(scene, center, d, n_rays, max_distance=radius_cap).hit_share


def _inside_slice(scene, center, d, slices, n_rays):
    """The fan at ``center`` if it is inside the limb, else (None, why)."""
    running = _running_radius(slices) if slices else None
    radius_cap, clip = (None, None) if running is None else (4.0 * running, 2.0 * running)
    sl = cast_slice(scene, center, d, n_rays, max_distance=radius_cap, clip=clip)
    if sl.hit_share < _MIN_HIT_SHARE:
        return None, "left the mesh (rays escape)"
    if running is not None and sl.radius > _RADIUS_JUMP * running:
        return None, "left the limb (slice widens)"
    return sl, ""


def find_inside(scene: RayScene, candidates: np.ndarray, axis: np.ndarray, n_rays: int = FAN_RAYS):
    """The first candidate point whose fan is inside (all rays hit); None if there is none."""
    for point in candidates:  # a handful of candidate entry points, one fan each
        sl = cast_slice(scene, point, axis, n_rays)
        if sl.hit_share >= _MIN_HIT_SHARE:
            return point
    return None


def _running_radius(slices) -> float:
    return statistics.median(float(s.radius) for s in slices[-6:])  # six numbers: no array needed
