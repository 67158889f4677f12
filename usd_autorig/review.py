"""``--preview FILE.png``: one review image a supervisor judges a rig from, also as a thumbnail.

Front and right-side views of the shaded mesh, coloured by its skin weights (each joint its own
colour, a vertex the blend of its joints' colours by weight, so a weight boundary shows where a
bend will happen and a bleed across the body shows at once), the skeleton drawn over it (the
character's left bones red, right bones blue, the middle black), and joints whose confidence is
below ``LOW_CONFIDENCE`` (the confidence module's review threshold) ringed, the weakest few named.
Vertices with no weight are magenta.
"""

from __future__ import annotations

import colorsys
import os

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from .confidence import JOINT_REVIEW_BELOW, REVIEW_BELOW, overall
from .preview import _SIZE, _View, _side_by_side
from .raster import rasterise

# A joint less sure than this is ringed in the picture: the same threshold the warnings use, so the
# picture and the report flag the same joints.
LOW_CONFIDENCE = JOINT_REVIEW_BELOW
# Only the weakest few ringed joints are named: more labels overlap and nothing is readable.
_NAMED = 3
_BG = (255, 255, 255)
_UNWEIGHTED = (255, 0, 220)
_NO_WEIGHTS = (190, 190, 195)
_SIDE_COLOUR = {"left": (215, 25, 25), "right": (25, 70, 215), "middle": (15, 15, 15)}
_LOW = (255, 30, 0)
# A joint this far from the mid-plane (in heights) belongs to a side.
_MID = 0.02
_MARGIN = 16


def write_preview(path: str, rigs, title: str = "") -> str:
    """Render ``rigs`` (one per character) and write the PNG atomically; return the absolute path."""
    from .write import atomic_output

    image = render(rigs, title)
    path = os.path.abspath(path)
    with atomic_output(path) as tmp:
        image.save(tmp, format="PNG")
    return path


def render(rigs, title: str = "") -> Image.Image:
    panels = []
    lines = []
    for rig in rigs:
        front, side = _views(rig)
        panels.append(_side_by_side(front, side))
        lines.append(_summary(rig))
    body = panels[0]
    for panel in panels[1:]:
        body = _side_by_side(body, panel)
    return _framed(body, title, lines)


def joint_palette(count: int) -> np.ndarray:
    """(count, 3) colours in [0, 1]: consecutive joints (parent and child) far apart in hue."""
    hues = (np.arange(count) * 0.618034) % 1.0
    return np.array([colorsys.hsv_to_rgb(h, 0.7, 0.95) for h in hues])


def vertex_colours(skin, vertex_count: int, joint_count: int) -> np.ndarray:
    """(N, 3) in [0, 1]: the weighted blend of each vertex's joints' colours."""
    if skin is None:
        return np.tile(np.array(_NO_WEIGHTS) / 255.0, (vertex_count, 1))
    palette = joint_palette(joint_count)
    w = np.asarray(skin.weights, dtype=np.float64)
    idx = np.clip(np.asarray(skin.indices), 0, joint_count - 1)
    colours = (palette[idx] * w[..., None]).sum(axis=1)
    total = w.sum(axis=1)
    colours[total > 0] /= total[total > 0, None]
    colours[total <= 0] = np.array(_UNWEIGHTED) / 255.0
    return colours


def _views(rig):
    character = rig.character
    local = rig.frame.to_local(character.vertices)
    faces = character.faces[character.shaping_faces]
    if len(faces) == 0:
        faces = character.faces
    joints = rig.frame.to_local(rig.skeleton.positions)
    colours = vertex_colours(rig.weights, len(local), len(rig.skeleton.names))
    dominant = (np.zeros(len(local), dtype=np.int64) if rig.weights is None
                else np.asarray(rig.weights.indices)[:, 0].astype(np.int64))
    used = local[np.unique(faces)]
    lo = np.minimum(used.min(axis=0), joints.min(axis=0))
    hi = np.maximum(used.max(axis=0), joints.max(axis=0))
    images = []
    # Front: seen from ahead (+forward), the character's left on the image's right, nearer = larger z.
    # Side: seen from the character's right, facing the image's right, nearer = smaller x.
    for axes, depth, toward in (((0, 1), -local[:, 2], np.array([0.0, 0.0, 1.0])),
                                ((2, 1), local[:, 0], np.array([-1.0, 0.0, 0.0]))):
        view = _View(lo=lo[list(axes)], hi=hi[list(axes)], axes=axes)
        # One scale for both views (the widest extent of the three), so that they compare.
        view.scale = (_SIZE - 20) / max(hi - lo)
        pixels = _shaded(view, local, depth, faces, colours, dominant, toward)
        view.image = Image.fromarray(pixels)
        _draw_skeleton(view, rig, joints, labels=axes == (0, 1))
        images.append(_crop(view.image, view, lo[list(axes)], hi[list(axes)]))
    return images


