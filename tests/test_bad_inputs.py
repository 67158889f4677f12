"""Every way a run can be refused, as a batch user sees it: the exit code, ONE stderr line under 300
characters naming the file (or the option) at fault, no traceback, and nothing on disk changed --
no new OUT, an old OUT byte-identical, no temp file left, IN and its layers unchanged.

The refusal of each bad input is run as a real subprocess (``python -m usd_autorig.cli``), all cases
in a small process pool so that the file stays fast; the same inputs are also refused in-process
over a pre-existing OUT.  A hypothesis test damages the example at random.
"""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pxr import Usd, UsdGeom, UsdSkel

import fixtures_bad as fb
from usd_autorig import cli
from usd_autorig.pipeline import RigOptions, rig
from usd_autorig.read import open_stage
from usd_autorig.write import rest_pose_error, validate

TIMEOUT = 300
OLD_OUT = b"#usda 1.0\n(\n    doc = \"an OUT from an earlier run: must survive a failed one\"\n)\n"


def snapshot(directory: Path) -> dict[str, str]:
    """{relative path: sha256 or '<dir>'} of everything under ``directory``, hidden files included."""
    out = {}
    for root, dirs, files in os.walk(directory):
        for d in dirs:
            out[os.path.relpath(os.path.join(root, d), directory)] = "<dir>"
        for f in files:
            path = os.path.join(root, f)
            if os.path.islink(path):
                out[os.path.relpath(path, directory)] = "<link>"
            elif not os.path.isfile(path):  # a pipe: reading it would block
                out[os.path.relpath(path, directory)] = "<special>"
            else:
                out[os.path.relpath(path, directory)] = fb.sha256(path)
    return out


def check_refusal(code: int, stdout: str, stderr: str, expected: int, mentions: list[str]):
    """Assert the CLI's side of a refusal: exit code and the one stderr line."""
    assert code == expected, f"exit {code}, expected {expected}; stderr: {stderr.strip()!r}"
    assert "Traceback" not in stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, f"stderr is {len(lines)} lines, not one: {stderr!r}"
    line = lines[0]
    assert len(line) < 300, f"stderr line is {len(line)} characters: {line!r}"
    assert line.startswith("usdautorig: "), line
    if mentions:
        assert any(m in line for m in mentions), f"{line!r} names none of {mentions}"
    assert "rigged" not in stdout


# ----------------------------------------------------------------------------------------------
# Cases


@dataclass
class Spec:
    """One run: arguments, the folder it must leave unchanged, and what the error must name."""

    args: list
    root: Path
    expected: int
    mentions: list[str]
    out: Path | None = None
    old_out: bool = False  # OUT exists before the run (with OLD_OUT bytes)
    before: dict = field(default_factory=dict)


# A production-like folder: messages must stay under 300 characters with real paths, not only
# with short test ones.
ASSET_DIR = Path("in") / "assets" / "characters" / "hero_v012_approved"


def input_spec(name: str, directory: Path, old_out: bool = False, extra=()) -> Spec:
    (directory / ASSET_DIR).mkdir(parents=True)
    (directory / "out").mkdir()
    src = fb.BAD_INPUTS[name](directory / ASSET_DIR)
    out = directory / "out" / "rigged.usda"
    if old_out:
        out.write_bytes(OLD_OUT)
    return Spec([src, out, *extra], directory, 3, [src.name], out, old_out)


def _example_in(directory: Path) -> Path:
    (directory / "in").mkdir(parents=True, exist_ok=True)
    return fb.copy_example(directory / "in", "hero.usda")


