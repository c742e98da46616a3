"""Issue 17 (1): no traceback, hang or crash on any input.

- every reproducer of the issue that these checks own (tests/data/fuzz/, a few built here: 50,000-deep
  nesting, a FIFO, a system file as a CSV) gives one line ``lp: error: FILE: KEY: PROBLEM`` with exit
  code 2 (exit 1 for an adjustment that diverged during the iterations), fast;
- the command-line numbers of ``lp montecarlo`` and ``lp simulate`` out of range: one line naming the option;
- the cases the long fuzz run (tools/fuzz_scenes.py) and the fuzzing test (tests/test_fuzz_hypothesis.py)
  found, each a one-line error now: control characters of a value in the error line, a file name the
  system cannot look up, a numpy warning before the line, a telephoto camera's outline sampled far
  outside its image.
"""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from tests.helpers import assert_one_line_error

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data" / "fuzz"


def _adjust(path, capsys):
    from lp.cli import main

    code = main(["adjust", str(path), "-q"])
    return code, capsys.readouterr().err


# (reproducer, fragment of the one-line error): each was a traceback, a crash (exit 139), a hang or an
# accepted nonsense value before issue 17
REPRODUCERS = [
    ("segv_union_min.toml", "parts.p.primitives.b.translate[0]: is out of range"),
    ("segv_table12_bore_translate_-1e308.toml", "translate[0]: is out of range (-1e+308)"),
    ("slow_116s_sphere_look_at_1e20.toml", "cameras.right.look_at[0]: is out of range (1e+20)"),
    ("traceback_frame_from_axis_normal_1e308.toml", "curves.bore.true.normal[1]: is out of range"),
    ("traceback_occ_hlr_f_1e-308.toml", "cameras.left.f: is out of range (1e-308); at least 1 is accepted"),
    ("traceback_sphere_sphere_init_t.toml", "initial.translate[2]: is out of range"),
    ("traceback_linalg_spheroid_sigma_1e20.toml", "simulate.sigma_px: is out of range (1e+20)"),
    ("traceback_linalg_sphere_sphere_start.toml", "do not meet in a circle at these values"),
    ("bad_a103.yaml", "cameras.left.f: is out of range (an integer of 401 digits)"),
    ("bad_a110.toml", "simulate.sigma_px: is out of range (1e+308); at most 1000 is accepted"),
    ("bad_a15.toml", "cameras.left.f: is out of range (1e+308)"),
    ("bad_a20.toml", "cameras.left.width: is out of range (an integer of 26 digits)"),
    ("bad_a44.toml", "line 2, column 'u': 1e+308 is out of range"),
    ("bad_a53.toml", "parentheses nest too deeply (at most 100 deep)"),
    ("bad_a62.toml", "simulate.points_per_curve: is out of range (20000000)"),
    ("bad_a82.toml", "curves.rim.initial.normal[0]: is out of range"),
    ("bad_a93.toml", "/dev/zero: is not a regular file"),
    # a 1000x focal length: the outline's samples outside the 200 x 200 px image went through the ray
    # test (> 60 s); now only the inside ones, none here
    ("slow_spheroid_f_320000.toml", "parts.spheroid: no visible edge or outline of this part falls in any image"),
    # the 23.5 s (6.33 GiB before the chunked distances): the height is unseen, quickly
    ("hang_oom_cylinder_height_6807.toml", "the height of cylinder 'c' is not determined"),
    # the long run with seed 1 (case 8749): a subnormal σ overflowed 1/σ (a RuntimeWarning before the line)
    ("simulate_sigma_subnormal.yaml", "simulate.sigma_px: must be 0 (noise-free) or at least 1e-06 px"),
]


@pytest.mark.parametrize("name,fragment", REPRODUCERS, ids=[r[0] for r in REPRODUCERS])
def test_reproducer_gives_one_line_error(name, fragment, capsys):
    code, err = _adjust(DATA / name, capsys)
    shown = {"bad_a93.toml": "/dev/zero", "bad_a44.toml": "bad_a44_o.csv"}.get(name, name)
    assert_one_line_error(code, err, fragment, shown)


