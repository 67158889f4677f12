"""Pictures of what each stage saw (``--debug DIR``): a person reads a rigging bug off them at once.

- ``1_silhouette.png``: the frontal grid's hits (the paper's fig. 1a);
- ``2_bodymap.png``: the outline, the crotch arch, the side paths and the body-map points (fig. 1b);
- ``3_slices.png``: every slice polygon and its barycenter, front and side views (figs. 1c, 1d);
- ``4_joints.png``: the joints and bones over the mesh, front and side views.
"""

from __future__ import annotations

import os

import numpy as np
from PIL import Image, ImageDraw

from . import template

_SIZE = 720
_BG = (255, 255, 255)
_MESH = (200, 200, 205)
_SIDE_COLOUR = {"left": (220, 40, 40), "right": (40, 90, 220)}


def debug_images(directory: str, sil, cut, bmap, placement, vertices, faces) -> list[str]:
    """Write the pictures of every stage that ran (``bmap`` / ``placement`` may be None).

    ``sil`` is the frontal grid as cast, ``cut`` the silhouette with the body map's seam cuts.
    """
    os.makedirs(directory, exist_ok=True)
    paths = []

    img = _mask_image(sil.mask)
    paths.append(_save(img, directory, "1_silhouette.png"))
    if bmap is None:
        # The body map failed: its outline still shows what the walk had to work with.
        from .bodymap import outline

        view = _View(sil, axes=(0, 1))
        img = view.canvas(_mask_image(sil.mask, colour=_MESH))
        try:
            view.polyline(ImageDraw.Draw(img), outline(sil), (120, 120, 120), closed=True)
        except Exception:  # an empty silhouette has no outline; the picture stays plain
            pass
        paths.append(_save(img, directory, "2_bodymap.png"))
        return paths

    view = _View(cut, axes=(0, 1))
    img = view.canvas(_mask_image(cut.mask, colour=_MESH))
    draw = ImageDraw.Draw(img)
    view.polyline(draw, bmap.outline, (120, 120, 120), closed=True)
    view.polyline(draw, bmap.arch, (0, 160, 0), width=3)
    for side in ("left", "right"):
        view.polyline(draw, bmap.side_path[side], _SIDE_COLOUR[side], width=3)
        for point in (bmap.hand[side], bmap.foot[side], bmap.armpit[side]):
            view.dot(draw, point, _SIDE_COLOUR[side], 5)
    view.dot(draw, bmap.crotch, (0, 160, 0), 6)
    view.dot(draw, bmap.top, (0, 0, 0), 6)
    paths.append(_save(img, directory, "2_bodymap.png"))
    if placement is None:
        return paths

    front, side = _two_views(vertices, faces)
    for panel, axes in ((front, (0, 1)), (side, (2, 1))):
        d = ImageDraw.Draw(panel.image)
        for chain in placement.chains.values():
            for sl in chain.slices:
                if len(sl.polygon):
                    panel.polyline(d, sl.polygon[:, axes], (255, 150, 0), closed=True)
            panel.polyline(d, chain.points[:, axes], (200, 0, 0), width=2)
    paths.append(_save(_side_by_side(front.image, side.image), directory, "3_slices.png"))

    front, side = _two_views(vertices, faces)
    pos = placement.positions
    for panel, axes in ((front, (0, 1)), (side, (2, 1))):
        d = ImageDraw.Draw(panel.image)
        for j, parent in enumerate(template.PARENT_INDEX):
            if parent >= 0:
                panel.polyline(d, pos[[parent, j]][:, axes], (30, 30, 30), width=2)
        for j, name in enumerate(template.JOINT_NAMES):
            colour = _SIDE_COLOUR["left"] if name.startswith("Left") else _SIDE_COLOUR["right"] if name.startswith("Right") else (0, 150, 0)
            panel.dot(d, pos[j, list(axes)], colour, 4)
    paths.append(_save(_side_by_side(front.image, side.image), directory, "4_joints.png"))
    return paths


class _View:
    """Maps normalised-frame 2D coordinates to pixels of a square canvas."""

    def __init__(self, sil=None, axes=(0, 1), lo=None, hi=None):
        if sil is not None:
            h, w = sil.shape
            lo = np.array([sil.x0, sil.y0])
            hi = lo + np.array([w, h]) * sil.spacing
        self.lo, self.hi = np.asarray(lo, float), np.asarray(hi, float)
        self.scale = (_SIZE - 20) / max(self.hi - self.lo)
        self.axes = axes
        self.image = Image.new("RGB", (_SIZE, _SIZE), _BG)

    def canvas(self, mask_img):
        w = int(round((self.hi[0] - self.lo[0]) * self.scale))
        h = int(round((self.hi[1] - self.lo[1]) * self.scale))
        self.image.paste(mask_img.resize((max(w, 1), max(h, 1)), Image.NEAREST), (10, _SIZE - 10 - h))
        return self.image

    def px(self, xy):
        xy = np.atleast_2d(np.asarray(xy, float))
        return np.stack([10 + (xy[:, 0] - self.lo[0]) * self.scale, _SIZE - 10 - (xy[:, 1] - self.lo[1]) * self.scale], axis=1)

    def polyline(self, draw, xy, colour, width=1, closed=False):
        pts = self.px(xy)
        if closed and len(pts):
            pts = np.vstack([pts, pts[:1]])
        if len(pts) >= 2:
            draw.line([tuple(p) for p in pts], fill=colour, width=width)

    def dot(self, draw, xy, colour, r):
        x, y = self.px(xy)[0]
        draw.ellipse([x - r, y - r, x + r, y + r], fill=colour, outline=(0, 0, 0))


def _mask_image(mask, colour=(0, 0, 0)):
    rgb = np.full(mask.shape + (3,), 255, np.uint8)
    rgb[mask] = colour
    return Image.fromarray(rgb[::-1])


def _two_views(vertices, faces):
    used = vertices[np.unique(faces)]
    lo, hi = used.min(axis=0), used.max(axis=0)
    views = []
    for axes in ((0, 1), (2, 1)):
        v = _View(lo=lo[list(axes)], hi=hi[list(axes)], axes=axes)
        _fill_triangles(v, vertices[:, list(axes)], faces)
        views.append(v)
    return views


def _fill_triangles(view, xy, faces):
    draw = ImageDraw.Draw(view.image)
    px = view.px(xy)
    for tri in px[faces]:  # drawing calls, one per triangle: only for --debug pictures
        draw.polygon([tuple(p) for p in tri], fill=_MESH)


def _side_by_side(a, b):
    out = Image.new("RGB", (a.width + b.width, max(a.height, b.height)), _BG)
    out.paste(a, (0, 0))
    out.paste(b, (a.width, 0))
    return out


def _save(img, directory, name):
    path = os.path.join(directory, name)
    img.save(path, optimize=False)
    return path