def _usage(directory: Path, what: str) -> Spec:
    """The usage (exit 2) cases: bad output paths and bad arguments."""
    src = _example_in(directory)
    d = directory / "in"
    if what == "out_is_in":
        return Spec([src, src], directory, 2, [src.name])
    if what == "out_is_in_other_spelling":
        (d / "sub").mkdir()
        return Spec([src, d / "sub" / ".." / src.name], directory, 2, [src.name])
    if what == "out_is_hardlink_to_in":
        os.link(src, d / "link.usda")
        return Spec([src, d / "link.usda"], directory, 2, ["link.usda", src.name])
    if what == "out_is_symlink_to_in":
        os.symlink(src.name, d / "symlink.usda")
        return Spec([src, d / "symlink.usda"], directory, 2, ["symlink.usda", src.name])
    if what == "out_parent_missing":
        out = d / "no_such_dir" / "rigged.usda"
        return Spec([src, out], directory, 2, ["no_such_dir"], out)
    if what == "out_parent_is_a_file":
        (d / "afile").write_text("not a directory\n")
        out = d / "afile" / "rigged.usda"
        return Spec([src, out], directory, 2, ["afile"], out)
    if what == "out_is_a_directory":
        (d / "rigged.usda").mkdir()
        return Spec([src, d / "rigged.usda"], directory, 2, ["rigged.usda"])
    if what in ("out_ext_obj", "out_ext_txt", "out_no_ext"):
        out = d / {"out_ext_obj": "rigged.obj", "out_ext_txt": "rigged.txt", "out_no_ext": "rigged"}[what]
        out.write_bytes(OLD_OUT)
        return Spec([src, out], directory, 2, [out.name], out, old_out=True)
    if what == "usdz_without_flatten":
        out = d / "rigged.usdz"
        out.write_bytes(OLD_OUT)
        return Spec([src, out], directory, 2, [out.name], out, old_out=True)
    if what == "out_is_a_layer_of_in":
        # IN sublayers hero.usda; writing OUT = hero.usda would change IN.
        top = d / "top.usda"
        top.write_text('#usda 1.0\n(\n    defaultPrim = "CapsuleHero"\n    subLayers = [@./hero.usda@]\n)\n')
        return Spec([top, src], directory, 2, [src.name, top.name])
    if what == "input_missing":
        out = d / "rigged.usda"
        return Spec([d / "no_such_file.usda", out], directory, 2, ["no_such_file.usda"], out)
    if what == "input_is_a_directory":
        (d / "folder.usda").mkdir()
        out = d / "rigged.usda"
        return Spec([d / "folder.usda", out], directory, 2, ["folder.usda"], out)
    out = d / "rigged.usda"
    args = {
        "no_arguments": [],
        "one_argument": [src],
        "unknown_option": [src, out, "--bogus"],
        "time_not_a_number": [src, out, "--time", "soon"],
        "bad_up_axis": [src, out, "--up", "sideways"],
        "forward_parallel_to_up": [src, out, "--forward", "+Y"],
        "prim_not_found": [src, out, "--prim", "/NoSuchPrim"],
        "prim_not_a_path": [src, out, "--prim", "not a path!"],
    }[what]
    mentions = {"unknown_option": ["--bogus"], "time_not_a_number": ["soon"], "bad_up_axis": ["sideways"],
                "forward_parallel_to_up": ["--forward"], "prim_not_found": ["/NoSuchPrim"],
                "prim_not_a_path": ["not a path!"]}.get(what, [])
    return Spec(args, directory, 2, mentions, out)


USAGE_CASES = (
    "out_is_in", "out_is_in_other_spelling", "out_is_hardlink_to_in", "out_is_symlink_to_in",
    "out_parent_missing", "out_parent_is_a_file", "out_is_a_directory", "out_ext_obj", "out_ext_txt",
    "out_no_ext", "usdz_without_flatten", "out_is_a_layer_of_in", "input_missing", "input_is_a_directory",
    "no_arguments", "one_argument", "unknown_option", "time_not_a_number", "bad_up_axis",
    "forward_parallel_to_up", "prim_not_found", "prim_not_a_path",
)

# The product's own known bugs, each precisely reported; strict: they fail loudly once fixed.
KNOWN_BUGS: dict[str, str] = {}


def _maybe_xfail(name: str):
    return pytest.param(name, marks=pytest.mark.xfail(strict=True, reason=KNOWN_BUGS[name])) if name in KNOWN_BUGS else name


# ----------------------------------------------------------------------------------------------
# Runs


def _run(spec: Spec) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usd_autorig.cli", *map(str, spec.args)], capture_output=True,
                          text=True, timeout=TIMEOUT, cwd=spec.root)


def main_inprocess(args, capfd) -> tuple[int, str, str]:
    """cli.main in this process, as a real run would print: capfd sees fd-level output too (USD's
    own C++ diagnostics), and Python warnings go to stderr as they would outside pytest (whose
    warnings plugin would otherwise swallow them)."""

    def show(message, category, filename, lineno, file=None, line=None):
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))

    capfd.readouterr()
    with warnings.catch_warnings():
        warnings.resetwarnings()
        warnings.simplefilter("default")
        warnings.showwarning = show
        code = cli.main([str(a) for a in args])
    out, err = capfd.readouterr()
    return code, out, err


