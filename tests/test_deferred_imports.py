"""Issue 22's speed paths, tested for what they must keep (no timings: benchmarks/ measures those).

- imports deferred until used: ``import lp``, ``lp.solution``, ``lp.cli`` (and ``lp --help``) load
  neither cadquery/OpenCascade, scipy.stats, matplotlib nor OpenCV; ``lp COMMAND ...`` imports that
  command's module alone;
- lp.distributions gives scipy.stats' numbers exactly;
- the calibrations run single-threaded and restore the caller's BLAS threads;
- the refinement's report gets the same warnings when they are built on first use;
- dist_to_polylines' bounding-box pruning gives the distances of the plain pair-by-pair computation.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

HEAVY = ("cadquery", "OCP", "vtk", "ezdxf", "scipy.stats", "matplotlib", "cv2")


def _loaded_after(code: str) -> dict:
    """Which of HEAVY (and numpy, lp.cli's command modules) a fresh interpreter has loaded after ``code``."""
    probe = (code + "\nimport json, sys\n"
             "print(json.dumps({'heavy': [m for m in %r if m in sys.modules], 'numpy': 'numpy' in sys.modules, "
             "'commands': sorted(m for m in sys.modules if m.startswith('lp.cli.'))}))" % (HEAVY,))
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("module", ["lp", "lp.solution", "lp.cli", "lp.report", "lp.diagnostics", "lp.robust",
                                    "lp.scene", "lp.scene.observations"])
def test_import_loads_no_heavy_module(module):
    assert _loaded_after(f"import {module}")["heavy"] == []


def test_lp_help_loads_no_heavy_module_nor_numpy():
    got = _loaded_after("from lp.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass")
    assert got["heavy"] == [] and got["numpy"] is False
    assert "lp.cli.simulate" in got["commands"]  # every command's HELP line is shown


def test_a_command_imports_its_own_module_alone():
    got = _loaded_after("from lp.cli import main\ntry:\n    main(['calibrate', '--help'])\nexcept SystemExit:\n    pass")
    assert got["heavy"] == []
    assert "lp.cli.calibrate" in got["commands"]
    assert not {"lp.cli.adjust", "lp.cli.simulate", "lp.cli.montecarlo", "lp.cli.vss"} & set(got["commands"])


def test_chosen_command_and_full_parser():
    from lp.cli import COMMANDS, build_parser, chosen_command

    assert chosen_command(["adjust", "x.toml", "--json", "-"]) == "adjust"
    assert chosen_command(["--version"]) is None and chosen_command(["bogus"]) is None and chosen_command([]) is None
    with pytest.raises(ValueError):
        build_parser("bogus")
    full = build_parser()
    assert set(full._subparsers._group_actions[0].choices) == set(COMMANDS)
    args = build_parser("adjust").parse_args(["adjust", "s.toml", "--json", "o.json"])
    assert args.json == "o.json" and args.func.__module__ == "lp.cli.adjust"


def test_distributions_equal_scipy_stats():
    from scipy import stats

    from lp import distributions as d

    for dof in (1, 2, 7, 31, 1045, 1e5):
        for p in (1e-12, 0.001, 0.025, 0.05, 0.3, 0.5, 0.95, 0.975, 0.9995):
            assert d.chi2_ppf(p, dof) == float(stats.chi2.ppf(p, dof))
            assert d.chi2_isf(p, dof) == float(stats.chi2.isf(p, dof))
            assert d.t_ppf(p, dof) == float(stats.t.ppf(p, dof))
        for x in (0.0, 0.5, dof, 3.0 * dof, math.inf, -1.0):
            assert d.chi2_sf(x, dof) == float(stats.chi2.sf(x, dof))
    for p in (0.0005, 0.025, 0.5, 0.975):
        assert d.norm_ppf(p) == float(stats.norm.ppf(p)) and d.norm_isf(p) == float(stats.norm.isf(p))
    x = np.linspace(-6.0, 6.0, 101)
    assert np.array_equal(d.norm_pdf(x), stats.norm.pdf(x))
    assert math.isnan(d.chi2_ppf(0.5, 0)) and math.isnan(d.t_ppf(1.5, 3)) and math.isnan(d.norm_ppf(-0.1))


def _blas():
    from threadpoolctl import threadpool_info

    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


def test_single_threaded_inside_and_restored():
    from threadpoolctl import threadpool_limits

    from lp.calibration.common import single_threaded

    seen = []

    @single_threaded
    def inner():
        seen.append(_blas())

    @single_threaded
    def outer():
        seen.append(_blas())
        inner()

    with threadpool_limits(limits=2):
        before = _blas()
        assert before
        outer()
        assert _blas() == before
    assert seen and all(n == 1 for threads in seen for n in threads)


def test_refinement_report_warnings_built_on_first_use():
    from lp.calibration.simulate import planar_grid, planar_views
    from lp.calibration.zhang import calibrate_zhang
    from lp.camera import Intrinsics

    intr = Intrinsics(800.0, 800.0, 319.5, 239.5, k1=-0.2, width=640, height=480)
    data = planar_views(intr, 3, np.random.default_rng(5), grid=planar_grid(8, 6, 20.0), sigma=0.2)
    res = calibrate_zhang(data)
    rr = res.refinement
    assert callable(rr.report_source)  # not built yet
    full = rr.solution.report()
    rep = rr.report
    assert not callable(rr.report_source) and rr.report is rep
    assert [w.message for w in rep.warnings] == [w.message for w in full.warnings]
    assert rep.to_text() == full.to_text()
    assert np.array_equal(rr.residual_px, full.residual_px)


def _pairwise(p, polylines, tangents=None, align_deg=None):
    from lp.primitives.visibility import ALIGN_DEG

    cmin = math.cos(math.radians(ALIGN_DEG if align_deg is None else align_deg))
    best = np.full(len(p), np.inf)
    for pl in polylines:
        for a, b in zip(pl[:-1], pl[1:]):
            ab = b - a
            L2 = float(ab @ ab)
            if tangents is not None and L2 == 0:
                continue
            for i, x in enumerate(p):
                if tangents is not None:
                    t = tangents[i] / np.linalg.norm(tangents[i])
                    if abs(t @ ab) / math.sqrt(L2) < cmin:
                        continue
                s = min(max(float((x - a) @ ab) / (L2 if L2 > 0 else 1.0), 0.0), 1.0)
                best[i] = min(best[i], float(np.linalg.norm(x - a - s * ab)))
    return best


def test_dist_to_polylines_pruning_keeps_the_distances(monkeypatch):
    from lp.primitives import visibility

    rng = np.random.default_rng(4)
    polylines = [np.cumsum(rng.normal(size=(int(rng.integers(2, 90)), 3)), axis=0) + rng.normal(scale=20.0, size=3)
                 for _ in range(12)]
    polylines += [np.zeros((1, 3)), np.array([[1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [2.0, 2.0, 2.0]])]
    p = np.concatenate([polylines[0][:10] + rng.normal(scale=0.3, size=(10, 3)), rng.normal(scale=25.0, size=(40, 3))])
    tangents = rng.normal(size=p.shape)
    for tang in (None, tangents):
        ref = _pairwise(p, polylines, tang)
        got = {}
        for block in (1, 5, 32, 10 ** 6):
            monkeypatch.setattr(visibility, "SEGMENT_BLOCK", block)
            got[block] = visibility.dist_to_polylines(p, polylines, tang, chunk_pairs=64)
        assert all(np.array_equal(got[1], g) for g in got.values())  # the same whatever the block size
        assert np.array_equal(np.isinf(ref), np.isinf(got[32]))
        fin = np.isfinite(ref)
        assert np.allclose(got[32][fin], ref[fin], rtol=1e-12, atol=1e-12)
