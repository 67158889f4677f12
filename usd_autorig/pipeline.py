"""The stages in order: stage -> world mesh -> the ground it stands on set aside -> frame -> silhouette
-> body map -> slices and joints -> skin weights (-> USD layer, in ``rig_file``)."""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field

import numpy as np
from pxr import Sdf, Usd

from . import frame, read, skeleton
from .beside import Beside
from .errors import AutoRigError, InputError, NotHumanoidError, RigFailure, UsageError


@dataclass(frozen=True)
class RigOptions:
    time: float | None = None  # time code to read the meshes at (default time when None)
    up: str | None = None  # override the stage's upAxis: "+Z", "Y", "0,0,1"
    forward: str | None = None  # override the detected facing
    prim: str | None = None  # rig only the meshes under this prim
    debug_dir: str | None = None  # write what each stage saw as PNG images
    weights: bool = True  # compute skin weights (the joints alone are enough for scoring)
    max_influences: int = 4  # joints per vertex in the written weights
    profile: str = "mixamo"  # joint naming profile: mixamo, vrm, ue5, or a JSON file's path
    min_confidence: float | None = None  # refuse a rig whose weakest joint is less sure than this
    skin_only: bool = False  # bind to the Skeleton already on the stage instead of placing joints


class _Clock:
    """Seconds spent in each named stage (a stage entered twice adds up)."""

    def __init__(self):
        self.seconds: dict[str, float] = {}

    @contextlib.contextmanager
    def __call__(self, stage: str):
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[stage] = self.seconds.get(stage, 0.0) + time.perf_counter() - start


@dataclass(frozen=True)
class Rig:
    character: read.CharacterMesh
    frame: frame.Frame
    skeleton: skeleton.Skeleton  # world-space joints
    weights: object | None  # weights.SkinWeights over character.vertices
    diagnostics: dict = field(default_factory=dict)
    confidence: np.ndarray | None = None  # (J,) per joint in [0, 1], in skeleton order
    checks: tuple = ()  # the skeleton checks' results, each passed or not, with its measure
    warnings: tuple[str, ...] = ()  # what a supervisor should know about this rig
    timings: dict = field(default_factory=dict)  # seconds per stage


# A character's height in metres must lie in this range; outside it the file's units are wrong.
MIN_HEIGHT_M = 1e-3
MAX_HEIGHT_M = 1e4
# Widest sideways (or front to back) spread of a standing humanoid, in heights: a T-pose spans
# about 1, a character holding a long spear out 2.
MAX_SPREAD = 4.0
# Up to this many triangles the weights' proxy is made in a thread beside the joints.
BESIDE_MAX_TRIANGLES = 500_000


def rig(stage: Usd.Stage, options: RigOptions | None = None) -> Rig:
    """Rig the humanoid on ``stage``: read, normalise, raycast, place joints, weight.

    A stage holding several characters standing apart is refused here (use :func:`rig_all`, or
    ``options.prim`` to pick one).
    """
    rigs = rig_all(stage, options)
    if len(rigs) > 1:
        roots = ", ".join(r.character.root_path for r in rigs)
        raise InputError(f"{rigs[0].character.source}: the stage holds {len(rigs)} characters ({roots}); "
                         "rig one with --prim PATH")
    return rigs[0]


def rig_all(stage: Usd.Stage, options: RigOptions | None = None) -> list[Rig]:
    """Rig every character on ``stage`` (characters standing apart are rigged one by one)."""
    options = options or RigOptions()
    start = time.perf_counter()
    mesh = read.read_character(stage, root=options.prim, time=options.time)
    given = None
    if options.skin_only:  # every mesh binds to the one Skeleton a rigger made
        from .given import find_skeleton

        given = find_skeleton(stage, options.prim, mesh.source, options.time)
        characters = [mesh]
    else:
        characters = read.split_characters(mesh)
    seconds = time.perf_counter() - start
    rigs = [_guarded(character, options, given) for character in characters]
    for r in rigs:
        r.timings["read"] = seconds
    return rigs


def _guarded(character: read.CharacterMesh, options: RigOptions, given=None) -> Rig:
    where = character.source if character.root_path in ("/", "") else f"{character.source}: {character.root_path}"
    try:
        return _rig_character(character, options, where, given)
    except AutoRigError:
        raise
    except Exception as exc:  # a bug of ours, not a bad input: say so in one line
        raise RigFailure(f"{where}: rigging failed on an input that looked riggable (internal error: {type(exc).__name__}: {exc})") from exc


