"""Body map on synthetic silhouettes: arms clear of the body, and arms lying against it that only
the depth of the frontal grid parts from the torso (issue 3)."""

from __future__ import annotations

import numpy as np
import pytest

from usd_autorig import bodymap
from usd_autorig.bodymap import seams
from usd_autorig.errors import NotHumanoidError
from usd_autorig.silhouette import SEAM_STEP, Silhouette, depth_seams

ROWS = 256
SPACING = 1.0 / ROWS


def make_silhouette(boxes, width=1.2):
    """A silhouette of axis-aligned boxes (x0, x1, y0, y1, front z), later boxes over earlier ones;
    every part 0.08 thick."""
    h = ROWS + 5
    w = int(round(width / SPACING)) + 1
    x0, y0 = -0.5 * width, -2 * SPACING
    xs = x0 + np.arange(w) * SPACING
    ys = y0 + np.arange(h) * SPACING
    front = np.full((h, w), np.nan)
    for bx0, bx1, by0, by1, z in boxes:
        inside = (ys[:, None] >= by0) & (ys[:, None] < by1) & (xs[None, :] >= bx0) & (xs[None, :] < bx1)
        front[inside] = z
    mask = np.isfinite(front)
    back = front - 0.08
    shell = np.stack([front, back], axis=-1)
    return Silhouette(mask=mask, front=front, back=back, shell=shell, x0=x0, y0=y0, spacing=SPACING)


def figure(arm_z, arms="hanging"):
    """Legs, a torso, a neck and a head; arms hanging against the torso's sides from the shoulder
    (0.58) down past the torso's bottom (0.30) to the hands (0.20), or out in a T."""
    boxes = [
        (-0.12, -0.02, 0.0, 0.30, 0.05),  # right leg
        (0.02, 0.12, 0.0, 0.30, 0.05),  # left leg
        (-0.15, 0.15, 0.30, 0.60, 0.08),  # torso
        (-0.04, 0.04, 0.60, 0.63, 0.08),  # neck
        (-0.11, 0.11, 0.63, 1.0, 0.10),  # head
    ]
    if arms == "hanging":
        boxes += [(0.15, 0.21, 0.20, 0.58, arm_z), (-0.21, -0.15, 0.20, 0.58, arm_z)]
    else:
        boxes += [(0.15, 0.50, 0.50, 0.58, arm_z), (-0.50, -0.15, 0.50, 0.58, arm_z)]
    return make_silhouette(boxes)


def test_depth_seams_mark_steps_and_valleys_not_smooth_slopes_or_rows():
    w = 120
    z = np.zeros((40, w))
    z[:, 30:50] = 10.0  # a part in front: steps at its left and right edges
    z[:, 70] = -10.0  # rays slipping between two parts: a valley
    z[:, 85:] = (np.arange(w - 85) * 1.0)[None, :]  # a smooth slope of one spacing per pixel
    z[20:, :20] += 10.0  # an edge across the rows (a belt's, a chin's): not a seam up and down
    z *= SPACING
    mask = np.ones_like(z, bool)
    sil = Silhouette(mask=mask, front=z, back=z - 0.1, shell=np.stack([z, z - 0.1], -1), x0=0.0, y0=0.0, spacing=SPACING)
    seams = depth_seams(sil)
    assert seams[:, 29].all() and seams[:, 50].all()  # the farther pixel of each step
    assert not seams[:, 30:50].any()
    assert seams[:, 70].all()
    assert not seams[:, 86:].any()
    assert not seams[:, :19].any()
    assert SEAM_STEP > 1.0  # a 45-degree slope is no seam


def test_clear_arms_are_found_on_the_outline_and_the_silhouette_is_not_cut():
    sil = figure(0.12, arms="T")
    before = sil.mask.copy()
    bmap = bodymap.body_map(sil)
    assert np.array_equal(sil.mask, before)
    assert bmap.notes == ()
    assert bmap.freed == frozenset()  # the joints put the shoulder a radius in from a fold
    for side, sign in (("left", 1), ("right", -1)):
        assert bmap.armpit[side][1] == pytest.approx(0.50, abs=0.02)
        assert sign * bmap.hand[side][0] == pytest.approx(0.50, abs=0.02)


