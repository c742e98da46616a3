"""Synthetic-data generators (inside the package, as mrcal does): cameras around a target and
noisy image points sampled on curves, deterministic from a numpy Generator.
"""
from __future__ import annotations

import numpy as np

from lp.camera import Camera, Intrinsics, Pose
from lp.curves import Curve
from lp.rotations import exp_so3
from lp.variables import PoseVar

__all__ = [
    "stereo_cameras", "camera_variables", "curve_observations", "lines_and_circles", "sample_curve",
    "perturb_pose_value", "perturb_values",
]


def stereo_cameras(target, distance: float, convergence_deg: float, f_px: float, width: int, height: int,
                   up=(0.0, 0.0, 1.0), elevation_deg: float = 30.0, names=("left", "right")) -> list:
    """Two cameras at ``distance`` from ``target``, ``convergence_deg`` apart in azimuth, both looking
    at it from ``elevation_deg`` above the horizontal plane of ``up``. Principal point at the centre."""
    target = np.asarray(target, float)
    cams = []
    el = np.radians(elevation_deg)
    for k, az in enumerate((-0.5 * convergence_deg, 0.5 * convergence_deg)):
        a = np.radians(az - 90.0)
        C = target + distance * np.array([np.cos(el) * np.cos(a), np.cos(el) * np.sin(a), np.sin(el)])
        intr = Intrinsics(fx=f_px, fy=f_px, cx=(width - 1) / 2, cy=(height - 1) / 2, width=width, height=height)
        cams.append(Camera(intr, Pose.look_at(C, target, up), name=names[k]))
    return cams


def sample_curve(camera: Camera, curve: Curve, curve_values: list, n: int, sigma: float,
                 rng: np.random.Generator, t_range=(0.0, 2 * np.pi), margin_px: float = 0.0):
    """``n`` image points of a curve: t uniform in ``t_range``, projected, Gaussian noise σ px added.

    Points outside the image (when its size is known) or behind the camera are dropped, so fewer
    than n may come back. Returns (q (m,2), t_true (m,)).
    """
    t = rng.uniform(t_range[0], t_range[1], size=n)
    p = curve.points(curve_values, t, camera.pose.C_world)
    z = camera.pose.to_cam(p)[:, 2]
    q = camera.project(p)
    keep = z > 0
    w, h = camera.intrinsics.width, camera.intrinsics.height
    if w and h:
        keep &= (q[:, 0] >= -0.5 + margin_px) & (q[:, 0] <= w - 0.5 - margin_px)
        keep &= (q[:, 1] >= -0.5 + margin_px) & (q[:, 1] <= h - 0.5 - margin_px)
    q = q[keep] + rng.normal(0.0, sigma, size=(int(keep.sum()), 2))
    return q, t[keep]


def perturb_pose_value(value: np.ndarray, rng: np.random.Generator, angle_deg: float, shift: float) -> np.ndarray:
    """A PoseVar value rotated by ``angle_deg`` about a random axis and shifted by ``shift`` in a random direction."""
    R, C = PoseVar.split(value)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    return PoseVar.value_from(exp_so3(np.radians(angle_deg) * axis) @ R, C + shift * d)


def random_rotation_about(R: np.ndarray, rng: np.random.Generator, angle_deg: float) -> np.ndarray:
    """``R`` turned by ``angle_deg`` about a random axis (world frame)."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return exp_so3(np.radians(angle_deg) * axis) @ R


def camera_variables(cameras) -> tuple[list, "Values"]:
    """A View (own IntrinsicsVar and PoseVar) per camera, and Values holding the cameras' parameters."""
    from lp.observations import View
    from lp.variables import IntrinsicsVar, Values

    views, vals = [], Values()
    for cam in cameras:
        iv, pv = IntrinsicsVar(cam.name), PoseVar(cam.name)
        vals[iv] = IntrinsicsVar.value_from(cam.intrinsics)
        vals[pv] = PoseVar.value_from_pose(cam.pose)
        views.append(View(cam.name, iv, pv, cam.intrinsics.width, cam.intrinsics.height))
    return views, vals


def curve_observations(cameras, views, curves, truth, n: int, sigma: float, rng: np.random.Generator,
                       t_ranges=None) -> list:
    """CurvePoints of every curve in every view: ``n`` points each, sampled from the true values.

    ``t_ranges`` maps a curve to its (t_min, t_max); default (0, 2π) (circles).
    """
    from lp.observations import CurvePoints

    obs = []
    for cam, view in zip(cameras, views):
        for curve in curves:
            tr = (t_ranges or {}).get(curve, (0.0, 2 * np.pi))
            q, _ = sample_curve(cam, curve, [truth[v] for v in curve.vars], n, sigma, rng, tr)
            obs.append(CurvePoints(view, curve, q, sigma if sigma > 0 else 1.0))  # noise-free data: unit weights
    return obs


def lines_and_circles(rng: np.random.Generator, sigma: float = 0.3, n: int = 100, distance: float = 600.0):
    """A small synthetic part seen by a stereo pair: the four edges of a 100 x 80 mm rectangle (turned 30°) and two
    circles (r 30 at z = 0, r 20 at z = 40 with a 5° tilt). Returns (cameras, views, curves, truth, obs).
    """
    from lp.curves import CircleCurve, LineCurve
    from lp.variables import CircleVar, LineVar

    cameras = stereo_cameras([0, 0, 20], distance, 30.0, 1600.0, 1024, 1024)
    views, truth = camera_variables(cameras)
    curves, t_ranges = [], {}
    # turned 30° about z so that no edge is parallel to the stereo baseline (such a line is not
    # determined by two views: it lies in an epipolar plane)
    corners = np.array([[-50, -40, 0], [50, -40, 0], [50, 40, 0], [-50, 40, 0]], float)
    c30, s30 = np.cos(np.radians(30)), np.sin(np.radians(30))
    corners = corners @ np.array([[c30, s30, 0], [-s30, c30, 0], [0, 0, 1]])
    for i in range(4):
        a, b = corners[i], corners[(i + 1) % 4]
        var = LineVar(f"edge{i + 1}")
        truth[var] = LineVar.value_from(0.5 * (a + b), b - a)
        c = LineCurve(var)
        half = 0.5 * np.linalg.norm(b - a)
        t_ranges[c] = (-half, half)
        curves.append(c)
    for name, center, normal, r in (("hole", [0, 0, 0], [0, 0, 1], 30.0),
                                    ("boss", [20, 10, 40], [np.sin(np.radians(5)), 0, np.cos(np.radians(5))], 20.0)):
        var = CircleVar(name)
        truth[var] = CircleVar.value_from(center, normal, r)
        curves.append(CircleCurve(var))
    obs = curve_observations(cameras, views, curves, truth, n, sigma, rng, t_ranges)
    return cameras, views, curves, truth, obs


def perturb_values(values, variables, rng: np.random.Generator, scale: float = 1.0):
    """A copy of ``values`` with each listed variable moved by a random tangent step.

    The step is ``scale`` × (1 mm for lengths, 1° for angles, 1% for radii) per component.
    """
    out = values.copy()
    for var in variables:
        step = np.zeros(var.tangent_dim)
        for i, (name, unit) in enumerate(zip(var.tangent_names, var.tangent_units)):
            size = np.radians(1.0) if unit == "rad" else (0.01 * values[var][var.additive[i]] if name == "radius" else 1.0)
            step[i] = scale * size * rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 1.0)
        out[var] = var.retract(values[var], step)
    return out
