"""Write the examples of ``lp vss reconstruct`` (fixtures/vss/examples/): for the cube and the
t-stiffener of seed 000's Tables 3/4 (lp.experiments.breuers), the camera file of Table 4's camera
(scene-file camera format, docs/scene-format.md: f, cx, cy, width, height, rvec, tvec) and the
noise-free visible segments of the true object (lp.primitives.polyhedra.visible_segments) as the
segments CSV of lp.vss.segments, with the model's 1-based edge numbers.

Run from the repository root: ``.venv/bin/python tools/make_vss_examples.py``; the outputs are
committed, so the command works from a fresh clone. Numbers are written with 17 significant digits
(exact round trip).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from lp.experiments.breuers import make_scene
from lp.vss.segments import Segment, write_segments

OUT = Path(__file__).resolve().parent.parent / "fixtures" / "vss" / "examples"
OBJECTS = ("cube", "t-stiffener")


def _num(x) -> str:
    return f"{float(x):.17g}"


def camera_yaml(cam, name: str) -> str:
    """The camera file text of an lp Camera (one [cameras.NAME] in YAML)."""
    I, pose = cam.intrinsics, cam.pose
    vec = lambda v: "[" + ", ".join(_num(x) for x in np.asarray(v, float)) + "]"  # noqa: E731
    return (f"# Table 4's camera of the {name} (seed 000 §2.8; lp.experiments.breuers.camera), written by\n"
            f"# tools/make_vss_examples.py\ncameras:\n  {name}:\n"
            f"    fx: {_num(I.fx)}\n    fy: {_num(I.fy)}\n    cx: {_num(I.cx)}\n    cy: {_num(I.cy)}\n"
            f"    width: {int(I.width)}\n    height: {int(I.height)}\n"
            f"    rvec: {vec(pose.rvec)}\n    tvec: {vec(pose.tvec)}\n")


def main() -> None:
    """Write ``OBJ_camera.yaml`` and ``OBJ_segments.csv`` for each object of :data:`OBJECTS`."""
    OUT.mkdir(parents=True, exist_ok=True)
    for obj in OBJECTS:
        sc = make_scene(obj)
        (OUT / f"{obj}_camera.yaml").write_text(camera_yaml(sc.camera, obj.replace("-", "_")), encoding="utf-8")
        segs = [Segment(k + 1, np.asarray(qa, float), np.asarray(qb, float)) for k, _, _, qa, qb in sc.segments]
        write_segments(OUT / f"{obj}_segments.csv", segs)
        print(f"wrote {OUT / obj}_camera.yaml and _segments.csv ({len(segs)} segments)")


if __name__ == "__main__":
    main()