def _run_inprocess(spec: Spec, capfd) -> tuple[int, str, str]:
    return main_inprocess(spec.args, capfd)


def _check_nothing_changed(spec: Spec, after: dict):
    if spec.out is not None:
        if spec.old_out:
            assert spec.out.read_bytes() == OLD_OUT, "the old OUT was changed by a failed run"
        else:
            assert not os.path.lexists(spec.out), "a failed run created OUT"
    new = sorted(set(after) - set(spec.before))
    gone = sorted(set(spec.before) - set(after))
    changed = sorted(k for k in set(after) & set(spec.before) if after[k] != spec.before[k])
    assert not new, f"a failed run left new files: {new}"
    assert not gone, f"a failed run removed files: {gone}"
    assert not changed, f"a failed run changed files (IN, its layers or the old OUT): {changed}"


def _refuse_inprocess(spec: Spec, capfd):
    spec.before = snapshot(spec.root)
    code, out, err = _run_inprocess(spec, capfd)
    check_refusal(code, out, err, spec.expected, spec.mentions)
    _check_nothing_changed(spec, snapshot(spec.root))


@pytest.mark.parametrize("case", [_maybe_xfail(n) for n in fb.BAD_INPUTS])
def test_bad_input_refused(case, tmp_path, capfd):
    _refuse_inprocess(input_spec(case, tmp_path), capfd)


@pytest.mark.parametrize("case", [_maybe_xfail(n) for n in fb.BAD_INPUTS])
def test_bad_input_keeps_an_existing_out(case, tmp_path, capfd):
    _refuse_inprocess(input_spec(case, tmp_path, old_out=True), capfd)


@pytest.mark.parametrize("case", [_maybe_xfail(n) for n in USAGE_CASES])
def test_usage_refused(case, tmp_path, capfd):
    _refuse_inprocess(_usage(tmp_path, case), capfd)


def test_every_non_humanoid_is_refused(tmp_path, capfd):
    refused = []
    for name in fb.NON_HUMANOIDS:
        code, _, err = _run_inprocess(input_spec(name, tmp_path / name), capfd)
        if code == 3:
            refused.append(name)
    assert len(fb.NON_HUMANOIDS) == 6
    assert refused == list(fb.NON_HUMANOIDS), f"rigged as humanoids: {sorted(set(fb.NON_HUMANOIDS) - set(refused))}"


# In a real process (``python -m usd_autorig.cli``): one case of every kind of refusal, run in a
# small pool.  A crash (abort, segfault) or output printed at exit would show only here.
SUBPROCESS_CASES = {
    "truncated_usdc": "input", "usda_syntax_error": "input", "missing_sublayer": "input", "only_guide": "input",
    "nan_point": "input", "counts_not_adding_up": "input", "degenerate_faces": "input", "too_large": "input",
    "quadruped": "input", "already_rigged": "input",
    "out_is_in": "usage", "usdz_without_flatten": "usage", "input_missing": "usage", "unknown_option": "usage",
}


class Runs:
    """Builds and runs the selected cases in parallel subprocesses, on first use."""

    def __init__(self, base: Path, selected: list[str]):
        self.base, self.selected = base, selected
        self.results: dict[str, tuple[Spec, subprocess.CompletedProcess, dict]] = {}

    @staticmethod
    def make(name: str, directory: Path) -> Spec:
        if SUBPROCESS_CASES[name] == "input":
            return input_spec(name, directory, old_out=True)
        return _usage(directory, name)

    def _batch(self, names):
        specs = {}
        for name in names:
            spec = self.make(name, self.base / name)
            spec.before = snapshot(spec.root)
            specs[name] = spec
        with ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2)) as pool:
            procs = dict(zip(specs, pool.map(_run, specs.values())))
        for name, spec in specs.items():
            self.results[name] = (spec, procs[name], snapshot(spec.root))

    def __getitem__(self, name):
        if name not in self.results:
            self._batch([n for n in dict.fromkeys(self.selected + [name]) if n not in self.results])
        return self.results[name]


@pytest.fixture(scope="module")
def process_runs(request, tmp_path_factory) -> Runs:
    selected = [item.callspec.params["case"] for item in request.session.items
                if getattr(item, "originalname", None) == "test_refused_in_a_real_process"
                and item.module.__name__ == __name__]
    return Runs(tmp_path_factory.mktemp("process"), selected)


