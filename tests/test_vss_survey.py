"""lp.vss.fusion and lp.vss.survey: one adjustment of a cluster over all its images, and the simulated
survey (images with occlusion and frame cuts → GR per part → clustering → fusion) against its truth."""
import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest

from lp.errors import InputError
from lp.vss.compatibility import associations
from lp.vss.fusion import PartView, fuse, map_edge, merged_vertices
from lp.vss.parts import ObjectPart
from lp.vss.reconstruct import View, reconstruct_views
from lp.vss.segments import Segment
from lp.vss.clustering import objective
from lp.vss.scenery import PartsProblem, cluster_parts
from lp.vss.survey import (METHODS, SurveyCamera, SurveyPart, SurveyScene, adjusted_rand_index, cluster_and_fuse,
                           image_segments, scene_scale, load_survey, look_at_camera, run_survey, survey_metrics, truth_value,
                           part_polyhedron)
from stats import assert_mahalanobis

ROOT = Path(__file__).resolve().parent.parent
SURVEY = ROOT / "fixtures" / "vss" / "survey.toml"
ALPHA = 1e-5  # the Monte Carlo's false-failure probability (docs/testing.md, the ledger)


@pytest.fixture(scope="module")
def scene():
    return load_survey(SURVEY)


@pytest.fixture(scope="module")
def stiffener(scene):
    """One t-stiffener 6 m long, seen in three images (west end, middle, east end), each cut by
    the image frame: no image shows the whole of it."""
    part = SurveyPart("T", "t-stiffener", {"length": 6000.0, "height": 600.0, "flange_1": 150.0, "flange_2": 120.0},
                      (500.0, 300.0), 20.0)
    cams = tuple(SurveyCamera(n, (x - 2500.0, -3500.0, 4000.0), (x, 1200.0, 0.0), 1800.0, (1024, 768), 0.5)
                 for n, x in (("west", 1000.0), ("middle", 3600.0), ("east", 6200.0)))
    sc = SurveyScene(scene.kb, (part,), cams, gr=scene.gr, opc=scene.opc)
    views = []
    for c in cams:
        cam = look_at_camera(c)
        segs = image_segments(sc, cam).get(0, [])
        views.append((cam, tuple(Segment(k + 1, q0, q1) for k, q0, q1 in segs)))
    return sc, views


def test_each_image_shows_part_of_the_stiffener(stiffener):
    sc, views = stiffener
    n_edges = len(part_polyhedron(sc, sc.parts[0]).model.edges)
    shown = [{s.edge for s in segs} for _, segs in views]
    assert all(0 < len(s) < n_edges for s in shown), shown
    assert set().union(*shown) == set(range(1, n_edges + 1))


def test_fusion_of_three_partial_views_is_exact(stiffener):
    sc, views = stiffener
    model = sc.kb["t-stiffener"]
    truth = truth_value(sc, sc.parts[0])
    pvs = []
    for cam, segs in views:
        rec = reconstruct_views(model, [View(cam, segs, 0.5)], sc.gr)
        part = ObjectPart.from_gr(rec.gr, "t-stiffener") if rec.gr.contradiction is None else None
        pvs.append(PartView(cam, segs, None, 0.5, part))
    assert len(merged_vertices(pvs)) == 8  # the start is the merged GR data, every vertex by some image
    fused = fuse(model, pvs, truth=truth)
    assert fused.solution.converged and fused.held == () and fused.n_images == 3
    V, Vt = fused.vertices, fused.poly.vertices(truth)
    assert np.abs(V - Vt).max() < 1e-6
    assert np.abs(fused.value[12:] - truth[12:]).max() < 1e-6
    # one image alone does not determine the length: the fusion of it holds it and says so
    alone = fuse(model, [pvs[1]], start=truth)
    assert "length" in alone.held


