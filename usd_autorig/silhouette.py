"""The frontal raycast grid: the character's silhouette (Lopez & Poirel 2013, sec. 2, fig. 1a).

A regular grid of parallel rays is cast along -forward from in front of the character and along
+forward from behind it, in the normalised frame (x left, y up, z forward, height 1).  The hits
give a binary silhouette on a regular lattice -- the paper's "2D point cloud with a regular spacing"
-- and, per pixel, the front and back depth of the body, whose middle places the entry points of the
3D stage at the right depth.  Where the silhouette merges two parts lying one over the other (an
arm hanging against the torso), the depth does not run on smoothly across their edge:
``depth_seams`` marks those seams, for the body map to part the arm from the body.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .raycast import RayScene

# Rows over the character's height.  At 256 a forearm of 3 % of height is 7-8 pixels wide, enough to
# find its edges; the grid's whole cost is two batched casts of ~100k rays.
DEFAULT_ROWS = 256
# A surface thinner than this (fraction of height) seen along the rays is a sheet -- a cape, a
# single-sided skirt panel, a hair card -- not a body part.  The shared characters' capes measure
# under 0.1 %, their thinnest limbs (a skeleton's bones) over 1 %.
SHEET_THICKNESS = 0.006
# A change of depth between neighbouring pixels steeper than this (pixel spacings per pixel, ~72
# degrees from the view plane) happens on a smooth surface only at its grazing rim; inside the
# silhouette it is an edge between two parts (``depth_seams``).  At 256 rows it is 1.2 % of height,
# ~2 cm on an adult: more than a layer of cloth.
SEAM_STEP = 3.0
# An enclosed gap is opened through a contact at most this thick (fraction of height): feet that touch
# measure 0.02 to 0.05, a robot's hand resting along its thigh 0.15.
_MAX_CONTACT = 0.2
# Blobs of the silhouette closer than this many pixels (~2 % of height) belong to one body.
_JOIN_PIXELS = 6


@dataclass(frozen=True)
class Silhouette:
    mask: np.ndarray  # (H, W) bool, row 0 at the bottom (y = y0)
    front: np.ndarray  # (H, W) z of the first hit from the front (nan where empty)
    back: np.ndarray  # (H, W) z of the first hit from behind (nan where empty)
    shell: np.ndarray  # (H, W, 2) z where the ray enters and leaves the first solid shell from the front
    x0: float  # x of column 0
    y0: float  # y of row 0
    spacing: float

    @property
    def shape(self):
        return self.mask.shape

    def xy(self, rows, cols) -> np.ndarray:
        """Normalised-frame x, y of pixel centres."""
        return np.stack([self.x0 + np.asarray(cols) * self.spacing, self.y0 + np.asarray(rows) * self.spacing], axis=-1)

    def col(self, x) -> np.ndarray:
        return np.rint((np.asarray(x) - self.x0) / self.spacing).astype(int)

    def row(self, y) -> np.ndarray:
        return np.rint((np.asarray(y) - self.y0) / self.spacing).astype(int)

    def mid_depth(self, x: float, y: float) -> float:
        """Middle of the body's depth at (x, y): nearest filled pixel's (front + back) / 2."""
        r, c = int(np.clip(self.row(y), 0, self.shape[0] - 1)), int(np.clip(self.col(x), 0, self.shape[1] - 1))
        if not self.mask[r, c]:
            rr, cc = np.nonzero(self.mask)
            k = np.argmin((rr - r) ** 2 + (cc - c) ** 2)
            r, c = rr[k], cc[k]
        return float(self.shell[r, c].mean())


def frontal_silhouette(scene: RayScene, bounds_min: np.ndarray, bounds_max: np.ndarray, rows: int = DEFAULT_ROWS) -> Silhouette:
    """Cast the frontal grid over the normalised bounds and keep the body's largest 8-connected blob."""
    spacing = (bounds_max[1] - bounds_min[1]) / rows
    pad = 2 * spacing
    x0, y0 = bounds_min[0] - pad, bounds_min[1] - pad
    width = int(np.ceil((bounds_max[0] - bounds_min[0] + 2 * pad) / spacing)) + 1
    height = int(np.ceil((bounds_max[1] - bounds_min[1] + 2 * pad) / spacing)) + 1
    rr, cc = np.mgrid[0:height, 0:width]
    x = x0 + cc.ravel() * spacing
    y = y0 + rr.ravel() * spacing
    z_front = bounds_max[2] + 1.0
    z_back = bounds_min[2] - 1.0
    n = len(x)
    origins = np.concatenate([
        np.stack([x, y, np.full(n, z_front)], axis=1),
        np.stack([x, y, np.full(n, z_back)], axis=1),
    ])
    directions = np.concatenate([np.tile([0.0, 0.0, -1.0], (n, 1)), np.tile([0.0, 0.0, 1.0], (n, 1))])
    hits = scene.first_hits(origins, directions)
    front_t, back_t = hits.distance[:n], hits.distance[n:]
    front = np.where(np.isfinite(front_t), z_front - front_t, np.nan).reshape(height, width)
    back = np.where(np.isfinite(back_t), z_back + back_t, np.nan).reshape(height, width)
    shell, solid = _first_shell(scene, x, y, front.ravel(), back.ravel())
    shell, solid = shell.reshape(height, width, 2), solid.reshape(height, width)
    mask = np.isfinite(front)
    # Sheets hanging behind the body (capes) fill the gaps between legs and arms in a plain
    # silhouette.  Only sheet regions at least 5 pixels across are dropped: the grazing rim of
    # every round limb is thin too, one or two pixels wide, and stays.
    thin = mask & ~solid
    sheets = ndimage.binary_opening(thin, structure=np.ones((5, 5)))
    # A thin patch walled in by solid body all round is no cape: it is where rays went in through
    # a hole in an open surface (a scan's missing faces) and met only the far wall from inside.
    labels, count = ndimage.label(sheets)
    if count:
        reached = np.unique(labels[ndimage.binary_dilation(~mask, iterations=2) & sheets])
        sheets &= np.isin(labels, reached[reached > 0])
    mask &= ~sheets
    # The body is the largest blob together with every blob within a few pixels of it: parts built
    # separately (a skeleton's bones, a robot's plates) leave small gaps in the silhouette; a prop
    # floating farther away is dropped.
    near = ndimage.binary_dilation(mask, iterations=_JOIN_PIXELS)
    labels, count = ndimage.label(near, structure=np.ones((3, 3)))
    if count > 1:
        sizes = ndimage.sum(mask, labels, index=np.arange(1, count + 1))
        mask &= labels == (1 + int(np.argmax(sizes)))
    mask = bridge_blobs(mask)
    mask = open_enclosed_gaps(mask)
    return Silhouette(mask=mask, front=front, back=back, shell=shell, x0=float(x0), y0=float(y0), spacing=float(spacing))