def test_a_sphere_at_1e308_is_out_of_range_before_opencascade_fuses_it(tmp_path, capsys):
    # OpenCascade's fuse never returned for it (the reproducer in ../shared named so holds another case)
    text = (ROOT / "fixtures" / "sphere_sphere.toml").read_text()
    old = "translate = [0.0, 0.0, 400.0]"
    assert old in text
    (tmp_path / "s.toml").write_text(text.replace(old, "translate = [0.0, 1e308, 400.0]"))
    code, err = _adjust(tmp_path / "s.toml", capsys)
    assert_one_line_error(code, err, "parts.spheres.primitives.s2.translate[1]: is out of range (1e+308)")


def test_starts_that_broke_the_solver_end_in_one_line_or_converge(capsys):
    """Two reproducers whose numpy LinAlgError or non-finite step was a traceback: f = 3.2 px (the
    undamped step raised the cost, the damping fallback of issue 16 item 5 then finds no decrease:
    not converged, exit 1, one warning line) and the line start where Gauss-Newton's step went
    non-finite (it now damps and converges, exit 0, nothing on stderr)."""
    code, err = _adjust(DATA / "traceback_linalg_sphere_sphere_f.toml", capsys)
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("lp: warning: the adjustment did not converge"), err
    code, err = _adjust(DATA / "gn_nonfinite_line_start.toml", capsys)
    assert code == 0 and err.strip() == "", err


def test_a_non_finite_normal_matrix_during_the_iterations_is_a_named_divergence():
    """lp.problem's check of the reduced system raises DivergedError (exit 1), never NaN results."""
    import numpy as np

    from lp.errors import DivergedError, EXIT_NOT_CONVERGED
    from lp.problem import SolveOptions
    from lp.scene import load_scene

    an = load_scene(ROOT / "fixtures" / "default.toml").problem().analyze()
    S = np.eye(an.n_free)
    S[0, 0] = np.nan
    with pytest.raises(DivergedError) as exc:
        an._check_normal_matrix(S, np.zeros(an.n_free), SolveOptions())
    assert exc.value.exit_code == EXIT_NOT_CONVERGED and "the adjustment diverged" in str(exc.value)


@pytest.mark.parametrize("fmt", ["toml", "yaml"])
def test_a_50000_deep_array_is_nested_too_deeply(fmt, tmp_path, capsys):
    depth = 50_000
    if fmt == "toml":
        text = "x = " + "[" * depth + "]" * depth + "\n"
    else:
        text = "x: " + "[" * depth + "]" * depth + "\n"
    path = tmp_path / f"s.{fmt}"
    path.write_text(text)
    code, err = _adjust(path, capsys)
    assert_one_line_error(code, err, f"s.{fmt}: nested too deeply")


def test_a_yaml_alias_that_contains_itself_is_nested_too_deeply(tmp_path, capsys):
    path = tmp_path / "s.yaml"
    path.write_text("x: &a [*a]\n")
    code, err = _adjust(path, capsys)
    assert_one_line_error(code, err, "nested too deeply")


def test_a_fifo_as_observation_file_is_not_a_regular_file(tmp_path, capsys):
    shutil.copy(DATA / "bad_a94_fifo.toml", tmp_path / "s.toml")
    os.mkfifo(tmp_path / "fifo.csv")
    code, err = _adjust(tmp_path / "s.toml", capsys)  # would block forever when opened
    assert_one_line_error(code, err, "fifo.csv: is not a regular file")


def test_a_file_that_is_no_csv_is_not_quoted(tmp_path, capsys):
    text = (DATA / "bad_a94_fifo.toml").read_text().replace('file = "fifo.csv"', 'file = "passwd"')
    (tmp_path / "s.toml").write_text(text)
    (tmp_path / "passwd").write_text("user:x:0:0:secret-content:/home:/bin/bash\nsecond line\n")
    code, err = _adjust(tmp_path / "s.toml", capsys)
    line = assert_one_line_error(code, err, "passwd: line 1: not a CSV observation file")
    assert "secret" not in line and "bin/bash" not in line