@pytest.mark.parametrize("case", [_maybe_xfail(n) for n in SUBPROCESS_CASES])
def test_refused_in_a_real_process(case, process_runs):
    spec, proc, after = process_runs[case]
    check_refusal(proc.returncode, proc.stdout, proc.stderr, spec.expected, spec.mentions)
    _check_nothing_changed(spec, after)


# ----------------------------------------------------------------------------------------------
# What must still rig


def test_already_rigged_rigs_with_replace(tmp_path):
    spec = input_spec("already_rigged", tmp_path, extra=["--replace"])
    src = spec.args[0]
    sha = fb.sha256(src)
    proc = _run(spec)
    assert proc.returncode == 0, proc.stderr
    assert validate(str(spec.out)) == []
    assert rest_pose_error(str(spec.out)) < 1e-4
    assert fb.sha256(src) == sha
    stage = Usd.Stage.Open(str(spec.out))
    active = [p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)]
    assert len(active) == 1 and active[0].GetPath() != "/CapsuleHero/OldSkeleton"
    binding = UsdSkel.BindingAPI(stage.GetPrimAtPath(fb.EXAMPLE_BODY))
    assert binding.GetInheritedSkeleton().GetPath() == active[0].GetPath()
    cache = UsdSkel.Cache()
    root = UsdSkel.Root.Find(binding.GetPrim())
    cache.Populate(root, Usd.TraverseInstanceProxies())
    bound = {b.GetSkeleton().GetPath(): [t.GetPrim().GetPath() for t in b.GetSkinningTargets()]
             for b in cache.ComputeSkelBindings(root, Usd.TraverseInstanceProxies())}
    assert set(bound) == {active[0].GetPath()}
    assert set(map(str, bound[active[0].GetPath()])) == {fb.EXAMPLE_BODY, fb.EXAMPLE_HEAD}
    assert sorted(os.listdir(spec.out.parent)) == [spec.out.name]


def test_hidden_and_proxy_meshes_are_bound_but_do_not_shape(tmp_path, example_usda):
    (tmp_path / "in").mkdir()
    (tmp_path / "out").mkdir()
    src = fb.with_hidden_proxy_box(tmp_path / "in")
    out = tmp_path / "out" / "rigged.usda"
    proc = subprocess.run([sys.executable, "-m", "usd_autorig.cli", str(src), str(out)], capture_output=True,
                          text=True, timeout=TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    assert validate(str(out)) == []
    assert rest_pose_error(str(out)) < 1e-4
    stage = Usd.Stage.Open(str(out))
    for name in ("HiddenBox", "ProxyBox", "Body", "Head"):
        prim = stage.GetPrimAtPath(f"{fb.EXAMPLE_GEO}/{name}")
        assert prim.HasAPI(UsdSkel.BindingAPI), name
        indices = UsdSkel.BindingAPI(prim).GetJointIndicesAttr()
        assert indices and indices.HasAuthoredValue(), f"{name} has no skel:jointIndices"
    assert UsdGeom.Imageable(stage.GetPrimAtPath(f"{fb.EXAMPLE_GEO}/HiddenBox")).ComputeVisibility() == UsdGeom.Tokens.invisible
    # They do not shape the skeleton: the joints are those of the example alone.
    skel = UsdSkel.Skeleton([p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)][0])
    ours = np.array([np.array(m)[3, :3] for m in skel.GetBindTransformsAttr().Get()])
    plain = rig(open_stage(str(example_usda)), RigOptions(weights=False)).skeleton
    assert list(skel.GetJointNamesAttr().Get()) == list(plain.names)
    np.testing.assert_allclose(ours, plain.positions, atol=1e-6)


@pytest.mark.parametrize("extra", ["hair_curves", "points"])
def test_curves_and_points_beside_the_body_do_not_break_the_rig(extra, tmp_path, capfd):
    (tmp_path / "out").mkdir()
    src = fb.with_curves_and_points(tmp_path, extra)
    out = tmp_path / "out" / "rigged.usda"
    code, _, err = main_inprocess([src, out], capfd)
    assert code == 0, err
    assert validate(str(out)) == []
    # They follow the rig: bound rigidly to one joint.
    stage = Usd.Stage.Open(str(out))
    extras = [p for p in stage.Traverse() if p.IsA(UsdGeom.PointBased) and not p.IsA(UsdGeom.Mesh)]
    assert extras
    for prim in extras:
        binding = UsdSkel.BindingAPI(prim)
        assert binding.GetJointIndicesPrimvar().GetInterpolation() == UsdGeom.Tokens.constant
        assert list(binding.GetJointWeightsPrimvar().Get()) == [1.0]


