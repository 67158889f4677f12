"""Mirror-symmetric weights (weights_mirror) on a symmetric character with a lopsided skeleton."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from tests.test_weights import J, NAMES, PARENTS, T_ARMS, concatenate, humanoid
from usd_autorig.raycast import RayScene
from usd_autorig.weights import compute_weights
from usd_autorig.weights_mirror import mirror_joints


def _dense(sw, n_joints):
    w = np.zeros((len(sw.indices), n_joints))
    np.put_along_axis(w, sw.indices.astype(np.int64), sw.weights, 1)
    return w


def test_mirror_joints_pair_left_and_right():
    mirror, pairs = mirror_joints(NAMES)
    assert mirror[J["LeftForeArm"]] == J["RightForeArm"] and mirror[J["RightUpLeg"]] == J["LeftUpLeg"]
    assert mirror[J["Spine1"]] == J["Spine1"]
    assert len(pairs) == sum(n.startswith("Left") for n in NAMES)
    assert mirror_joints(None) is None and mirror_joints(["root", "a", "b"]) is None


def test_a_symmetric_body_gets_symmetric_weights_from_a_lopsided_skeleton():
    parts, pos = humanoid(T_ARMS)
    vertices, faces, _ = concatenate(parts)
    pos = pos.copy()
    # The raycast never places the two sides exactly alike: the left shoulder a little lower and out.
    pos[J["LeftArm"]] += (0.006, -0.008, 0.0)
    pos[J["LeftUpLeg"]] += (0.0, 0.01, 0.0)
    scene = RayScene(vertices, faces)
    mirror, _ = mirror_joints(NAMES)
    x = vertices * (-1.0, 1.0, 1.0)
    dist, partner = cKDTree(vertices).query(x)
    paired = dist < 1e-6
    assert paired.mean() > 0.9

    def asymmetry(sw):
        w = _dense(sw, len(NAMES))
        return np.abs(w[paired] - w[partner[paired]][:, mirror]).max(axis=1)

    sym = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=scene, mirror=True)
    lopsided = compute_weights(vertices, faces, pos, PARENTS, NAMES, scene=scene, mirror=False)
    assert asymmetry(lopsided).max() > 0.1  # without the rule the sides differ
    # Rigid shells and seam closing come after and may each move a shell as one; the body stays mirrored.
    assert np.quantile(asymmetry(sym), 0.99) < 0.02