def test_an_arm_against_the_body_is_cut_free_along_its_depth_seam():
    # The arms lie in front of the torso's sides: the silhouette shows no armpit, the depth a seam.
    sil = figure(0.12)
    bmap = bodymap.body_map(sil)
    assert len(bmap.notes) == 2
    assert bmap.freed == {"left", "right"}  # the armpits are the tops of the contacts
    for side, sign in (("left", 1), ("right", -1)):
        armpit, hand = bmap.armpit[side], bmap.hand[side]
        # The armpit is the top of the contact, not the notch under the hand at the torso's bottom.
        assert armpit[1] == pytest.approx(0.58, abs=0.03)
        assert sign * armpit[0] == pytest.approx(0.15, abs=0.02)
        assert hand[1] == pytest.approx(0.20, abs=0.01)
        assert sign * hand[0] > 0.15
    # The cut stays in the silhouette: across the chest, the arm's run is apart from the torso's.
    r = int(sil.row(0.45))
    c_torso, c_arm = int(sil.col(0.0)), int(sil.col(0.18))
    assert sil.mask[r, c_torso] and sil.mask[r, c_arm]
    assert not sil.mask[r, c_torso : c_arm + 1].all()


def test_an_arm_behind_the_body_is_cut_free_too():
    bmap = bodymap.body_map(figure(0.03))
    assert bmap.armpit["left"][1] == pytest.approx(0.58, abs=0.03)


def test_without_a_seam_in_depth_no_arm_is_invented():
    # Arm and torso flush in depth: nothing parts them, and the body map says so.
    with pytest.raises(NotHumanoidError, match="no armpit"):
        bodymap.body_map(figure(0.08))


def test_an_arm_sunk_into_the_torso_is_cut_free_along_the_seam_on_its_far_face():
    # Flush in front (the torso's front shell covers the arms), but the rays leave that shell
    # nearer where an arm is sunk into it: a seam on the first shell's far face only.
    sil = figure(0.08)
    arm = np.abs(sil.xy(*np.nonzero(sil.mask))[:, 0]) >= 0.15
    rows, cols = np.nonzero(sil.mask)
    sil.shell[rows[arm], cols[arm], 1] = sil.shell[rows[arm], cols[arm], 0] - 0.03
    assert not depth_seams(sil)[:, sil.col(0.16)].any()
    bmap = bodymap.body_map(sil)
    assert bmap.freed == {"left", "right"} and bmap.hidden == {"left", "right"}
    assert all("behind the torso's front" in note for note in bmap.notes)
    for side in ("left", "right"):
        assert bmap.armpit[side][1] == pytest.approx(0.58, abs=0.03)
        assert bmap.hand[side][1] == pytest.approx(0.20, abs=0.01)


def test_an_arm_seen_in_front_is_not_taken_as_hidden():
    assert bodymap.body_map(figure(0.12)).hidden == frozenset()


def arms_to_the_floor(belt_z):
    """A chibi with its arms hanging against the body down to the floor: the hands, wider than the
    arms, behind the legs; a belt wider than the torso over the arms' contact with it (``belt_z``
    its front); the contact's top (the armpit) at 0.43."""
    boxes = [
        (-0.22, -0.08, 0.0, 0.26, 0.03),  # right hand, behind the right leg
        (0.08, 0.22, 0.0, 0.26, 0.03),  # left hand
        (-0.10, -0.02, 0.0, 0.30, 0.05),  # right leg
        (0.02, 0.10, 0.0, 0.30, 0.05),  # left leg
        (-0.16, 0.16, 0.30, 0.45, 0.08),  # torso
        (-0.04, 0.04, 0.45, 0.48, 0.08),  # neck
        (-0.14, 0.14, 0.48, 1.0, 0.10),  # head
        (0.16, 0.22, 0.26, 0.43, 0.12),  # left arm, in front of the torso's side
        (-0.22, -0.16, 0.26, 0.43, 0.12),  # right arm
        (-0.24, 0.24, 0.26, 0.31, belt_z),  # the belt, drawn over the arms
    ]
    return make_silhouette(boxes)