def _shaded(view, local, depth, faces, colours, dominant, toward) -> np.ndarray:
    xy = view.px(local[:, list(view.axes)])
    r = rasterise(xy, depth, faces, _SIZE, _SIZE)
    hit = r.face >= 0
    tri = local[faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-30)
    # A headlight a little from above: the surface's shape reads, whichever way faces wind.
    light = toward + np.array([0.0, 0.6, 0.0])
    light /= np.linalg.norm(light)
    shade = 0.4 + 0.6 * np.abs(normals @ light)
    f = r.face[hit]
    rgb = (colours[faces[f]] * r.bary[hit][..., None]).sum(axis=1) * shade[f, None]
    out = np.full((_SIZE, _SIZE, 3), _BG, dtype=np.uint8)
    out[hit] = np.clip(rgb * 255.0, 0, 255).astype(np.uint8)
    # Where the dominant joint changes, a dark line: the blend alone is hard to read at thumbnail
    # size.  A pixel's dominant joint is its nearest corner's.
    owner = np.full(r.face.shape, -1, dtype=np.int64)
    owner[hit] = dominant[faces[f, np.argmax(r.bary[hit], axis=1)]]
    change = np.zeros_like(hit)
    for axis in (0, 1):
        step = (owner != np.roll(owner, 1, axis)) & hit & np.roll(hit, 1, axis)
        change |= step
    out[change] = (out[change] * 0.45).astype(np.uint8)
    # The outline in grey: the silhouette reads against the white even where the weights are pale.
    edge = hit & ~(np.roll(hit, 1, 0) & np.roll(hit, -1, 0) & np.roll(hit, 1, 1) & np.roll(hit, -1, 1))
    out[edge] = (70, 70, 70)
    return out


def _draw_skeleton(view, rig, joints, labels: bool) -> None:
    draw = ImageDraw.Draw(view.image)
    axes = list(view.axes)
    px = view.px(joints[:, axes])
    side = np.where(joints[:, 0] > _MID, "left", np.where(joints[:, 0] < -_MID, "right", "middle"))
    bones = [(p, j) for j, p in enumerate(rig.skeleton.parents) if p >= 0]
    # The far side first in the side view (seen from the right, the left limbs lie behind).
    order = sorted(bones, key=lambda b: side[b[1]] != "left")
    for p, j in order:
        segment = [tuple(px[p]), tuple(px[j])]
        draw.line(segment, fill=(255, 255, 255), width=9)
        draw.line(segment, fill=_SIDE_COLOUR[side[j]], width=5)
    for j in range(len(joints)):
        x, y = px[j]
        draw.ellipse([x - 5, y - 5, x + 5, y + 5], fill=(255, 255, 255), outline=_SIDE_COLOUR[side[j]], width=3)
    if rig.confidence is None:
        return
    font = _font(18)
    values = np.asarray(rig.confidence)
    low = np.flatnonzero(values < LOW_CONFIDENCE)
    named = set(low[np.argsort(values[low], kind="stable")][:_NAMED].tolist())
    for j in low:
        x, y = px[j]
        draw.ellipse([x - 17, y - 17, x + 17, y + 17], outline=(255, 255, 255), width=9)
        draw.ellipse([x - 16, y - 16, x + 16, y + 16], outline=_LOW, width=5)
        if labels and j in named:
            text = f"{rig.skeleton.names[j]} {rig.confidence[j]:.2f}"
            tx = x + 20 if x < _SIZE / 2 else x - 20 - draw.textlength(text, font=font)
            draw.text((tx, y - 10), text, fill=_LOW, font=font, stroke_width=3, stroke_fill=(255, 255, 255))


def _crop(image, view, lo, hi):
    """The panel narrowed to what it shows (a side view is a third as wide as it is tall, a T-pose
    twice as wide as it is tall); both views share their vertical extent, so they stay aligned."""
    (left, bottom), (right, top) = view.px(np.array([lo, hi]))
    x0 = int(max(0, np.floor(left) - _MARGIN - 40))
    x1 = int(min(image.width, np.ceil(right) + _MARGIN + 40))
    y0 = int(max(0, np.floor(top) - _MARGIN))
    return image.crop((x0, y0, x1, image.height))


def _summary(rig) -> str:
    parts = [f"{len(rig.skeleton.names)} joints"]
    if rig.confidence is not None and len(rig.confidence):
        j = int(np.argmin(rig.confidence))
        low = int((np.asarray(rig.confidence) < LOW_CONFIDENCE).sum())
        sure = overall(rig.confidence)
        verdict = "REVIEW" if sure < REVIEW_BELOW else "ok"
        parts.append(f"confidence {sure:.2f} ({verdict} below {REVIEW_BELOW:g})")
        parts.append(f"weakest {rig.skeleton.names[j]} {rig.confidence[j]:.2f}, {low} below {LOW_CONFIDENCE:g}")
    if rig.weights is not None:
        unweighted = int((np.asarray(rig.weights.weights).sum(axis=1) <= 0).sum())
        parts.append(f"{unweighted} unweighted vertices" if unweighted else "every vertex weighted")
    if rig.warnings:
        parts.append(f"{len(rig.warnings)} warning{'s' * (len(rig.warnings) > 1)}: {rig.warnings[0]}")
    return " | ".join(parts)


def _framed(body, title, lines):
    big, small = _font(30), _font(17)
    header = 50 + 24 * len(lines)
    footer = 30
    out = Image.new("RGB", (max(body.width, 960), body.height + header + footer), _BG)
    out.paste(body, (0, header))
    draw = ImageDraw.Draw(out)
    draw.text((_MARGIN, 8), title or "usd-autorig", fill=(0, 0, 0), font=big)
    for k, line in enumerate(lines):
        draw.text((_MARGIN, 48 + 24 * k), _fit(draw, line, small, out.width - 2 * _MARGIN), fill=(40, 40, 40), font=small)
    legend = (f"front, right side | colour: weights by joint | left red, right blue | "
              f"magenta: no weight | ring: confidence < {LOW_CONFIDENCE:g}")
    draw.text((_MARGIN, out.height - footer + 5), _fit(draw, legend, small, out.width - 2 * _MARGIN),
              fill=(90, 90, 90), font=small)
    return out


def _fit(draw, text, font, width):
    while len(text) > 4 and draw.textlength(text, font=font) > width:
        text = text[: int(len(text) * 0.9)].rstrip() + "..."
    return text


def _font(size):
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow without FreeType: the bitmap font, small but legible
        return ImageFont.load_default()
