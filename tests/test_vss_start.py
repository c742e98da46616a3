"""lp.vss.start: the pose and dimensions of a variable-dimension polyhedron from world vertices."""
import numpy as np
import pytest

from lp.errors import InputError, ProblemError
from lp.primitives.polyhedra import PolyhedronVar
from lp.rotations import Rx, Rz, exp_so3
from lp.vss.start import fit_polyhedron, polyhedron_start


def seed_models() -> dict:
    """The models of seed 000 §2.8 by name (the one place that says where they come from: if they
    move to a knowledge-base file, only this line changes)."""
    from lp.experiments.breuers import OBJECTS

    return {name: o.model for name, o in OBJECTS.items()}


MODELS = seed_models()


def true_value(poly, seed=0):
    """A pose and dimensions away from the design: heading 0.7 rad (and a tilt for the free pose),
    moved, dimensions 0.8-1.3 × design."""
    m = poly.model
    d = np.asarray(m.design) * np.linspace(0.8, 1.3, m.n_dims)
    if poly.pose == "ground":
        return poly.value_from(Rz(0.7), (120.0, -45.0, 0.0), d)
    return poly.value_from(exp_so3([0.3, -0.2, 1.0]), (120.0, -45.0, 35.0), d)


CASES = [("cube", "ground"), ("cube", "free"), ("t-stiffener", "ground"), ("t-stiffener", "free"), ("strut", "ground")]


def tangent_jacobian(poly, value, idx, h=1e-5):
    """∂(vertices idx)/∂tangent by central differences through the var's retract (independent of the
    module's analytic Jacobian)."""
    J = np.zeros((3 * len(idx), poly.tangent_dim))
    for i in range(poly.tangent_dim):
        d = np.zeros(poly.tangent_dim)
        d[i] = h
        J[:, i] = (poly.vertices(poly.retract(value, d))[idx] - poly.vertices(poly.retract(value, -d))[idx]).reshape(-1) / (2 * h)
    return J


@pytest.mark.parametrize("name, pose", CASES)
def test_exact_recovery_from_all_true_vertices(name, pose):
    poly = PolyhedronVar(name, model=MODELS[name], pose=pose)
    tv = true_value(poly)
    V = poly.vertices(tv)
    fit = fit_polyhedron(poly, {i + 1: V[i] for i in range(len(V))})
    assert fit.undetermined == () and fit.vertices == tuple(range(1, len(V) + 1))
    np.testing.assert_allclose(poly.vertices(fit.value), V, atol=1e-9)
    np.testing.assert_allclose(fit.value[12:], tv[12:], atol=1e-9)
    np.testing.assert_allclose(fit.value[:12], tv[:12], atol=1e-9)
    assert fit.rms_mm < 1e-9


@pytest.mark.parametrize("name, pose, subset", [
    ("cube", "ground", (4, 5, 6, 3, 2)),  # v4-v5 length, v3-v2 width, v4-v3 height
    ("cube", "free", (1, 3, 5, 6)),
    ("t-stiffener", "ground", (1, 2, 4, 5, 6)),  # no v3, v7, v8
    ("t-stiffener", "free", (1, 2, 3, 5, 7)),
    ("strut", "ground", (1, 2, 3)),
])
def test_exact_recovery_from_a_subset(name, pose, subset):
    poly = PolyhedronVar(name, model=MODELS[name], pose=pose)
    tv = true_value(poly)
    V = poly.vertices(tv)
    fit = fit_polyhedron(poly, {k: V[k - 1] for k in subset})
    assert fit.undetermined == ()
    np.testing.assert_allclose(poly.vertices(fit.value), V, atol=1e-8)


def test_a_dimension_no_given_vertex_depends_on_is_kept_at_design_and_reported():
    # the side face x = 0 of the cube (v1..v4) says nothing about its length
    poly = PolyhedronVar("cube", model=MODELS["cube"], pose="ground")
    tv = true_value(poly)
    V = poly.vertices(tv)
    fit = fit_polyhedron(poly, {k: V[k - 1] for k in (1, 2, 3, 4)})
    assert fit.undetermined == ("length",)
    assert fit.value[12] == MODELS["cube"].design[0]
    np.testing.assert_allclose(poly.vertices(fit.value)[:4], V[:4], atol=1e-8)
    np.testing.assert_allclose(fit.value[13:], tv[13:], atol=1e-8)
    # a base value stands for it
    base = poly.value_from(dims=(777.0, 1.0, 1.0))
    assert fit_polyhedron(poly, {k: V[k - 1] for k in (1, 2, 3, 4)}, base=base).value[12] == 777.0


