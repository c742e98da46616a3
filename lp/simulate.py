"""Synthetic-data generators (inside the package, as mrcal does): cameras around a target and
noisy image points sampled on curves, deterministic from a numpy Generator.
"""
from __future__ import annotations

import numpy as np

from .camera import Camera, Intrinsics, Pose
from .curves import Curve
from .rotations import exp_so3
from .variables import PoseVar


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
    p = curve.points(curve_values, t)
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