def _first_shell(scene: RayScene, x, y, front_z, back_z):
    """Where each frontal ray enters and leaves the first shell thicker than a sheet, and whether
    it meets any such shell at all.

    The body's middle depth is the middle of that shell, not of front and back hits: a cape or a
    backpack behind the body would drag it out of the body.  Sheets in front (a robe's panel, a
    skirt) are stepped through.  A shell with no back face (an open scan) ends at the back hit from
    behind, solid if that lies deeper than a sheet.  A ray that meets only sheets (between the legs
    under a skirt, beside the body under a cape) is not solid.
    """
    n = len(x)
    enter = front_z.copy()
    leave = np.full(n, np.nan)
    solid = np.zeros(n, dtype=bool)
    live = np.flatnonzero(np.isfinite(front_z))
    eps = 1e-5
    down = np.array([0.0, 0.0, -1.0])
    for _ in range(4):  # the first shell, behind up to three sheets
        if len(live) == 0:
            break
        hits = scene.first_hits(np.stack([x[live], y[live], enter[live] - eps], axis=1), np.tile(down, (len(live), 1)))
        open_shell = ~hits.hit
        idx = live[open_shell]
        fallback = back_z[idx]
        deep = np.isfinite(fallback) & (enter[idx] - fallback >= SHEET_THICKNESS)
        leave[idx] = np.where(deep, fallback, enter[idx])
        # Nothing behind, and seen from behind the same surface: a lone sheet.
        solid[idx] = deep
        live, dist = live[~open_shell], hits.distance[~open_shell]
        leave[live] = enter[live] - eps - dist
        thick = enter[live] - leave[live] >= SHEET_THICKNESS
        solid[live[thick]] = True
        live = live[~thick]
        if len(live) == 0:
            break
        # A sheet: step past it to the next surface behind, if any.
        nxt = scene.first_hits(np.stack([x[live], y[live], leave[live] - eps], axis=1), np.tile(down, (len(live), 1)))
        ok = nxt.hit
        enter[live[ok]] = leave[live[ok]] - eps - nxt.distance[ok]
        live = live[ok]
    return np.stack([enter, leave], axis=1), solid


def bridge_blobs(mask: np.ndarray) -> np.ndarray:
    """Join every blob to the largest one by a 3-pixel bridge across the narrowest gap.

    The outline is walked as one closed path, so an arm whose pieces float a few pixels apart
    must be one shape with the torso; the bridge adds as little as possible to the silhouette.
    """
    mask = mask.copy()
    for _ in range(64):  # one bridge per separate blob; characters have a handful
        labels, count = ndimage.label(mask, structure=np.ones((3, 3)))
        if count <= 1:
            return mask
        sizes = ndimage.sum(mask, labels, index=np.arange(1, count + 1))
        main = labels == (1 + int(np.argmax(sizes)))
        dist, (ri, ci) = ndimage.distance_transform_edt(~main, return_indices=True)
        others = mask & ~main
        rr, cc = np.nonzero(others)
        k = int(np.argmin(dist[rr, cc]))
        r0, c0, r1, c1 = rr[k], cc[k], ri[rr[k], cc[k]], ci[rr[k], cc[k]]
        n = int(max(abs(r1 - r0), abs(c1 - c0))) + 1
        lr = np.rint(np.linspace(r0, r1, n)).astype(int)
        lc = np.rint(np.linspace(c0, c1, n)).astype(int)
        line = np.zeros_like(mask)
        line[lr, lc] = True
        mask |= ndimage.binary_dilation(line, iterations=1)
    return mask