def test_an_arm_whose_contact_a_belt_hides_is_cut_free_behind_the_belt():
    # Below the belt the seam is the leg's edge in front of the hand, above it the arm's edge in
    # front of the torso, six hundredths further out than a seam can turn in the belt's height:
    # the seam is bridged behind the belt.
    sil = arms_to_the_floor(belt_z=0.16)
    bmap = bodymap.body_map(sil)
    assert len(bmap.notes) == 2
    assert bmap.freed == {"left", "right"}  # the armpits are the tops of the contacts
    for side, sign in (("left", 1), ("right", -1)):
        assert bmap.armpit[side][1] == pytest.approx(0.43, abs=0.02)
        assert sign * bmap.armpit[side][0] == pytest.approx(0.16, abs=0.02)
        assert bmap.hand[side][1] < 0.02
    # Across the chest the arm is apart from the torso.
    r = int(sil.row(0.38))
    assert not sil.mask[r, int(sil.col(0.0)) : int(sil.col(0.19)) + 1].all()


def test_a_band_flush_with_the_torso_is_not_bridged():
    # The same band at the torso's own depth (a hip, not a belt in front): nothing lies in front
    # of the contact, the seam under it stops there, and no arm is invented.
    with pytest.raises(NotHumanoidError, match="no armpit"):
        bodymap.body_map(arms_to_the_floor(belt_z=0.08))


def test_a_waist_gap_open_on_one_side_is_no_armpit():
    # Chest and pelvis built apart, the gap between them open on the left: the side path runs
    # across the waist and out along the chest's underside, which is no arm of the left side.
    # Arms at 60 degrees below horizontal, drawn as stacked boxes stepping out and down.
    boxes = [
        (-0.12, -0.02, 0.0, 0.45, 0.05),  # right leg
        (0.02, 0.12, 0.0, 0.45, 0.05),  # left leg
        (-0.13, 0.13, 0.45, 0.55, 0.08),  # pelvis
        (-0.15, 0.15, 0.58, 0.80, 0.08),  # chest, above a gap from 0.55 to 0.58
        (-0.13, -0.09, 0.55, 0.58, 0.08),  # what joins them, on the right only
        (-0.04, 0.04, 0.80, 0.84, 0.08),  # neck
        (-0.09, 0.09, 0.84, 1.0, 0.10),  # head
    ]
    for k in range(14):  # the arms: boxes a little lower and further out each
        y1 = 0.80 - 0.025 * k
        for sign in (1, -1):
            x0, x1 = 0.15 + 0.0144 * k, 0.20 + 0.0144 * k
            boxes.append((min(sign * x0, sign * x1), max(sign * x0, sign * x1), y1 - 0.06, y1, 0.08))
    bmap = bodymap.body_map(make_silhouette(boxes))
    for side, sign in (("left", 1), ("right", -1)):
        assert sign * bmap.armpit[side][0] > 0.1
        assert bmap.armpit[side][1] > 0.6
        assert bmap.hand[side][1] < 0.5


def test_a_slit_from_a_touch_on_the_side_opens_to_the_nearest_gap_beside_it():
    # A seam starting one pixel inside the body's side, with the body below it: the slit opens
    # sideways to the outside when asked, and not at all otherwise (a hanging arm's slit opens
    # only downward: sideways from the arm's outer side it would cut across the arm).
    mask = np.zeros((40, 40), bool)
    mask[:, 10:] = True
    rows, cols = np.arange(10, 30), np.full(20, 11)
    opened, closed = mask.copy(), mask.copy()
    seams._cut(opened, (rows, cols), sideways=True)
    seams._cut(closed, (rows, cols), sideways=False)
    assert not opened[10, 10] and not opened[10, 11]  # the wall between slit and outside is cut
    assert closed[10, 10] and not closed[10, 11]
    assert opened[9, 11] and closed[9, 11]  # nothing below the slit's lower end is cut