@pytest.mark.parametrize("name, pose", CASES)
def test_noisy_vertices_give_the_least_squares_fit(name, pose):
    poly = PolyhedronVar(name, model=MODELS[name], pose=pose)
    tv = true_value(poly)
    V = poly.vertices(tv)
    rng = np.random.default_rng(7)
    noisy = V + rng.normal(0.0, 5.0, V.shape)
    idx = np.arange(len(V))
    fit = fit_polyhedron(poly, {i + 1: noisy[i] for i in idx})
    r = (noisy - poly.vertices(fit.value)).reshape(-1)
    np.testing.assert_allclose(fit.residuals.reshape(-1), r, atol=1e-12)
    # residual orthogonality: Jᵀ r = 0 (against |J| |r|)
    J = tangent_jacobian(poly, fit.value, idx)
    g = J.T @ r
    assert np.all(np.abs(g) < 1e-7 * np.linalg.norm(J, axis=0) * np.linalg.norm(r)), g
    # and it is a minimum: every small tangent move raises the cost
    cost = r @ r
    for i in range(poly.tangent_dim):
        for s in (-1e-3, 1e-3):
            d = np.zeros(poly.tangent_dim)
            d[i] = s
            rr = (noisy - poly.vertices(poly.retract(fit.value, d))).reshape(-1)
            assert rr @ rr > cost
    # the residual of 5 mm noise is of that size (not a distant local minimum)
    assert fit.rms_mm < 5.0 * np.sqrt(3) * 1.5


def test_a_far_heading_is_found():
    # the design shape's Kabsch rotation gets the heading right even 170° away
    poly = PolyhedronVar("t-stiffener", model=MODELS["t-stiffener"], pose="ground")
    tv = poly.value_from(Rz(np.radians(170.0)), (-800.0, 300.0, 0.0), (2200.0, 1400.0, 180.0, 330.0))
    V = poly.vertices(tv)
    np.testing.assert_allclose(poly.vertices(polyhedron_start(poly, {i + 1: V[i] for i in range(8)})), V, atol=1e-8)


def test_ground_pose_keeps_the_base_tilt_and_height():
    poly = PolyhedronVar("cube", model=MODELS["cube"], pose="ground")
    base = poly.value_from(Rx(0.2), (0.0, 0.0, 50.0))
    tv = poly.retract(base, np.r_[300.0, -200.0, 0.6, 100.0, -50.0, 20.0])
    V = poly.vertices(tv)
    fit = fit_polyhedron(poly, {i + 1: V[i] for i in range(8)}, base=base)
    np.testing.assert_allclose(poly.vertices(fit.value), V, atol=1e-8)
    assert fit.value[11] == 50.0


def test_too_few_or_degenerate_vertices_are_problem_errors():
    poly = PolyhedronVar("cube", model=MODELS["cube"], pose="free")
    V = poly.vertices(true_value(poly))
    with pytest.raises(ProblemError, match="2 vertices determine no pose; at least 3 non-collinear"):
        fit_polyhedron(poly, {1: V[0], 2: V[1]})
    # v4, v5 and a point on their line: collinear
    with pytest.raises(ProblemError, match="collinear"):
        fit_polyhedron(poly, {4: V[3], 5: V[4], 6: 0.5 * (V[3] + V[4])})
    # the free pose of a flat strut: turning it about its bottom edge is the same as changing its run
    # and height, so all four vertices leave that rotation undetermined
    strut = PolyhedronVar("strut", model=MODELS["strut"], pose="free")
    W = strut.vertices(true_value(strut))
    with pytest.raises(ProblemError, match="not determined"):
        fit_polyhedron(strut, {i + 1: W[i] for i in range(4)})
    with pytest.raises(InputError, match="vertex 9: not a vertex of cube"):
        fit_polyhedron(poly, {1: V[0], 2: V[1], 9: V[2]})
    with pytest.raises(InputError, match="vertex 2: expected three finite"):
        fit_polyhedron(poly, {1: V[0], 2: (np.nan, 0, 0), 3: V[2]})