def test_fusion_maps_labels_through_the_association(stiffener):
    """The same segments labelled under the model's second association (flanges swapped, ends
    exchanged) and mapped back by it give the same object."""
    sc, views = stiffener
    model = sc.kb["t-stiffener"]
    truth = truth_value(sc, sc.parts[0])
    a2 = associations(model)[1]
    inverse = {m: k for k, m in enumerate(a2.edges, 1)}
    assert all(map_edge(a2, inverse[e]) == e for e in inverse)
    pvs = [PartView(cam, tuple(Segment(inverse[s.edge], s.q1, s.q2) for s in segs), a2, 0.5) for cam, segs in views]
    fused = fuse(model, pvs, start=truth + np.r_[np.zeros(9), 30.0, -20.0, 0.0, 50.0, -20.0, 10.0, 10.0])
    assert np.abs(fused.vertices - fused.poly.vertices(truth)).max() < 1e-6


def test_fusion_sigma_agrees_with_a_monte_carlo_scatter(stiffener):
    """200 noisy draws (0.5 px) of the three images, each fused from the truth: the pooled
    Mahalanobis statistic of the errors of (X0, Y0, heading, 4 dimensions) against the predicted
    covariance at the truth is χ²(1400) for an honest σ; α = 1e-5 (two-sided band)."""
    sc, views = stiffener
    model = sc.kb["t-stiffener"]
    truth = truth_value(sc, sc.parts[0])
    sigma = 0.5
    ref = fuse(model, [PartView(c, s, None, sigma) for c, s in views], start=truth)
    idx = ref.solution.analyzed.full_index(ref.poly)
    C = ref.solution.covariance(scale_by_sigma0=False)[np.ix_(idx, idx)]
    rng = np.random.default_rng(19)
    errors = []
    for _ in range(200):
        pvs = [PartView(cam, tuple(Segment(s.edge, s.q1 + rng.normal(0, sigma, 2), s.q2 + rng.normal(0, sigma, 2))
                                   for s in segs), None, sigma) for cam, segs in views]
        v = fuse(model, pvs, start=truth).value
        R, Rt = v[:9].reshape(3, 3), truth[:9].reshape(3, 3)
        dk = math.atan2(R[1, 0], R[0, 0]) - math.atan2(Rt[1, 0], Rt[0, 0])
        errors.append(np.r_[v[9:11] - truth[9:11], dk, v[12:] - truth[12:]])
    assert_mahalanobis(np.array(errors), C, ALPHA, context="fused t-stiffener")


def test_adjusted_rand_index():
    assert adjusted_rand_index([0, 0, 1, 1], [5, 5, 7, 7]) == 1.0
    assert adjusted_rand_index([0, 1, 2], [0, 1, 2]) == 1.0
    # Hubert & Arabie's formula by hand: truth {0,1,2}{3,4}, clusters {0,1}{2,3,4}: Σ C(n_ij,2) = 2,
    # Σ C(a,2) = 4, Σ C(b,2) = 4, C(5,2) = 10, E = 1.6: (2 − 1.6) / (4 − 1.6) = 1/6
    assert adjusted_rand_index([0, 0, 0, 1, 1], [0, 0, 1, 1, 1]) == pytest.approx(1 / 6, abs=1e-15)
    assert adjusted_rand_index([0, 0, 1, 1], [0, 1, 0, 1]) == pytest.approx(-0.5, abs=1e-15)


@pytest.fixture(scope="module")
def noise_free(scene):
    return {m: run_survey(scene, None, m) for m in METHODS}


def test_survey_scene_has_occlusion_and_frame_cuts(scene):
    from lp.vss.survey import scene_images
    cams, images = scene_images(scene)
    n_edges = [len(part_polyhedron(scene, p).model.edges) for p in scene.parts]
    # every image cuts some part by its frame or hides some of its edges; no image shows every part whole
    for segs in images:
        assert any(len(segs.get(j, [])) < n_edges[j] for j in range(len(scene.parts)))
    # occlusion: from the south-west camera T2 (behind T1) is seen shorter than T1 along their common edge 5
    sw = images[0]
    t1, t2 = (next(s for s in sw[j] if s[0] == 4) for j in (1, 2))
    assert np.linalg.norm(t2[2] - t2[1]) < np.linalg.norm(t1[2] - t1[1])