def test_the_far_end_of_a_gap_between_ribs_is_no_armpit():
    # A skeleton's ribcage: under a T-pose arm the topmost gap between two ribs runs in almost to
    # the spine.  The side path turns out along its top edge too, and the arm lies beyond it; but
    # the rib under the gap reaches far out: the armpit is on the body's side, not in the gap.
    sil = figure(0.12, arms="T")
    for sign in (1, -1):
        x0, x1 = sorted((sign * 0.03, sign * 0.16))
        r0, r1 = int(sil.row(0.47)), int(sil.row(0.49))
        c0, c1 = int(sil.col(x0)), int(sil.col(x1))
        sil.mask[r0:r1, c0 : c1 + 1] = False
    bmap = bodymap.body_map(sil)
    for side, sign in (("left", 1), ("right", -1)):
        assert sign * bmap.armpit[side][0] > 0.12, bmap.armpit[side]
        assert bmap.armpit[side][1] == pytest.approx(0.50, abs=0.03)


def test_an_armpit_over_a_rib_reaching_out_further_is_still_an_armpit():
    # Where every turn out leads from a notch (a skeleton's arm lowered over a ribcage wider
    # than its shoulders), the first is the armpit: no arm is lost for it.
    boxes = [(0.15, 0.25, 0.44, 0.48, 0.08), (-0.25, -0.15, 0.44, 0.48, 0.08)]  # ribs
    sil = make_silhouette(boxes + [(-0.12, -0.02, 0.0, 0.30, 0.05), (0.02, 0.12, 0.0, 0.30, 0.05),
                                   (-0.15, 0.15, 0.30, 0.60, 0.08), (-0.04, 0.04, 0.60, 0.63, 0.08),
                                   (-0.11, 0.11, 0.63, 1.0, 0.10), (0.15, 0.50, 0.50, 0.58, 0.12),
                                   (-0.50, -0.15, 0.50, 0.58, 0.12)])
    bmap = bodymap.body_map(sil)
    for side, sign in (("left", 1), ("right", -1)):
        assert bmap.armpit[side][1] == pytest.approx(0.50, abs=0.03)
        assert sign * bmap.hand[side][0] == pytest.approx(0.50, abs=0.02)


def test_readings_offer_the_next_armpit_after_the_most_likely_one():
    # A hat brim wider than the shoulders: its underside turns out of the side path like an arm.
    sil = make_silhouette(
        [
            (-0.12, -0.02, 0.0, 0.30, 0.05), (0.02, 0.12, 0.0, 0.30, 0.05),  # legs
            (-0.15, 0.15, 0.30, 0.60, 0.08),  # torso
            (0.15, 0.50, 0.50, 0.58, 0.12), (-0.50, -0.15, 0.50, 0.58, 0.12),  # arms in a T
            (-0.04, 0.04, 0.60, 0.63, 0.08), (-0.11, 0.11, 0.63, 0.92, 0.10),  # neck, head
            (-0.45, 0.45, 0.80, 0.83, 0.10),  # the brim
        ]
    )
    before = sil.mask.copy()
    found = list(bodymap.readings(sil))
    assert np.array_equal(sil.mask, before)  # each reading cuts its own copy
    first = found[0][1]
    for side in bodymap.SIDES:
        assert abs(first.armpit[side][1] - 0.50) < 0.02
    assert abs(first.hand["left"][0] - 0.50) < 0.02
    # After it: the brim's underside taken for the arm, on one side, on the other, on both.
    on_brim = [sum(b.armpit[s][1] > 0.78 for s in bodymap.SIDES) for _, b in found]
    assert on_brim[0] == 0 and on_brim[1:4] == [1, 1, 2], [(b.armpit, b.hand) for _, b in found]
    assert len({id(cut.mask) for cut, _ in found}) == len(found)


def test_readings_first_is_the_body_map_and_alternatives_are_only_made_when_asked():
    sil = figure(0.14)
    it = bodymap.readings(sil)
    cut, first = next(it)
    expected = bodymap.body_map(figure(0.14))
    assert np.allclose(first.armpit["left"], expected.armpit["left"])
    assert np.allclose(first.crotch, expected.crotch)
    assert not np.array_equal(cut.mask, sil.mask)  # the seams were cut in the copy only
    rest = list(it)  # alternatives may or may not exist; none is a repeat of the first
    keys = {bodymap._key(b, sil.spacing) for _, b in [(cut, first)] + rest}
    assert len(keys) == 1 + len(rest)