def _rig_character(character: read.CharacterMesh, options: RigOptions, where: str, given=None) -> Rig:
    # Imported here, not above: they bring scipy.ndimage, scikit-image and Embree (about a second),
    # and a missing or broken input must be answered before any of that.
    from . import bodymap, confidence, proxy, silhouette
    from .raycast import RayScene

    up = frame.parse_axis(options.up, "up")
    fwd = frame.parse_axis(options.forward, "forward")
    if up is None and character.up_axis.upper() not in ("Y", "Z"):
        raise InputError(f"{where}: the stage's upAxis is {character.up_axis!r}, and USD allows only Y or Z: "
                         "pass --up to say which way is up")
    mpu = character.meters_per_unit
    if not (np.isfinite(mpu) and mpu > 0):
        raise InputError(f"{where}: the stage's metersPerUnit is {mpu:g}, not a positive number of metres")
    clock = _Clock()
    from . import ground

    with clock("ground"):
        up_vector = frame.AXES[character.up_axis.upper()] if up is None else up
        character, ground_points, standing_on = ground.without_ground(character, up_vector)
    shaping = character.faces[character.shaping_faces]
    # The frame and the scene see only the shaping geometry: hidden and proxy parts may lie anywhere.
    in_shaping = np.zeros(len(character.vertices), dtype=bool)
    in_shaping[shaping.ravel()] = True
    used = np.flatnonzero(in_shaping)
    remap = np.full(len(in_shaping), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    with clock("clustering"):
        # Past a scan's density the surface is clustered to a bounded size (proxy.SCENE_TRIANGLES)
        # for what costs more than linear time and only needs the shape roughly: the frame's
        # facing cues, which weld and label parts, and the start of the weights' proxy.
        work = proxy.cluster(character.vertices[used], remap[shaping], proxy.SCENE_TRIANGLES)
    clustered = len(shaping) > proxy.SCENE_TRIANGLES
    with clock("frame"):
        # Measured on the surface itself, the facing cues read on the clustering (see detect_frame).
        fr = frame.detect_frame(work.points, work.faces, character.up_axis, up=up, forward=fwd, where=where,
                                surface=(character.vertices[used], remap[shaping]) if clustered else None)
    metres = fr.height * character.meters_per_unit
    if not MIN_HEIGHT_M <= metres <= MAX_HEIGHT_M:
        raise InputError(f"{where}: the character is {metres:.3g} m tall (metersPerUnit {character.meters_per_unit:g}); "
                         "outside 1 mm .. 10 km the file's units must be wrong")
    local = fr.to_local(character.vertices)
    shape_local = local[used]
    lo, hi = shape_local.min(axis=0), shape_local.max(axis=0)
    if max(hi[0] - lo[0], hi[2] - lo[2]) > MAX_SPREAD:
        raise NotHumanoidError(f"{where}: not a humanoid: the meshes spread {max(hi[0] - lo[0], hi[2] - lo[2]):.3g} "
                               f"times the height sideways (a standing character spreads at most {MAX_SPREAD:g})")
    ahead = whole = None
    if options.weights and given is None and len(character.faces) > proxy.PROXY_TRIANGLES:
        if clustered and len(used) == len(local) and bool(character.shaping_faces.all()):
            # Every face shapes: the clustering is one of the whole mesh, and the proxy starts there.
            whole = proxy.Reduced(fr.to_local(work.points), work.faces, work.vertex_map)
        if len(character.faces) <= BESIDE_MAX_TRIANGLES:
            # The weights' proxy made in a thread beside the joints (299k: 2.2 -> 1.9 s at load
            # 2.7).  Not for millions of triangles: there its passes over every point fought the
            # main line for the GIL (1.05M: 7-11 % slower at load 3, 2.92M: 7 %); it is made in
            # the weights' stage.
            ahead = Beside(proxy.prepare, local, character.faces, character.shaping_faces, True, whole)
    with clock("ray scene"):
        # One scene of the shaping surface as it is, for every cast: the joints placed on a
        # clustered one moved (the crotch by half a pixel, the hips by 0.5 % of the height).
        scene = RayScene(shape_local, remap[shaping])
    if given is not None:
        return _skin_given(character, fr, local, scene, given, options, clock, ground_points)
    from . import checks

    # Once per character, beside the silhouette and the joints: every reading's checks and the
    # confidence read the same parts' volumes.
    with clock("checks"):
        # The clustering's shells make it one linear pass: at once, where a thread would wait for
        # the GIL that Embree's commit and casts hold.
        orientation = (Beside.inline(proxy.part_orientation, scene, work.shell) if clustered
                       else Beside(checks.face_orientation, scene))
    with clock("silhouette and body map"):
        sil = silhouette.frontal_silhouette(scene, lo, hi)
    attempt: dict = {}  # the reading being tried, for the debug images
    try:
        cut, bmap, placement, verdict, tried = _first_passing_reading(scene, sil, where, clock, attempt, orientation)
    except NotHumanoidError as exc:
        if "placement" in attempt:
            # What would have been written, for a benchmark to tell a refused wrong rig from a
            # false alarm; never written anywhere.
            exc.refused_skeleton = skeleton.build(fr.to_world(attempt["placement"].positions), fr.forward, fr.up)
        raise
    finally:
        if options.debug_dir:
            from . import preview

            # Also on failure: the pictures of the stages that ran (the first reading's, where
            # several failed) show why it failed.
            preview.debug_images(options.debug_dir, sil, attempt.get("cut", sil), attempt.get("bmap"),
                                 attempt.get("placement"), local, shaping)
    with clock("confidence"):
        sure = confidence.joint_confidence(placement.positions, scene, bmap, placement, verdict, tried, orientation.result())
    if options.min_confidence is not None:
        name, value = sure.weakest()
        if value < options.min_confidence:
            raise InputError(f"{where}: refused by --min-confidence {options.min_confidence:g}: the weakest joint, "
                             f"{name}, has confidence {value:.2f}")
    world = fr.to_world(placement.positions)
    skel = skeleton.build(world, fr.forward, fr.up)
    skin = None
    if options.weights:
        with clock("weights"):
            prepared = ahead.result() if ahead is not None else None
            skin = proxy.compute_weights(local, character.faces, placement.positions, skel.parents, skel.names,
                                         scene=scene, shaping=character.shaping_faces,
                                         max_influences=options.max_influences, prepared=prepared, clustered=whole)
        if ahead is not None:
            clock.seconds["weights' proxy, beside the joints"] = ahead.seconds
    if not clustered:
        clock.seconds["orientation, beside the joints"] = orientation.seconds
    if skin is not None and ground_points is not None:
        skin = ground.follow_root(skin, ground_points)
    from . import facing

    doubt = facing.doubt(fr.forward_source)
    warnings = tuple(w for w in (standing_on, doubt) if w) + tuple(sure.warnings)
    diagnostics = {
        "frame": fr.describe(),
        "height": fr.height,
        "crotch_height": float(bmap.crotch[1]),
        "armpit_height": {s: float(bmap.armpit[s][1]) for s in bodymap.SIDES},
        "chains": {k: f"{len(c.points)} slices, stopped: {c.stop_reason}" for k, c in placement.chains.items()},
        "body_map": list(bmap.notes) + list(placement.notes),
        "readings tried": tried,
        "checks": [c.describe() for c in verdict],
        "confidence": "weakest joint {} {:.2f}, median {:.2f}".format(*sure.weakest(), float(np.median(sure.values))),
        "warnings": list(warnings),
    }
    return Rig(character=character, frame=fr, skeleton=skel, weights=skin, diagnostics=diagnostics,
               confidence=sure.values, checks=verdict, warnings=warnings, timings=clock.seconds)


# Readings of the body map tried at most before the character is refused (each costs a skeleton).
MAX_READINGS = 6


def _first_passing_reading(scene, sil, where, clock, attempt, orientation):
    """The first reading of the body map whose skeleton passes every check.

    Returns ``(cut, body_map, placement, checks, readings_tried)``.  A reading the joints cannot
    follow, or whose skeleton fails a check, gives way to the next; when none passes the character
    is refused naming what the first reading lacked (the most likely reading's reason is the one a
    user can act on).  ``attempt`` is filled with the first reading's stages as they are made.
    """
    from . import bodymap, checks, joints

    first_error = None
    tried = 0
    stream = bodymap.readings(sil, where)
    while tried < MAX_READINGS:
        try:
            with clock("silhouette and body map"):
                cut, bmap = next(stream)
        except StopIteration:
            break
        except AutoRigError as exc:
            if first_error is None:
                first_error = type(exc)(f"{where}: not a humanoid: {exc}")
            break
        tried += 1
        if tried == 1:
            attempt.update(cut=cut, bmap=bmap)
        try:
            with clock("slices and joints"):
                placement = joints.place_joints(scene, cut, bmap)
            if tried == 1:
                attempt["placement"] = placement
        except AutoRigError as exc:
            first_error = first_error or type(exc)(f"{where}: {exc}")
            continue
        with clock("checks"):
            verdict = checks.check_skeleton(placement.positions, scene, cut, bmap, joints.arm_region, orientation.result())
        bad = checks.failed(verdict)
        if not bad:
            attempt.update(cut=cut, bmap=bmap, placement=placement)
            return cut, bmap, placement, verdict, tried
        if first_error is None:
            first_error = bad
    if isinstance(first_error, list):
        readings = f"; {tried} readings of the body tried" if tried > 1 else ""
        raise NotHumanoidError(f"{where}: not a humanoid: {checks.refusal(first_error)}{readings}")
    raise first_error or RigFailure(f"{where}: the body map offered no reading (internal error)")


def _skin_given(character, fr, local, scene, given, options: RigOptions, clock, ground_points=None) -> Rig:
    """--skin-only: weights for the Skeleton on the stage (given.GivenSkeleton), kept as it is."""
    from . import proxy

    skel = given.skeleton
    skin = None
    if options.weights:
        with clock("weights"):
            skin = proxy.compute_weights(local, character.faces, fr.to_local(skel.positions), skel.parents,
                                         skel.names, scene=scene, shaping=character.shaping_faces,
                                         max_influences=options.max_influences, bones="rigger")
        if ground_points is not None:
            from . import ground

            root = int(np.flatnonzero(np.asarray(skel.parents) < 0)[0])
            skin = ground.follow_root(skin, ground_points, root=root)
    return Rig(character=character, frame=fr, skeleton=skel, weights=skin,
               diagnostics={"frame": fr.describe(), "height": fr.height, "skeleton": given.path},
               timings=clock.seconds)


def rig_file(input_path: str, output_path: str, options: RigOptions | None = None, *,
             flatten: bool = False, replace: bool = False):
    """Rig the character in ``input_path`` and write the rig to ``output_path``.

    Every character on the stage (or under ``options.prim``) is rigged under its own SkelRoot.
    Returns ``(rigs, write_reports)``, one of each per character.  The output path is checked before any work is done, and the
    file appears only once it is whole.
    """
    from . import naming, write
    from pxr import UsdSkel

    options = options or RigOptions()
    write.check_output_path(input_path, output_path, flatten)
    profile = naming.load(options.profile)
    start = time.perf_counter()
    stage = read.open_stage(input_path)
    opened = time.perf_counter() - start
    if options.prim is not None and not Sdf.Path.IsValidPathString(options.prim):
        raise UsageError(f"{input_path}: --prim {options.prim!r} is not a valid prim path")
    root = stage.GetPrimAtPath(options.prim) if options.prim else stage.GetPseudoRoot()
    if root and not replace and not options.skin_only:
        for prim in Usd.PrimRange(root, Usd.TraverseInstanceProxies()):
            if prim.IsA(UsdSkel.Skeleton):
                raise InputError(
                    f"{input_path}: already rigged: {prim.GetPath()} is a UsdSkel Skeleton; "
                    "use --replace to rig it anew"
                )
    results = rig_all(stage, options)
    for r in results:
        r.timings["read"] += opened
    start = time.perf_counter()
    if options.skin_only:
        from .bindings import write_bindings

        given = results[0].diagnostics["skeleton"]
        reports = [write_bindings(stage, input_path, output_path, results[0].character, given, results[0].weights,
                                  flatten=flatten, time=options.time)]
        results[0].timings["write"] = time.perf_counter() - start
        return results, reports
    reports = write.write_rigs(stage, input_path, output_path,
                               [(r.character, r.skeleton, r.weights, _record(r)) for r in results],
                               flatten=flatten, replace=replace, time=options.time, profile=profile)
    for r in results:
        r.timings["write"] = time.perf_counter() - start
    return results, reports


def _record(r: Rig):
    """What the SkelRoot's AutoRigAPI records about ``r`` (the writer adds the tool and the input)."""
    from .write import RigRecord

    confidence = None if r.confidence is None else float(np.min(r.confidence))  # the weakest joint's
    return RigRecord(up=r.frame.up, up_source=r.frame.up_source, forward=r.frame.forward,
                     forward_source=r.frame.forward_source, joint_confidence=r.confidence,
                     confidence=confidence, warnings=tuple(r.warnings))