def open_enclosed_gaps(mask: np.ndarray, min_pixels: int = 30) -> np.ndarray:
    """Turn an enclosed gap (legs touching at the feet, a hand resting on the hip) into an open one.

    The outline walk only sees gaps that reach the outside.  A hole in the silhouette is cut open
    downward from its lowest pixel, through the contact, to the first empty pixel below.  A hole
    with more than a contact's thickness (``_MAX_CONTACT``) of body under it is no gap between two
    parts but a hole right through one (a scan that lost its surface all round the neck): cut, it
    would split the torso down to the crotch; it is filled.
    """
    holes = ndimage.binary_fill_holes(mask) & ~mask
    labels, count = ndimage.label(holes)
    mask = mask.copy()
    rows = np.flatnonzero(mask.any(axis=1))
    thickest = _MAX_CONTACT * (rows[-1] - rows[0] + 1) if len(rows) else 0
    for label in range(1, count + 1):  # the few holes of one silhouette
        rr, cc = np.nonzero(labels == label)
        if len(rr) < min_pixels:
            continue
        r = rr.min()
        c = int(np.rint(np.median(cc[rr == r])))
        below = mask[:r, c][::-1]
        depth = int(np.argmin(below)) if not below.all() else len(below)
        if depth > thickest:
            mask[rr, cc] = True
            continue
        mask[r - depth : r, max(c - 1, 0) : c + 1] = False
    return mask


def depth_seams(sil: Silhouette, step: float | None = None, face: int = 0) -> np.ndarray:
    """Pixels on a seam that runs up and down the silhouette between two parts of the body.

    Where an arm hangs in front of, behind or against the torso, the frontal silhouette shows one
    shape, but the depth of the first solid shell does not run on smoothly across the arm's edge:
    it *steps* (one part in front of the other: the farther pixel of the pair is marked) or dips
    into a narrow *valley* (rays slipping between two parts that nearly touch, one or two pixels
    wide: marked where the depth lies deeper than the surface on both sides within two pixels).
    A smooth surface climbs more than ``step`` pixel spacings per pixel only at its grazing rim,
    the outermost pixel of the silhouette, so inside the silhouette such a change is an edge
    between parts.  Only changes across the rows (horizontally, and for valleys diagonally too)
    are kept: a seam beside a hanging limb runs up and down, while the bottom of a chin or a
    belt's edge runs across.  Faces, coats and armour plates make seams too: what they mean is for
    the body map to decide.

    ``face`` 1 reads the first shell's far face instead of its near one: an arm sunk into the
    torso (lowered into a chibi's belly) or lying against its back shows no edge in front, but
    the ray leaves the torso's shell for the arm's (or passes on behind the arm) one step nearer
    or farther there than beside it.
    """
    k = (SEAM_STEP if step is None else step) * sil.spacing
    mask = sil.mask & np.isfinite(sil.shell[..., face])
    low = -1e9  # outside the silhouette: never nearer than a neighbour, never a seam
    z = np.where(mask, sil.shell[..., face], low)
    nb = _shifted(z, 0, 1, low)
    both = mask & _shifted(mask, 0, 1, False)
    seam = both & (nb - z > k)  # this pixel is the farther one of the pair
    seam |= _shifted(both & (z - nb > k), 0, -1, False)  # its right-hand neighbour is
    for dr, dc in ((0, 1), (1, 1), (1, -1)):
        ahead = np.maximum(_shifted(z, dr, dc, low), _shifted(z, 2 * dr, 2 * dc, low))
        behind = np.maximum(_shifted(z, -dr, -dc, low), _shifted(z, -2 * dr, -2 * dc, low))
        seam |= mask & (np.minimum(ahead, behind) - z > k)
    return seam


def _shifted(a: np.ndarray, dr: int, dc: int, fill) -> np.ndarray:
    """b[r, c] = a[r + dr, c + dc], ``fill`` outside."""
    out = np.full_like(a, fill)
    h, w = a.shape
    out[max(-dr, 0) : h - max(dr, 0), max(-dc, 0) : w - max(dc, 0)] = a[max(dr, 0) : h - max(-dr, 0), max(dc, 0) : w - max(-dc, 0)]
    return out


def nearest_run(runs: np.ndarray, position: float) -> tuple[int, int]:
    """The [start, stop) run containing ``position`` (in pixels), else the one nearest to it."""
    inside = (runs[:, 0] <= position) & (runs[:, 1] > position)
    gap = np.minimum(abs(runs[:, 0] - position), abs(runs[:, 1] - 1 - position))
    a, b = runs[int(np.argmin(np.where(inside, 0.0, gap)))]
    return int(a), int(b)


def row_runs(mask_row: np.ndarray) -> np.ndarray:
    """(k, 2) [start, stop) column ranges of the filled runs of one row."""
    padded = np.concatenate([[False], mask_row, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return edges.reshape(-1, 2)