def test_readings_offer_arms_hanging_under_a_brim_the_outline_took_for_arms():
    boxes = [
        (-0.12, -0.02, 0.0, 0.30, 0.05), (0.02, 0.12, 0.0, 0.30, 0.05),  # legs
        (-0.15, 0.15, 0.30, 0.60, 0.08),  # torso
        (-0.04, 0.04, 0.60, 0.63, 0.08), (-0.11, 0.11, 0.63, 0.95, 0.10),  # neck, head
        (0.15, 0.21, 0.20, 0.58, 0.14), (-0.21, -0.15, 0.20, 0.58, 0.14),  # arms against the torso
        (-0.45, 0.45, 0.80, 0.83, 0.10),  # a brim far wider than the shoulders
    ]
    found = list(bodymap.readings(make_silhouette(boxes)))
    hanging = [b for _, b in found if all(abs(b.armpit[s][1] - 0.58) < 0.03 for s in bodymap.SIDES)]
    assert hanging, [b.armpit for _, b in found]
    for b in hanging:
        for side in bodymap.SIDES:
            assert b.hand[side][1] < 0.25  # the hands at the arms' lower ends


@pytest.mark.parametrize("name", ["KenneyMini_male-a", "KayKit_Knight"])
def test_arms_hanging_straight_down_flush_with_the_legs_are_cut_free(shared_assets, name, monkeypatch):
    """Arms lowered 80 degrees (hands at the hips, no notch under the hand): the seam from where it
    meets the outline is opened sideways, so the first reading has both arms, and the rig is near
    the artist's -- or, where the arm chain then placed in it is wrong (KenneyMini_male-a's cuffed
    slab arm folds its wrist back up the arm), refused by the skeleton checks, never written."""
    from benchmarks import accuracy, common, variants
    from usd_autorig import pipeline
    from usd_autorig.errors import NotHumanoidError
    from usd_autorig.read import open_stage

    asset = next(a for a in common.find_assets(shared_assets) if a.name == name)
    variant = variants.cached_variant(asset, 80.0)
    first, readings = [], bodymap.readings

    def keep(sil, where=""):
        for cut, bmap in readings(sil, where):
            first.append(bmap)
            yield cut, bmap

    monkeypatch.setattr(bodymap, "readings", keep)
    try:
        result = pipeline.rig(open_stage(str(variant.usda)), pipeline.RigOptions(weights=False))
    except NotHumanoidError as exc:
        assert name == "KenneyMini_male-a" and "hands at the ends of the arms" in str(exc), str(exc)
        result = None
    assert first and any("cut free" in note for note in first[0].notes), first[0].notes if first else None
    if result is not None:
        score = accuracy.score_character(variant.joints(), accuracy.predicted_roles(result))
        assert not score["missing"] and score["mean"] <= 10.0, score["errors"]


def test_a_seam_carries_a_stylised_arm_on_above_its_outline_armpit(shared_assets, monkeypatch):
    """Quaternius_Goblin with its arms lowered 80 degrees: the outline shows the arms from the elbow
    (armpits at 0.56 of height); the depth seams along them carry them on to the shoulders (0.65-0.7,
    the artist's upper-arm joints at 0.69), and that reading comes first; the outline's armpit is
    the next."""
    from benchmarks import common, variants
    from usd_autorig import pipeline
    from usd_autorig.read import open_stage

    asset = next(a for a in common.find_assets(shared_assets) if a.name == "Quaternius_Goblin")
    seen, readings = {}, bodymap.readings

    def keep(sil, where=""):
        seen["sil"] = sil
        return readings(sil, where)

    monkeypatch.setattr(bodymap, "readings", keep)
    pipeline.rig(open_stage(str(variants.cached_variant(asset, 80.0).usda)), pipeline.RigOptions(weights=False))
    monkeypatch.undo()
    found = [b for _, b in bodymap.readings(seen["sil"])]
    assert all(0.62 < found[0].armpit[s][1] < 0.72 for s in bodymap.SIDES)
    assert found[0].freed == {"left", "right"}
    assert any(all(b.armpit[s][1] < 0.6 for s in bodymap.SIDES) for b in found[1:])


