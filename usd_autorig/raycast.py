"""The Embree scene and batched ray queries: one embreex call per batch, never a loop over rays."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

# Embree takes float32; the scene is built in the character's normalised frame (height 1), so a
# fixed epsilon is meaningful at any input scale.
_FAR = np.float32(1e30)


@dataclass
class Hits:
    distance: np.ndarray  # (n,) float64, inf where the ray missed
    triangle: np.ndarray  # (n,) int64, -1 where the ray missed
    normal: np.ndarray  # (n, 3) float64 geometric normal (not normalised), zeros where missed

    @property
    def hit(self) -> np.ndarray:
        return self.triangle >= 0


class RayScene:
    """An Embree scene over one triangle mesh (vertices in the normalised character frame)."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)
        self._scene = rtcore_scene.EmbreeScene()
        TriangleMesh(
            scene=self._scene,
            vertices=self.vertices.astype(np.float32),
            indices=self.faces.astype(np.int32),
        )

    def first_hits(self, origins: np.ndarray, directions: np.ndarray, max_distance=None) -> Hits:
        """First intersection of each ray (directions need not be unit; distances are in their units)."""
        origins = np.ascontiguousarray(np.broadcast_to(origins, np.shape(directions)), dtype=np.float32)
        directions = np.ascontiguousarray(directions, dtype=np.float32)
        if len(directions) == 0:
            return Hits(np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 3)))
        if max_distance is None:
            dists = np.full(len(directions), _FAR, dtype=np.float32)
        else:
            dists = np.ascontiguousarray(np.broadcast_to(max_distance, (len(directions),)), dtype=np.float32)
        out = self._scene.run(origins, directions, dists=dists, output=1)
        tri = np.asarray(out["primID"], dtype=np.int64)
        dist = np.where(tri >= 0, np.asarray(out["tfar"], dtype=np.float64), np.inf)
        normal = np.where((tri >= 0)[:, None], np.asarray(out["Ng"], dtype=np.float64), 0.0)
        return Hits(dist, tri, normal)

    def all_hits(self, origins: np.ndarray, directions: np.ndarray, max_hits: int = 32):
        """Every intersection along each ray, as (ray index, distance, triangle) arrays sorted per ray.

        Re-casts the rays that hit from just past each hit: a loop over depth layers, each layer one
        batched call.
        """
        directions = np.asarray(directions, dtype=np.float64)
        origins = np.array(np.broadcast_to(origins, directions.shape), dtype=np.float64)
        norms = np.linalg.norm(directions, axis=1)
        unit = directions / np.where(norms > 0, norms, 1.0)[:, None]
        live = np.arange(len(unit))
        travelled = np.zeros(len(unit))
        rays, dists, tris = [], [], []
        eps = 1e-5
        for _ in range(max_hits):
            if len(live) == 0:
                break
            hits = self.first_hits(origins[live], unit[live])
            ok = hits.hit
            live, dist, tri = live[ok], hits.distance[ok], hits.triangle[ok]
            total = travelled[live] + dist
            rays.append(live)
            dists.append(total)
            tris.append(tri)
            travelled[live] = total + eps
            origins[live] = origins[live] + unit[live] * (dist + eps)[:, None]
        if not rays:
            return np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64)
        ray = np.concatenate(rays)
        dist = np.concatenate(dists)
        tri = np.concatenate(tris)
        order = np.lexsort((dist, ray))
        return ray[order], dist[order], tri[order]
