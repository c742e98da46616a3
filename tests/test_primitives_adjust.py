"""Adjusting the primitives' shape and pose from their edges, intersection curves and outlines in
two simulated views (cameras fixed), with the seed's sizes (seed 002, Tables 4-11).

Noise-free data recover every presented parameter to 1e-9 (relative to max(|value|, object size) for
lengths, to max(|value|, 1) for angles in degrees and ratios);
with 0.3 px noise every parameter ends within 4σ of the truth; and the rank check of the solver
(solve raises UndeterminedError otherwise) finds nothing undetermined.
"""
import numpy as np
import pytest

import lp.primitives as P
from lp.errors import UndeterminedError
from lp.kernels import present_function
from lp.observations import CurvePoints
from lp.problem import Problem, SolveOptions
from lp.sim.curves import camera_variables, sample_curve, stereo_cameras

from stats import assert_sigma0, assert_z_within

SIGMA = 0.3


def _perturb(var, value, rng, size, keep=()):
    """A random tangent step: 1% of the object size for lengths, ~1° for angles, 0.01 for ratios;
    none for the components named in ``keep`` (held fixed)."""
    d = np.zeros(var.tangent_dim)
    for i, unit in enumerate(var.tangent_units):
        if var.tangent_names[i] in keep:
            continue
        s = 0.01 * size if unit == "mm" else (0.02 if unit == "rad" else 0.01)
        d[i] = s * rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 1.0)
    return var.retract(value, d)


def _observations(cams, views, curves, truth, n, sigma, rng):
    obs = []
    for cam, view in zip(cams, views):
        for c in curves:
            vals = [truth[v] for v in c.vars]
            tr = c.t_range(vals, cam.pose.C_world) if c.view_dependent else c.t_range(vals)
            q, _ = sample_curve(cam, c, vals, n, sigma, rng, tr)
            assert len(q) > 0.9 * n, f"{c.name} leaves the image of {cam.name}"
            obs.append(CurvePoints(view, c, q, sigma if sigma > 0 else 1.0))
    return obs


def adjust(scene, sigma, seed, fixed=()):
    """Simulate, perturb the part's variables, adjust; returns (solution, {var: (names, truth, est, σ)})."""
    cams, curves, truth_vals, size = scene
    rng = np.random.default_rng(seed)
    views, truth = camera_variables(cams)
    truth.update(truth_vals)
    obs = _observations(cams, views, curves, truth, 100, sigma, rng)
    init = truth.copy()
    held = {var: names for var, names in fixed}
    for var in truth_vals:
        init[var] = _perturb(var, truth[var], rng, size, held.get(var, ()))
    cam_fixed = [v.intrinsics for v in views] + [v.pose for v in views]
    # noise-free: iterate to round-off (the default xtol stops at 1e-3 σ-units steps)
    opts = SolveOptions(xtol=1e-10) if sigma == 0 else SolveOptions()
    sol = Problem(obs, fixed=cam_fixed + list(fixed)).analyze().solve(init, opts)
    assert sol.converged, sol.message
    out = {}
    for var in truth_vals:
        names, units, est, C, _ = sol.presented(var)
        ref = np.asarray(present_function(var, var.chart(sol.values[var]))(truth[var])[0]).reshape(-1)
        # relative errors: lengths relative to max(|value|, object size), the others to max(|value|, 1)
        floor = np.array([size if u == "mm" else 1.0 for u in units])
        rel = np.abs(est - ref) / np.maximum(np.abs(ref), floor)
        out[var] = (names, ref, est, np.sqrt(np.diag(C)), rel)
    return sol, out


# ---------------------------------------------------------------------------------------------
# scenes (seed sizes; cameras 1.5-6 m away, the object filling most of a 1024² image)


def _cube():
    box = P.BoxVar("cube")
    # turned 30° about z and slightly tilted: no edge parallel to the stereo baseline
    v = P.BoxVar.value_from_angles([0, 0, 0], 3, 4, 30, 1000, 1000, 1000)
    return stereo_cameras([0, 0, 500], 5000, 30, 2000, 1024, 1024), box.edges(), {box: v}, 1000


