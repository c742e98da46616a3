"""Helpers shared by the tests and the benchmarks: CLI error assertions, camera rings, z-scores of
measurements, offsets of found edge points from the true curve."""


def assert_one_line_error(code, err, *fragments):
    """Exit code 2 and exactly one line 'lp: error: ...' on stderr containing every fragment."""
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("lp: error: "), err
    for f in fragments:
        assert str(f) in lines[0], (f, lines[0])
    return lines[0]


def ring_cameras(target, distance, azimuths_deg, elevation_deg, f, W, H):
    """Cameras named cam0, cam1, ... on a ring about ``target`` (mm): ``distance`` away, at the given
    azimuths and elevation (degrees), looking at it; f px, W × H px, principal point at the centre."""
    import numpy as np

    from lp.camera import Camera, Intrinsics, Pose

    out = []
    for k, az in enumerate(azimuths_deg):
        a, e = np.radians(az), np.radians(elevation_deg)
        C = np.asarray(target, float) + distance * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        intr = Intrinsics(fx=f, fy=f, cx=(W - 1) / 2, cy=(H - 1) / 2, width=W, height=H)
        out.append(Camera(intr, Pose.look_at(C, target), name=f"cam{k}"))
    return out


def z_scores(res, truth):
    """{var.param: (estimate − truth)/σ} of every free presented parameter of a measurement result
    (``res.solution``; a posteriori σ, i.e. scaled by σ0) that has a truth."""
    import numpy as np

    from lp.kernels import present_function

    sol = res.solution
    out = {}
    for v in sol.analyzed.vars:
        if v not in truth:
            continue
        names, _, p, C, _ = sol.presented(v, scale_by_sigma0=True)
        ref = np.asarray(present_function(v, v.chart(sol.values[v]))(truth[v])[0]).reshape(-1)
        sd = np.sqrt(np.clip(np.diag(C), 0, None))
        for n, a, b, s in zip(names, p, ref, sd):
            if s > 0:
                out[f"{v.name}.{n}"] = (a - b) / s
    return out


def normal_offsets(track, camera, values, q, n_dense: int = 20000):
    """Signed distance (px, along the track's normals) of points ``q`` from the curve projected at
    ``values``, by the nearest of ``n_dense`` samples of the track's t-range (± 5 %)."""
    import numpy as np

    from lp.image.association import _points

    t = track.t
    span = max(float(np.ptp(t)), 1e-9)
    dense = np.linspace(t.min() - 0.05 * span, t.max() + 0.05 * span, n_dense)
    pts = camera.project(_points(track.curve, values, dense, camera.pose.C_world))
    out = np.empty(len(q))
    for k, (qi, ni) in enumerate(zip(q, track.normal[track.found])):
        j = int(np.argmin(np.linalg.norm(pts - qi, axis=1)))
        out[k] = float(np.dot(qi - pts[j], ni))
    return out


#: A small cylinder scene (two 400 × 320 px cameras, a start 3 % / 1.5° off) for the command-line tests of
#: lp measure and lp simulate: tests/test_measure.py, tests/test_cli_hygiene.py.
SMALL_CYLINDER_SCENE = """\
title = "small cylinder"
units = "mm"

[cameras.left]
f = 700.0
width = 400
height = 320
center = [-700.0, -2600.0, 1500.0]
look_at = [0.0, 0.0, 150.0]

[cameras.right]
shared_intrinsics = "left"
center = [700.0, -2600.0, 1500.0]
look_at = [0.0, 0.0, 150.0]

[parts.cyl]
csg = "c"

[parts.cyl.primitives.c]
type = "cylinder"
radius = 300.0
height = 400.0
initial = { radius = 309.0, height = 390.0, translate = [8.0, -6.0, 5.0], rotate_deg = [1.5, -1.0, 0.0] }
"""
