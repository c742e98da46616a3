"""Fixture plumbing shared by the test files (docs/testing.md, "Running the tests").

- ``adjusted``: ``lp adjust fixtures/STEM.toml`` run once per session (per xdist worker) as a
  subprocess with every output (--json, --html, --step, --stl); tests/test_parts.py (the Table 11
  fixture end to end) and tests/test_fixtures.py (every fixture's truth) share the table11 run.
- xdist groups: with ``-n auto`` (the README's test command; ``--dist loadgroup`` is in pyproject.toml's
  addopts) the tests of one file run
  in one worker, so the module-level caches of rendered images and measure results
  (tests/test_measure.py's ``_RESULTS``, tests/test_initial.py's ``_SCENES``, module-scoped
  fixtures) are built once; the few slow tests that build everything they use go to a group of
  their own, so that the two workers end together; and files that share a session fixture share a
  group. The groups that take longest are handed out first (``LONGEST_FIRST``), so that no long
  group is left to run alone at the end; without xdist the order is pytest's (file order).
- cadquery / OpenCascade are not imported when the tests are collected (1-2 s per process, more on
  a loaded machine): the test files import them inside the tests; ``_cad_at_collection`` records
  whether anything did, and tests/test_suite.py asserts it did not.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: files that share a session fixture run in one xdist worker (file name -> group)
SHARED_GROUPS = {"test_parts.py": "table11", "test_fixtures.py": "table11",
                 # tests/test_decisions.py re-measures a case of tests/test_measure.py's _RESULTS cache
                 "test_decisions.py": "test_measure.py"}

#: slow tests that use no module cache (they render and measure their own images): each in a group of
#: its own, to balance the workers; a test listed here that does use a cache only repeats its work
OWN_GROUP = {
    "test_measure.py::test_an_edge_of_two_leaves_is_not_used",
    "test_measure.py::test_points_next_to_a_leaf_the_image_shows_nowhere_near_its_model_are_rejected",
    "test_measure.py::test_without_freezing_the_cluttered_cylinder_does_not_settle",
    "test_measure.py::test_complex_object_with_seed_17",
    "test_measure.py::test_with_a_synthesis_the_weights_do_not_depend_on_the_noise_that_moved_the_points",
    "test_measure.py::test_blur_fit_is_not_pulled_by_background_clutter",
    "test_measure.py::test_without_the_synthesis_correction_shaded_outlines_shrink_the_sphere",
}

#: the groups that take longest, longest first (CPU s of an idle serial run), handed to the workers
#: first: with --no-loadscope-reorder (pyproject.toml's addopts) xdist hands out groups in the order
#: they are collected (else by their number of tests, which sent the single 25 s tests last, to run
#: alone at the end); the other groups follow in file order
LONGEST_FIRST = [
    "test_measure.py",  # 60 s: the seven cases of _RESULTS and the tests that reuse them
    "table11",  # 50 s: tests/test_fixtures.py, tests/test_parts.py
    "test_diagnostics.py",  # the report's linearity check on table11 and every fixture
    "test_reassociation.py",  # the 50-trial Monte Carlo of the skew cylinders
    "test_measure.py::test_an_edge_of_two_leaves_is_not_used",  # 25 s
    "test_photometry.py",  # 24 s
    "test_fuzz_hypothesis.py",  # 20-40 s: the fuzzing budget (docs/testing.md, "Fuzzing")
    "test_measure.py::test_points_next_to_a_leaf_the_image_shows_nowhere_near_its_model_are_rejected",  # 23 s
    "test_initial.py", "test_breuers.py", "test_montecarlo.py",  # 11-12 s each
    "test_measure.py::test_blur_fit_is_not_pulled_by_background_clutter",  # 10 s
    "test_measure.py::test_without_freezing_the_cluttered_cylinder_does_not_settle",  # 10 s
    "test_measure.py::test_complex_object_with_seed_17",  # 9 s
    "test_zhou.py",  # 9 s
    "test_measure.py::test_with_a_synthesis_the_weights_do_not_depend_on_the_noise_that_moved_the_points",  # 8 s
    "test_primitives_adjust.py", "test_primitives_geometry.py", "test_simulate_part.py", "test_cad.py",
    "test_cli.py", "test_calibration.py",
]

_cad_at_collection: list[bool] = []


def _group(item):
    marker = item.get_closest_marker("xdist_group")
    if marker:
        return marker.args[0] if marker.args else marker.kwargs.get("name", "default")
    file = item.path.name
    key = f"{file}::{getattr(item, 'originalname', item.name)}"
    return key if key in OWN_GROUP else SHARED_GROUPS.get(file, file)


def pytest_collection_modifyitems(config, items):
    groups = {}
    for item in items:
        groups[item] = _group(item)
        if not item.get_closest_marker("xdist_group"):
            item.add_marker(pytest.mark.xdist_group(groups[item]))
    if os.environ.get("PYTEST_XDIST_WORKER"):  # in an xdist worker: longest groups first
        rank = {g: k for k, g in enumerate(LONGEST_FIRST)}
        items.sort(key=lambda item: rank.get(groups[item], len(rank)))  # stable: file order otherwise


def pytest_collection_finish(session):
    _cad_at_collection.append("cadquery" in sys.modules or "OCP" in sys.modules)


@pytest.fixture(scope="session")
def adjusted(tmp_path_factory):
    """``adjusted(stem)`` -> (CompletedProcess, {"json"|"html"|"step"|"stl": Path}): ``python -m lp.cli
    adjust fixtures/STEM.toml`` with every output, run once per session and stem."""
    runs = {}

    def run(stem):
        if stem not in runs:
            out = tmp_path_factory.mktemp(f"adjust_{stem}")
            paths = {k: out / f"{stem}.{k}" for k in ("json", "html", "step", "stl")}
            proc = subprocess.run([sys.executable, "-m", "lp.cli", "adjust", str(ROOT / "fixtures" / f"{stem}.toml")]
                                  + [a for k, p in paths.items() for a in (f"--{k}", str(p))],
                                  cwd=ROOT, capture_output=True, text=True, timeout=600)
            runs[stem] = proc, paths
        return runs[stem]

    return run