def _cylinder():
    cyl = P.CylinderVar("cylinder")
    v = P.CylinderVar.value_from([0, 0, 0], [0.05, 0.03, 1], 600, 800)
    return stereo_cameras([0, 0, 400], 5000, 30, 2000, 1024, 1024), cyl.edges() + cyl.outlines(), {cyl: v}, 1000


def _frustum():
    fru = P.FrustumVar("frustum")  # Table 11: up radius 100, down radius 200, height 300
    v = P.FrustumVar.value_from([0, 0, 0], [0.05, -0.03, 1], 200, 100, 300)
    return stereo_cameras([0, 0, 150], 1500, 30, 2000, 1024, 1024), fru.edges() + fru.outlines(), {fru: v}, 300


def _sphere():
    sph = P.SphereVar("sphere")
    return stereo_cameras([0, 0, 0], 5000, 30, 1500, 1024, 1024), sph.outlines(), {sph: P.SphereVar.value_from([0, 0, 0], 800)}, 1000


def _spheroid():
    spd = P.SpheroidVar("spheroid")
    v = P.SpheroidVar.value_from([0, 0, 0], [0.2, 0.1, 1], 1200, 1000)
    return stereo_cameras([0, 0, 0], 6000, 30, 1500, 1024, 1024), spd.outlines(), {spd: v}, 1000


def _ellipsoid(n_views=2):
    ell = P.EllipsoidVar("ellipsoid")
    v = P.EllipsoidVar.value_from_angles([0, 0, 0], 10, 20, 30, 1200, 400, 1000)  # Table 7
    cams = stereo_cameras([0, 0, 0], 6000, 30, 1500, 1024, 1024)
    if n_views == 3:
        cams += stereo_cameras([0, 0, 0], 6000, 100, 1500, 1024, 1024, elevation_deg=70, names=("top", "x"))[:1]
    return cams, ell.outlines(), {ell: v}, 1000


def _plane_cylinder():
    pc = P.PlaneCylinderVar("plane-cylinder")  # Table 8: R 800, A' -0.5, B' -0.5, D' 1000
    v = P.PlaneCylinderVar.value_from([0, 0, 0], [0, 0, 1], 800, -0.5, -0.5, 1000)
    # seen from 60° elevation: from 30° the cut plane (normal (0.5, 0.5, 1)) is almost edge-on
    return stereo_cameras([0, 0, 1000], 6000, 30, 1500, 1024, 1024, elevation_deg=60), [pc.curve()], {pc: v}, 1000


def _plane_sphere():
    sph, pla = P.SphereVar("sphere"), P.PlaneVar("cut")
    vals = {sph: P.SphereVar.value_from([0, 0, 0], 800), pla: P.PlaneVar.value_from([0, 0, 400], [0.1, 0.05, 1])}
    curves = [P.PlaneSphereCircle(pla.surface(), sph.surface("sphere"))] + sph.outlines()
    return stereo_cameras([0, 0, 0], 5000, 30, 1500, 1024, 1024), curves, vals, 1000


def _sphere_sphere():
    s1, s2 = P.SphereVar("big sphere"), P.SphereVar("small sphere")
    vals = {s1: P.SphereVar.value_from([0, 0, 0], 800), s2: P.SphereVar.value_from([500, 200, 600], 400)}
    curves = [P.SphereSphereCircle(s1.surface("sphere"), s2.surface("sphere"))] + s1.outlines() + s2.outlines()
    return stereo_cameras([0, 0, 200], 5000, 30, 1500, 1024, 1024), curves, vals, 1000


def _cylinder_cylinder():
    cc = P.CylinderCylinderVar("tee")  # Table 10: big radius 600, small radius 450, height offset 0
    v = P.CylinderCylinderVar.value_from(P.rotation_from_angles(5, 3, 20), [0, 0, 0], 600, 450, 0.0)
    return stereo_cameras([0, 0, 0], 5000, 30, 1500, 1024, 1024), cc.curves(), {cc: v}, 1000


def _plane_cone():
    fru, pla = P.FrustumVar("frustum"), P.PlaneVar("cut")
    vals = {fru: P.FrustumVar.value_from([0, 0, 0], [0.05, -0.03, 1], 200, 100, 300),
            pla: P.PlaneVar.value_from([0, 0, 150], [0.3, 0.2, 1])}
    curves = fru.edges() + fru.outlines() + [P.PlaneConeCurve(pla.surface(), fru.surface("side"))]
    return stereo_cameras([0, 0, 150], 1500, 30, 2000, 1024, 1024), curves, vals, 300


