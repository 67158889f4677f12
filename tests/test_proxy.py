"""The bounded-size stand-ins of proxy.py: clustering, the decimated weight proxy and the transfer
back to every vertex, and that rigging a subdivided character gives the original's joints."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks import speed
from shapes import uv_sphere
from usd_autorig import pipeline, proxy, proxy_transfer, read, weights
from usd_autorig.beside import Beside
from usd_autorig.raycast import RayScene


def _sphere(center, radius, n=40):
    """A closed UV sphere (poles welded) of about 2 n^2 triangles."""
    pts, tris = uv_sphere(n)
    return pts * radius + center, tris


def _dense(skin, joints):
    out = np.zeros((len(skin.indices), joints))
    rows = np.repeat(np.arange(len(skin.indices)), skin.indices.shape[1])
    np.add.at(out, (rows, skin.indices.ravel()), skin.weights.ravel())
    return out


def test_cluster_bounds_size_and_keeps_points_near():
    pts, tri = _sphere(np.zeros(3), 1.0, n=80)
    reduced = proxy.cluster(pts, tri, 2000)
    assert 2000 * 0.7 <= len(reduced.faces) <= 2000 * 1.15
    cell = np.sqrt(3 * 4 * np.pi / 2000)
    assert np.linalg.norm(pts - reduced.points[reduced.vertex_map], axis=1).max() <= cell * np.sqrt(3)
    small = proxy.cluster(pts, tri, len(tri))
    assert small.points is not None and len(small.faces) == len(tri)  # small enough: as it is


def test_cluster_never_joins_two_shells():
    """A sleeve 0.2 % outside an arm, far closer than a cell: each keeps its own points."""
    inner, inner_tri = _sphere(np.zeros(3), 1.0, n=80)
    outer, outer_tri = _sphere(np.zeros(3), 1.002, n=80)
    pts = np.concatenate([inner, outer])
    tri = np.concatenate([inner_tri, outer_tri + len(inner)])
    reduced = proxy.cluster(pts, tri, 4000)
    radius = np.linalg.norm(reduced.points[reduced.vertex_map], axis=1)
    assert np.allclose(radius[: len(inner)], 1.0) and np.allclose(radius[len(inner):], 1.002)
    # and no triangle spans the two
    corner_radius = np.linalg.norm(reduced.points[reduced.faces], axis=2)
    assert (np.ptp(corner_radius, axis=1) < 1e-3).all()


def test_decimate_keeps_a_small_shell_apart():
    big, big_tri = _sphere(np.zeros(3), 1.0, n=60)
    tiny, tiny_tri = _sphere(np.array([1.2, 0.0, 0.0]), 0.05, n=12)
    pts = np.concatenate([big, tiny])
    tri = np.concatenate([big_tri, tiny_tri + len(big)])
    reduced = proxy.decimate(pts, tri, 600)
    assert len(reduced.faces) <= 700
    tiny_rows = np.arange(len(big), len(pts))
    went = reduced.points[reduced.vertex_map[tiny_rows]]
    # Every point of the tiny shell went into a proxy point of the tiny shell, none onto the big one.
    assert np.linalg.norm(went - [1.2, 0.0, 0.0], axis=1).max() < 0.1


def test_closest_point_on_triangle_matches_brute_force():
    rng = np.random.default_rng(3)
    tri = rng.normal(size=(200, 3, 3))
    p = rng.normal(size=(200, 3)) * 2
    bary, d2 = proxy._closest_on_triangles(p, tri)
    assert np.allclose(bary.sum(axis=1), 1) and (bary >= 0).all()
    u, v = np.meshgrid(np.linspace(0, 1, 201), np.linspace(0, 1, 201))
    inside = (u + v) <= 1
    samples = np.stack([1 - u[inside] - v[inside], u[inside], v[inside]], 1)  # (S, 3)
    brute = np.einsum("sc,tcx->tsx", samples, tri)
    best = ((brute - p[:, None]) ** 2).sum(-1).min(axis=1)
    assert (d2 <= best + 1e-9).all()
    assert np.allclose(d2, best, atol=1e-3)


def test_transfer_rows_normalised_and_independent_of_threads(monkeypatch):
    pts, tri = _sphere(np.zeros(3), 1.0, n=60)
    reduced = proxy.decimate(pts, tri, 800)
    rng = np.random.default_rng(0)
    k = 4
    idx = np.stack([rng.permutation(12)[:k] for _ in range(len(reduced.points))]).astype(np.int32)
    val = rng.random((len(reduced.points), k)).astype(np.float32)
    val /= val.sum(axis=1, keepdims=True)
    monkeypatch.setattr(proxy_transfer, "_CHUNK", 1000)
    monkeypatch.setattr(proxy_transfer, "THREADS", 1)
    one = proxy.transfer(pts, reduced, idx, val, k)
    monkeypatch.setattr(proxy_transfer, "THREADS", 2)
    two = proxy.transfer(pts, reduced, idx, val, k)
    assert np.array_equal(one[0], two[0]) and np.array_equal(one[1], two[1])
    assert np.allclose(one[1].sum(axis=1), 1, atol=1e-6)
    assert (np.diff(one[1], axis=1) <= 0).all()  # sorted descending
    # A point at a proxy point takes that point's row.
    at = np.flatnonzero(np.linalg.norm(pts - reduced.points[reduced.vertex_map], axis=1) < 1e-9)
    for i in at[:20]:
        row = dict(zip(idx[reduced.vertex_map[i]], val[reduced.vertex_map[i]]))
        got = dict(zip(one[0][i], one[1][i]))
        assert all(abs(row.get(j, 0) - w) < 1e-4 for j, w in got.items() if w > 0)


@pytest.fixture(scope="module")
def cesium(shared_assets):
    source = shared_assets / "CesiumMan.usda"
    rig = pipeline.rig(read.open_stage(str(source)), pipeline.RigOptions(weights=False))
    points, tri, up, mpu = speed.welded_mesh(source)
    return source, rig, points, tri, up, mpu


@pytest.mark.shared
def test_proxy_weights_agree_with_the_full_solve(cesium):
    _, rig, points, tri, _, _ = cesium
    dense_points, dense_tri = speed.subdivide(points, tri, 3)  # 42k triangles
    assert len(dense_tri) > proxy.PROXY_TRIANGLES
    local = rig.frame.to_local(dense_points)
    positions = rig.frame.to_local(rig.skeleton.positions)
    scene = RayScene(local, dense_tri)
    args = (local, dense_tri, positions, rig.skeleton.parents, rig.skeleton.names)
    full = weights.compute_weights(*args, scene=scene)
    near = proxy.compute_weights(*args, scene=scene)
    joints = len(rig.skeleton.names)
    a, b = _dense(full, joints), _dense(near, joints)
    assert np.allclose(b.sum(axis=1), 1, atol=1e-5)  # every vertex weighted, rows normalised
    assert (a.argmax(axis=1) == b.argmax(axis=1)).mean() > 0.95
    assert np.minimum(a, b).sum(axis=1).mean() > 0.9


@pytest.mark.shared
def test_subdivided_character_keeps_its_joints(cesium, tmp_path):
    """Subdivided 4x (19k triangles): the full scene, the weights on a proxy."""
    _, rig, points, tri, up, mpu = cesium
    dense_points, dense_tri = speed.subdivide(points, tri, 2)
    assert len(dense_tri) > proxy.PROXY_TRIANGLES
    path = tmp_path / "cesium_x4.usdc"
    speed.write_mesh(path, dense_points, dense_tri, up, mpu)
    dense = pipeline.rig(read.open_stage(str(path)))
    offset = np.linalg.norm(dense.skeleton.positions - rig.skeleton.positions, axis=1) / rig.frame.height
    assert offset.max() < 0.005, dict(zip(rig.skeleton.names, np.round(offset * 100, 3)))
    assert len(dense.weights.indices) == len(dense_points)
    assert np.allclose(dense.weights.weights.sum(axis=1), 1, atol=1e-5)


@pytest.mark.shared
def test_clustered_scene_keeps_the_joints(cesium, tmp_path, monkeypatch):
    """Subdivided 36x (168k triangles) with the scene clustered to 150k: cells coarser than the 250k
    of a real run at 1M triangles and more.  The joints are placed on the surface itself and the
    frame measured on it, so they do not move at all: when they were placed on the clustering the
    Hips moved 0.5 % (the crotch half a pixel), and with the frame measured on it a hand 0.6 %."""
    _, rig, points, tri, up, mpu = cesium
    dense_points, dense_tri = speed.subdivide(points, tri, 6)
    path = tmp_path / "cesium_x36.usdc"
    speed.write_mesh(path, dense_points, dense_tri, up, mpu)
    monkeypatch.setattr(proxy, "SCENE_TRIANGLES", 150_000)
    dense = pipeline.rig(read.open_stage(str(path)), pipeline.RigOptions(weights=False))
    offset = np.linalg.norm(dense.skeleton.positions - rig.skeleton.positions, axis=1) / rig.frame.height
    assert offset.max() < 0.0005, dict(zip(rig.skeleton.names, np.round(offset * 100, 3)))


@pytest.mark.shared
def test_hidden_part_far_away_is_weighted_too(cesium, tmp_path, monkeypatch):
    """A dense body with an invisible part lying far off (a guide mesh): the scene is clustered from
    the visible body alone, the weights' proxy from every face, and every point of both is weighted."""
    from pxr import Usd, UsdGeom

    _, rig, points, tri, up, mpu = cesium
    dense_points, dense_tri = speed.subdivide(points, tri, 2)
    path = tmp_path / "cesium_hidden.usdc"
    speed.write_mesh(path, dense_points, dense_tri, up, mpu)
    stage = Usd.Stage.Open(str(path))
    guide = UsdGeom.Mesh.Define(stage, "/Character/Guide")
    far = float(np.ptp(dense_points, axis=0).max()) * 1e6
    guide.CreatePointsAttr([(far, 0, 0), (far + 1, 0, 0), (far, 1, 0), (far, 0, 1)])
    guide.CreateFaceVertexCountsAttr([3, 3, 3, 3])
    guide.CreateFaceVertexIndicesAttr([0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3])
    UsdGeom.Imageable(guide).MakeInvisible()
    stage.GetRootLayer().Save()
    monkeypatch.setattr(proxy, "SCENE_TRIANGLES", 15_000)
    dense = pipeline.rig(read.open_stage(str(path)))
    assert len(dense.weights.indices) == len(dense_points) + 4
    assert np.allclose(dense.weights.weights.sum(axis=1), 1, atol=1e-5)
    offset = np.linalg.norm(dense.skeleton.positions - rig.skeleton.positions, axis=1) / rig.frame.height
    assert offset.max() < 0.02  # a scene clustered this coarsely (15k of 19k) still finds the joints