def test_noise_free_survey_recovers_every_object(scene, noise_free):
    """Noise-free: greedy (it merges every compatible part, nearest first) recovers every object,
    fused to the truth. Exact finds §5.2's optimum, which splits an object whose halves are each
    complete by GR's EOP flags (merging them adds pair distance and no completeness): its clusters
    are pure, each fused to the truth, and its J is at most that of the true partition."""
    r = noise_free["greedy"]
    m = survey_metrics(r)
    assert m["ari"] == 1.0
    assert m["recovered"] == m["completed"] == len(scene.parts) == m["n_objects"]
    assert m["fused_vertex_max"] < 1e-6 and m["gr_vertex_max"] < 1e-6
    for name in METHODS:
        for c in noise_free[name].clusters:
            if name == "comprehensive" and c.fused is None and "determine no pose" in c.problem:
                continue   # its two-part halves of the deck give GR 2 vertices: no start for the fusion
            assert c.problem is None and c.fused.held == (), (name, c)
            j = {r.image_parts[r.parts[k]].truth for k in c.members}
            assert len(j) == 1, (name, c)
            tp = scene.parts[j.pop()]
            assert np.abs(c.fused.vertices - part_polyhedron(scene, tp).vertices(truth_value(scene, tp))).max() < 1e-6
    ex = noise_free["exact"]
    parts = [ex.image_parts[i].part for i in ex.parts]
    truth = [ex.image_parts[i].truth for i in ex.parts]
    true_partition = [tuple(k for k, t in enumerate(truth) if t == j) for j in sorted(set(truth))]
    pp = PartsProblem(parts, scene.kb, scene.opc)
    prob = pp.problem(scene_scale(parts))
    J_exact = objective(prob, [c.members for c in ex.clusters], scene.w)
    assert J_exact <= objective(prob, true_partition, scene.w) + 1e-12
    split = [tp for tp in true_partition if tp not in {c.members for c in ex.clusters}]
    assert all(pp.incompleteness(c.members) == 0.0 for c in ex.clusters
               if any(set(c.members) < set(tp) for tp in split))


def test_survey_clusters_through_scenery(scene, noise_free):
    """The survey's clusters are lp.vss.scenery.cluster_parts' on the same parts with the scene's
    distance scale (the largest centre distance), associations mapped to rows of Table 8."""
    r = noise_free["exact"]
    parts = [r.image_parts[i].part for i in r.parts]
    X = np.array([p.centre for p in parts])
    L = scene_scale(parts)
    assert L == max(np.linalg.norm(a - b) for a in X for b in X) > 0
    res = cluster_parts(parts, scene.kb, scene.w, "exact", scene.opc, distance_scale=L)
    assert res.scale == L
    assert tuple(c.members for c in r.clusters) == res.clusters
    for c in r.clusters:
        assert c.associations[0] is None
        for m, a in zip(c.members[1:], c.associations[1:]):
            assert a.index == res.associations[m]


def test_unknown_method_is_rejected(scene, noise_free):
    r = noise_free["exact"]
    with pytest.raises(InputError, match="method: must be one of greedy, comprehensive, exact"):
        cluster_and_fuse(scene, r.image_parts, "random")
    with pytest.raises(InputError, match="method: must be one of"):   # scenery has it; n ≤ 10 only
        run_survey(scene, None, "exhaustive")
    parts = [r.image_parts[i].part for i in r.parts]
    with pytest.raises(InputError, match="unknown method 'exactt'; did you mean 'exact'"):
        cluster_parts(parts, scene.kb, 0.5, "exactt", scene.opc)


BAD = [
    ("", "missing key 'knowledge_base'"),
    ("knowledge_base = 'models.toml'\n[[camera]]\n[[part]]\n", "camera[0]: missing key"),
    ("knowledge_base = 'nope.toml'\ncamera = []\npart = []\n", "knowledge_base: no such file"),
    ("knowledge_base = 'models.toml'\nw = 2\n[[camera]]\n[[part]]\n", "w: must be in [0, 1]"),
    ("knowledge_base = 'models.toml'\nmethod = 'best'\n[[camera]]\n[[part]]\n", "method: must be one of"),
    ("knowledge_base = [\n", "not TOML"),
    ("knowledge_base = 'models.toml'\ncolour = 1\n[[camera]]\n[[part]]\n", "unknown key 'colour'"),
]
CAMERA = ("[[camera]]\nname = 'c'\nposition = [0, -5000, 5000]\nlook_at = [0, 0, 0]\nf_px = 1000\n"
          "size = [640, 480]\nsigma_px = 0.5\n")