# ----------------------------------------------------------------------------------------------
# Random damage


_prim = st.sampled_from(fb.DAMAGE_PRIMS)
_mesh = st.sampled_from(fb.DAMAGE_MESHES)
_float = st.one_of(st.sampled_from(fb.SPECIAL_FLOATS), st.floats(-10, 10, allow_nan=False))
_vec3 = st.tuples(_float, _float, _float)
_damage = st.one_of(
    st.tuples(st.just("xform"), _prim, st.sampled_from(["translate", "scale", "rotateXYZ", "transform"]),
              _vec3, st.integers(0, 9)),
    st.tuples(st.just("bad_points"), _mesh, st.lists(st.integers(0, 10_000), min_size=1, max_size=4),
              st.sampled_from([float("nan"), float("inf"), -float("inf"), 1e30, 3e38])),
    st.tuples(st.just("remove_faces"), _mesh, st.integers(0, 20_000), st.integers(1, 20_000), st.booleans()),
    st.tuples(st.just("shuffle_counts"), _mesh, st.integers(0, 99), st.sampled_from(["merge", "random", "permute"])),
    st.tuples(st.just("retype"), _prim, st.sampled_from(fb.DAMAGEABLE_ATTRS), st.sampled_from(sorted(fb.RETYPES))),
    st.tuples(st.just("delete"), _prim, st.sampled_from(fb.DAMAGEABLE_ATTRS)),
    st.tuples(st.just("visibility"), _prim, st.booleans()),
    st.tuples(st.just("purpose"), _prim, st.sampled_from(["guide", "proxy", "render", "default"])),
    st.tuples(st.just("stage_meta"), st.just("metersPerUnit"), st.sampled_from([0.0, -1.0, 1e-9, 1e9, 0.01])),
    st.tuples(st.just("stage_meta"), st.just("upAxis"), st.sampled_from(["Z", "Y", "X"])),
    st.tuples(st.just("orientation"), _mesh),
    st.tuples(st.just("empty_points"), _mesh),
    st.tuples(st.just("deactivate"), _prim),
    st.tuples(st.just("retype_prim"), _prim, st.sampled_from(["Scope", "", "Mesh", "SkelRoot", "Cube", "Xform"])),
)
FUZZ_EXAMPLES = int(os.environ.get("USD_AUTORIG_FUZZ_EXAMPLES", "25"))


@settings(max_examples=FUZZ_EXAMPLES, deadline=None, database=None, derandomize=not os.environ.get("USD_AUTORIG_FUZZ_RANDOM"),
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(ops=st.lists(_damage, min_size=1, max_size=3))
def test_random_damage_never_crashes(ops, tmp_path_factory, capfd):
    directory = tmp_path_factory.mktemp("fuzz")
    # Each op tuple carries its own index so that xformOp suffixes never collide.
    ops = [(op[:4] + (i,)) if op[0] == "xform" else op for i, op in enumerate(ops)]
    src = fb.damaged_example(directory, "damaged.usda", ops)
    out = directory / "rigged.usda"
    before = snapshot(directory)
    code, stdout, stderr = main_inprocess([src, out], capfd)
    assert code in (0, 2, 3, 4), code
    assert "Traceback" not in stderr
    assert len(stderr.strip().splitlines()) <= 1, stderr
    assert fb.sha256(src) == before[src.name]
    if code == 0:
        errors = validate(str(out))
        if errors:  # only kinds of error IN did not already have count against the rig
            kinds = {e.split(":")[0] + ":" + e.split(":")[1] if e.count(":") > 1 else e for e in validate(str(src))}
            new = [e for e in errors if not any(e.startswith(k) for k in kinds)]
            assert new == [], f"rigged {ops!r} but OUT does not validate"
    else:
        check_refusal(code, stdout, stderr, code, [])
        assert snapshot(directory) == before


def test_a_prim_path_longer_than_the_line_gives_way_before_the_reason(tmp_path, capfd):
    spec = input_spec("deep_nan_point", tmp_path)
    code, _, err = _run_inprocess(spec, capfd)
    line = err.strip()
    assert code == 3 and len(line) < 300
    assert line.endswith("/Geo/Body: 1 point(s) are NaN or infinite"), line
    assert "deep_nan_point.usda: /CapsuleHero/Level0/" in line