def test_hands_reaching_the_floor_beside_short_legs_are_no_feet_and_a_neck_is_no_armpit():
    """A robot's arms hang against its body from the shoulders to below its soles, flush with the
    legs' outer sides, under a head far wider than the shoulders: the feet are on the legs (the
    walk lands on the sole before it goes on down the hand), and the arms are cut free along their
    seams instead of being read in the head's underside at the neck."""
    boxes = [
        (-0.12, -0.02, 0.03, 0.30, 0.05), (0.02, 0.12, 0.03, 0.30, 0.05),  # short legs
        (-0.12, 0.12, 0.30, 0.50, 0.08),  # torso
        (-0.04, 0.04, 0.50, 0.53, 0.08), (-0.30, 0.30, 0.53, 1.0, 0.10),  # neck, a wide head
        (0.12, 0.20, 0.0, 0.45, 0.14), (-0.20, -0.12, 0.0, 0.45, 0.14),  # arms down to the floor
    ]
    sil = make_silhouette(boxes)
    first = next(bodymap.readings(sil))[1]
    for side, sign in bodymap.SIGN.items():
        assert 0.02 <= sign * first.foot[side][0] <= 0.12, first.foot  # under the leg, not the hand
        assert abs(first.foot[side][1] - 0.03) < 0.01
        assert abs(first.armpit[side][1] - 0.45) < 0.03, first.armpit  # the shoulder, not the neck
        assert first.hand[side][1] < 0.1, first.hand


def _seam_step_by_loops(value, origin, steps, gain):
    """The arm seams' programme row as it was first written, one move at a time (the reference)."""
    from usd_autorig.bodymap.seams import _SEAM_STEP_COST, _SEAM_STEPS

    def shifted(a, d, fill):
        out = np.full_like(a, fill)
        if d >= 0:
            out[d:] = a[: len(a) - d]
        else:
            out[:d] = a[-d:]
        return out

    def allowed(t, j, tp, p):
        """A move from (turned tp, step p) to (turned t, step j): the step changes by at most one,
        a seam never turns back out, and it is turned from its first step toward the middle on."""
        return abs(p - j) <= 1 and tp <= t and not (t and _SEAM_STEPS[j] < 0) \
            and (tp == 1 or (_SEAM_STEPS[j] > 0) == bool(t))

    _, k, w = value.shape
    new, new_origin = np.full((2, k, w), -np.inf), np.full((2, k, w), -1)
    came = np.full((2, k, w), -1, dtype=np.int8)
    states = [(t, j) for t in range(2) for j in range(k)]
    for t, j in states:
        for tp, p in states:  # in order: on a tie the first move met stays
            if not allowed(t, j, tp, p):
                continue
            moved = shifted(value[tp, p], steps[j], -np.inf)
            better = moved > new[t, j]
            new[t, j][better] = moved[better]
            new_origin[t, j][better] = shifted(origin[tp, p], steps[j], -1)[better]
            came[t, j][better] = tp * k + p
        new[t, j] += gain - _SEAM_STEP_COST[j]
    return new, new_origin, came


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_seam_step_takes_every_move_as_the_loops_do(sign):
    from usd_autorig.bodymap.seams import _SEAM_STEPS, _seam_plan, _seam_step

    rng = np.random.default_rng(3)
    k, w = len(_SEAM_STEPS), 37
    steps = (-sign * _SEAM_STEPS).astype(int)
    plan = _seam_plan(k, w, steps)
    for _ in range(20):
        # Few distinct values, so that ties between moves are common; unreached states too.
        value = rng.integers(0, 4, size=(2, k, w)).astype(float)
        value[rng.random(value.shape) < 0.3] = -np.inf
        origin = np.where(np.isfinite(value), rng.integers(0, 5, size=value.shape), -1)
        gain = np.where(rng.random(w) < 0.5, 0.4, -0.6)
        got = _seam_step(value, origin, plan, gain)
        expected = _seam_step_by_loops(value, origin, steps, gain)
        for a, b in zip(got, expected):
            assert np.array_equal(a, b)