def test_a_cut_csg_expression_and_numbers_past_the_limits(tmp_path, capsys):
    from lp.scene.reading import MAX_MAGNITUDE, ParseContext
    from lp.errors import InputError

    ctx = ParseContext(tmp_path / "s.toml")
    assert ctx.number(MAX_MAGNITUDE, "k") == MAX_MAGNITUDE
    for bad in (MAX_MAGNITUDE * 1.0000001, -1e308, 10**400):
        with pytest.raises(InputError, match="k: is out of range"):
            ctx.number(bad, "k")
    with pytest.raises(InputError, match="at most 9007199254740992"):
        ctx.integer(2**53 + 1, "k")
    with pytest.raises(InputError, match="zero vector"):
        ctx.vector([1e-12, 0, 0], "k", nonzero=True)


MONTECARLO = [
    (["--trials", "3", "--seed", "-1"], "--seed: must be a non-negative integer, not -1"),
    (["--trials", "1000000000"], "--trials: is out of range (1000000000)"),
    (["--trials", "3", "--sigma", "1e308"], "--sigma: is out of range (1e+308)"),
]


@pytest.mark.parametrize("opts,fragment", MONTECARLO, ids=[m[1].split(":")[0] for m in MONTECARLO])
def test_montecarlo_options_out_of_range(opts, fragment, capsys):
    from lp.cli import main

    code = main(["montecarlo", str(DATA / "bad_m06.toml"), "-q", *opts])
    assert_one_line_error(code, capsys.readouterr().err, fragment)


SIMULATE = [
    (["--spacing", "1e-9"], "--spacing: is out of range (1e-09)"),
    (["--clutter", "1000000000"], "--clutter: must be a count from 0 to 10000"),
    (["--seed", "-1"], "--seed: must be a non-negative integer"),
    (["--sigma", "1e308"], "--sigma: is out of range"),
]


@pytest.mark.parametrize("opts,fragment", SIMULATE, ids=[m[1].split(":")[0] for m in SIMULATE])
def test_simulate_options_out_of_range(opts, fragment, tmp_path, capsys):
    from lp.cli import main

    s = str(DATA / "bad_s05.toml")
    code = main(["simulate", s, s, "--out", str(tmp_path / "o"), "-q", "--images", "none", *opts])
    assert_one_line_error(code, capsys.readouterr().err, fragment)
    assert not (tmp_path / "o").exists()


def test_control_characters_of_a_value_are_escaped_in_the_error_line(capsys):
    """Fuzz case: a curve type "\\x01\\r" was quoted raw, the carriage return split the error line."""
    code, err = _adjust(DATA / "noisy_control_characters_in_type.toml", capsys)
    assert_one_line_error(code, err, r"curves.edge_front.type: unknown curve type '\x01\r'")


def test_error_message_escapes_every_unprintable_character():
    from lp.cli import error_message
    from lp.errors import InputError

    msg = error_message(InputError("s.toml", "k", "bad 'a\rb\tc\u2028d\x1be' é"))
    assert msg == r"s.toml: k: bad 'a\rb\tc\u2028d\x1be' é" and len(msg.splitlines()) == 1


@pytest.mark.parametrize("name,fragment", [
    ("(" * 300 + "a" + ")" * 300, "the file name is too long (601 characters)"),
    ("x" * 5000, "the file name is too long (5000 characters)"),
    ("~no_such_user_lp_fuzz/o.csv", "cannot expand the '~'"),
    ("a\x00b.csv", "the file name contains a NUL character"),
    ("  ", "must not be empty"),
], ids=["component-601", "path-5000", "tilde-user", "nul", "blank"])
def test_a_file_name_the_system_cannot_look_up_is_a_one_line_error(name, fragment, tmp_path, capsys):
    """Fuzz case: a 601-character CSV name raised OSError (File name too long) out of Path.exists()."""
    import json

    text = (DATA / "bad_a94_fifo.toml").read_text()
    assert 'file = "fifo.csv"' in text
    (tmp_path / "s.toml").write_text(text.replace('file = "fifo.csv"', f"file = {json.dumps(name)}"))
    code, err = _adjust(tmp_path / "s.toml", capsys)
    assert_one_line_error(code, err, "s.toml: observations[0].file: " + fragment)


