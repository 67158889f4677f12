"""A shared character carrying its artist's own skeleton, as issue 12 scores ``--skin-only``: a
UsdSkel Skeleton with the artist's joint names (made valid path elements), hierarchy and positions,
identity orientations, no weights, beside the meshes of NAME.usda (which it sublayers, untouched)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdSkel, Vt


def joint_order(joints: dict) -> list[str]:
    """The artist's joints, parents first (UsdSkel requires it)."""
    parents, order, seen = joints["parents"], [], set()

    def visit(j):
        if j in seen:
            return
        p = parents.get(j)
        if p is not None and p in joints["joints"]:
            visit(p)
        seen.add(j)
        order.append(j)

    for j in joints["joints"]:
        visit(j)
    return order


def write_stage_with_skeleton(usda: str | Path, joints: dict, out: str | Path) -> str:
    """Write ``out``: a layer over ``usda`` adding /<defaultPrim>/ArtistSkeleton.  Returns its path."""
    src = Usd.Stage.Open(str(usda))
    top = src.GetDefaultPrim() or next(iter(src.GetPseudoRoot().GetChildren()))
    layer = Sdf.Layer.CreateNew(str(out))
    layer.subLayerPaths.append(str(Path(usda).resolve()))
    for key in ("upAxis", "metersPerUnit"):  # stage metadata is read from the root layer only
        if src.GetRootLayer().pseudoRoot.HasInfo(key):
            layer.pseudoRoot.SetInfo(key, src.GetRootLayer().pseudoRoot.GetInfo(key))
    stage = Usd.Stage.Open(layer)
    order = joint_order(joints)
    index = {j: i for i, j in enumerate(order)}
    tokens = []
    for j in order:
        p = joints["parents"].get(j)
        leaf = Tf.MakeValidIdentifier(j)
        tokens.append(leaf if p is None or p not in index else f"{tokens[index[p]]}/{leaf}")
    pos = np.array([joints["joints"][j] for j in order], dtype=np.float64)
    bind = [Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(*map(float, q))) for q in pos]
    rest = []
    for j, q in zip(order, pos):
        p = joints["parents"].get(j)
        rel = q - pos[index[p]] if p is not None and p in index else q
        rest.append(Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(*map(float, rel))))
    skel = UsdSkel.Skeleton.Define(stage, top.GetPath().AppendChild("ArtistSkeleton"))
    skel.CreateJointsAttr(Vt.TokenArray(tokens))
    skel.CreateJointNamesAttr(Vt.TokenArray([Tf.MakeValidIdentifier(j) for j in order]))
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray(bind))
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray(rest))
    layer.defaultPrim = top.GetName()
    layer.Save()
    return str(out)