def test_prepared_ahead_in_a_thread_gives_the_same_weights():
    pts, tri = _sphere(np.zeros(3), 1.0, n=100)
    assert len(tri) > proxy.PROXY_TRIANGLES
    scene = RayScene(pts, tri)
    positions = np.array([[0.0, -0.5, 0.0], [0.0, 0.0, 0.0], [0.0, 0.5, 0.0]])
    parents = np.array([-1, 0, 1])
    inline = proxy.compute_weights(pts, tri, positions, parents, scene=scene)
    ahead = Beside(proxy.prepare, pts, tri, None, True)
    threaded = proxy.compute_weights(pts, tri, positions, parents, scene=scene, prepared=ahead.result())
    assert ahead.seconds > 0
    assert np.array_equal(inline.indices, threaded.indices) and np.array_equal(inline.weights, threaded.weights)



def test_part_orientation_from_the_clusterings_shells_matches_the_welded_one():
    from usd_autorig import inside

    a, ta = _sphere(np.zeros(3), 1.0, n=50)
    b, tb = _sphere(np.array([3.0, 0.0, 0.0]), 0.5, n=50)
    pts = np.concatenate([a, b])
    tri = np.concatenate([ta, tb[:, ::-1] + len(a)])  # the second part modelled inside out
    reduced = proxy.cluster(pts, tri, len(tri) // 4)
    assert reduced.shell is not None and reduced.shell.max() == 1
    scene = RayScene(pts, tri)
    got = proxy.part_orientation(scene, reduced.shell)
    assert np.array_equal(got, inside.face_orientation(scene))
    assert (got[: len(ta)] == 1).all() and (got[len(ta):] == -1).all()