@pytest.mark.parametrize("name,fragment", [
    ("noisy_cone_outline_no_generator.toml", "frustum:outline+ in left: no starting curve parameter"),
    ("noisy_sphere_outline_camera_inside.yaml", "the normal equations are not finite at these values"),
], ids=["cone", "sphere"])
def test_a_camera_that_sees_no_outline_gives_no_numpy_warning(name, fragment, capsys):
    """Fuzz cases: table11 with the frustum's start 203 m up (its outline's start line is NaN), the
    sphere with a start radius of 6388 mm (both cameras inside it): numpy's "invalid value
    encountered in sqrt" was printed before the one-line error."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        code, err = _adjust(DATA / name, capsys)
    assert_one_line_error(code, err, fragment)


def test_a_curve_running_into_its_vanishing_point_is_reassociated_in_bounded_memory(capsys):
    """Fuzz case: a 200 m cylinder's outline (table11) crowds ~86,000 grid samples near its vanishing
    point; the crowding test listed all pairs within 3 px (~10^9) and died of std::bad_alloc under a
    4 GiB limit. Under 2.5 GiB more than this process holds it now converges (exit 0, the unobserved
    frustum's warning only)."""
    import resource

    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    with open("/proc/self/statm") as f:
        vm = int(f.read().split()[0]) * resource.getpagesize()
    limit = vm + (5 << 29)
    if hard != resource.RLIM_INFINITY and limit > hard:
        pytest.skip("the address-space limit is already lower")
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    try:
        code, err = _adjust(DATA / "memory_reassociation_vanishing_point.yaml", capsys)
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
    lines = err.strip().splitlines()
    assert code == 0 and len(lines) == 1 and "primitive 'frustum'" in lines[0], err


def test_a_camera_file_matrix_of_1e308_rows_is_refused_before_opencv_allocates_it(tmp_path):
    """Fuzz case: ``rows: 1e308`` in a camera file made OpenCV try to allocate 80 GiB."""
    from lp.camera import Intrinsics
    from lp.errors import InputError
    from lp.scene.opencv import read_camera_yaml, write_camera_yaml

    path = tmp_path / "camera.yml"
    write_camera_yaml(path, Intrinsics(fx=320.0, fy=320.0, cx=99.5, cy=99.5, width=200, height=200))
    text = path.read_text()
    assert read_camera_yaml(path).fx == 320.0
    lines = text.splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith("distortion_coefficients"))
    j = next(k for k in range(i, len(lines)) if lines[k].strip().startswith("rows:"))
    lines[j] = lines[j].split(":")[0] + ": 1e308"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"distortion_coefficients.rows: must be an integer from 1 to 16, not '1e308'"):
        read_camera_yaml(path)


def test_an_error_after_scene_warnings_is_still_the_only_line(capsys):
    """Fuzz case: a 1000 m cylinder hides the rest of table11; the scene's two warnings (primitives no
    image observes) were printed before the undetermined error, three lines for exit 2."""
    code, err = _adjust(DATA / "multiline_warnings_before_undetermined.toml", capsys)
    assert_one_line_error(code, err, "undetermined parameters: the radius of cylinder 'cylinder1'")



def test_a_non_finite_normal_equation_sum_gives_no_numpy_warning(capsys):
    """Fuzz case: the cube's right camera 2740 km away; inf - inf in the gradient's sum printed numpy's
    "invalid value encountered in add" before the not-converged warning."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code, err = _adjust(DATA / "noisy_camera_2740_km_away.yaml", capsys)
    lines = err.strip().splitlines()
    assert not caught, [str(w.message) for w in caught]
    assert code == 1 and len(lines) == 1 and lines[0].startswith("lp: warning: the adjustment did not converge"), err