PART = "[[part]]\nname = 'p'\ntype = 'plate'\nposition = [0, 0]\n"
BAD += [
    ("knowledge_base = 'models.toml'\n" + CAMERA + PART.replace("'plate'", "'ship'"), "part[0].type: no model 'ship'"),
    ("knowledge_base = 'models.toml'\n" + CAMERA + PART + "dimensions = {depth = 3}\n", "part[0].dimensions: unknown key 'depth'"),
    ("knowledge_base = 'models.toml'\n" + CAMERA + PART + "dimensions = {width = -3}\n", "dimensions.width: must be > 0"),
    ("knowledge_base = 'models.toml'\n" + CAMERA.replace("[0, 0, 0]", "[0, -5000, 0]") + PART, "camera[0].look_at"),
    ("knowledge_base = 'models.toml'\n" + CAMERA.replace("[640, 480]", "[640]") + PART, "camera[0].size"),
    ("knowledge_base = 'models.toml'\n" + CAMERA.replace("0.5", "'x'") + PART, "camera[0].sigma_px: must be a finite number"),
    ("knowledge_base = 'models.toml'\n" + CAMERA + PART + PART, "part[1].name: must be a unique"),
    ("knowledge_base = 'models.toml'\n" + CAMERA + PART.replace("[0, 0]", "[0, 0, 0]"), "part[0].position: must be a list of 2"),
]


@pytest.mark.parametrize("text, message", BAD)
def test_bad_survey_files(tmp_path, text, message):
    (tmp_path / "models.toml").write_text((ROOT / "fixtures" / "vss" / "models.toml").read_text())
    f = tmp_path / "s.toml"
    f.write_text(text)
    with pytest.raises(InputError) as exc:
        load_survey(f)
    msg = str(exc.value)
    assert message in msg and str(f) in msg and "\n" not in msg


def test_missing_survey_file(tmp_path):
    with pytest.raises(InputError, match="cannot be read"):
        load_survey(tmp_path / "none.toml")


def test_the_minimal_good_file_loads(tmp_path):
    (tmp_path / "models.toml").write_text((ROOT / "fixtures" / "vss" / "models.toml").read_text())
    f = tmp_path / "s.toml"
    f.write_text("knowledge_base = 'models.toml'\n" + CAMERA + PART)
    sc = load_survey(f)
    assert sc.parts[0].type == "plate" and sc.cameras[0].f_px == 1000.0 and sc.method == "exact"


def _cli(argv):
    from lp.cli import vss_survey

    p = argparse.ArgumentParser()
    vss_survey.add_arguments(p)
    return vss_survey.run(p.parse_args(argv))


def test_cli_run_on_the_fixture(tmp_path, capsys):
    out = tmp_path / "survey.json"
    assert _cli([str(SURVEY), "--noise-free", "--method", "greedy", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "object 1: plate = deck" in text and "metrics: ari 1," in text
    doc = json.loads(out.read_text())
    assert doc["method"] == "greedy" and doc["metrics"]["ari"] == 1.0 and doc["seed"] is None
    assert len(doc["objects"]) == 6
    for o in doc["objects"]:
        for p in o["parameters"]:
            assert abs(p["value"] - p["truth"]) < 1e-6, (o["truth"], p)
    # with noise (the scene's seed): the run is reproducible and prints every object
    assert _cli([str(SURVEY), "--json", "-"]) == 0
    cap = capsys.readouterr()
    doc1 = json.loads(cap.out)
    assert "metrics: ari" in cap.err and doc1["seed"] == 0
    assert _cli([str(SURVEY), "--json", "-", "--quiet"]) == 0
    assert json.loads(capsys.readouterr().out)["metrics"] == doc1["metrics"]


def test_cli_bad_file(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("knowledge_base = 3\ncamera = []\npart = []\n")
    with pytest.raises(InputError, match="knowledge_base: must be a file name"):
        _cli([str(f)])