def _ellipse():
    el = P.EllipseVar("ellipse")
    v = P.EllipseVar.value_from([0, 0, 0], [0.1, 0.2, 1], [1, 0.3, 0], 800, 500)
    return stereo_cameras([0, 0, 0], 5000, 30, 1500, 1024, 1024), [P.EllipseCurve(el)], {el: v}, 1000


SCENES = {
    "cube (box edges)": _cube,
    "cylinder (rims + outlines)": _cylinder,
    "frustum (rims + outlines)": _frustum,
    "sphere (outline)": _sphere,
    "spheroid (outline)": _spheroid,
    "ellipsoid (outline, 3 views)": lambda: _ellipsoid(3),
    "plane-cylinder (eq. 31)": _plane_cylinder,
    "plane-sphere (circle + outline)": _plane_sphere,
    "sphere-sphere (circle + outlines)": _sphere_sphere,
    "cylinder-cylinder perpendicular": _cylinder_cylinder,
    "plane-cone (section + frustum)": _plane_cone,
    "ellipse": _ellipse,
}


@pytest.mark.parametrize("name", list(SCENES))
def test_noise_free_recovers_every_parameter(name):
    sol, out = adjust(SCENES[name](), 0.0, seed=1)
    assert sol.cost < 1e-12
    for var, (names, ref, est, sig, rel) in out.items():
        assert rel.max() < 1e-9, (var.label, dict(zip(names, rel)))


@pytest.mark.parametrize("name", list(SCENES))
def test_noisy_within_four_sigma(name):
    sol, out = adjust(SCENES[name](), SIGMA, seed=2)
    # σ0 ≈ 1, the weights are right: false-failure probability 4e-6 (χ²(dof) band)
    assert_sigma0(np.sqrt(sol.cost / sol.analyzed.dof), sol.analyzed.dof, 4e-6, context=name)
    z = {}
    for var, (names, ref, est, sig, rel) in out.items():
        assert np.all(np.isfinite(sig)) and np.all(sig > 0)
        z.update({f"{var.label} {n}": e for n, e in zip(names, (est - ref) / sig)})
    # false-failure probability 4e-6 for an honest estimator (Šidák over every free parameter)
    assert_z_within(z, 4e-6, name)


def test_ellipsoid_from_two_outlines_is_a_one_parameter_family():
    """Two outlines of a tri-axial ellipsoid give 2 × 5 − 2 = 8 conditions (the epipolar tangents of
    the two conics must agree) for its 9 parameters: the rank check names the one free direction."""
    with pytest.raises(UndeterminedError) as exc:
        adjust(_ellipsoid(2), 0.0, seed=1)
    assert len(exc.value.sentences) == 1
    assert "ellipsoid 'ellipsoid'" in exc.value.sentences[0]


def test_ellipsoid_two_views_with_known_orientation():
    """The seed's set-up (model frame = the ellipsoid's frame, Table 7): orientation held, the centre and
    A, B, C from a stereo pair."""
    scene = _ellipsoid(2)
    ell = next(iter(scene[2]))
    fixed = [(ell, ("rot_x", "rot_y", "rot_z"))]
    sol, out = adjust(scene, 0.0, seed=1, fixed=fixed)
    names, ref, est, _, rel = out[ell]
    assert rel.max() < 1e-9
    sol, out = adjust(scene, SIGMA, seed=2, fixed=fixed)
    names, ref, est, sig, rel = out[ell]
    free = [i for i, n in enumerate(names) if n not in ("phi", "omega", "kappa")]
    # false-failure probability 4e-6 for an honest estimator (Šidák over the free parameters)
    assert_z_within({names[i]: (est[i] - ref[i]) / sig[i] for i in free}, 4e-6)


def test_plane_sphere_circle_alone_leaves_the_sphere_free():
    """The circle alone (6 numbers) cannot give the plane and the sphere (7): the rank check says so."""
    cams, curves, vals, size = _plane_sphere()
    with pytest.raises(UndeterminedError) as exc:
        adjust((cams, curves[:1], vals, size), 0.0, seed=1)
    assert len(exc.value.sentences) == 1 and "sphere 'sphere'" in exc.value.sentences[0]
