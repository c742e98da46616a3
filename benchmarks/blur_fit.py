"""The blur fit of lp.image.photometry with Tukey's biweight against least squares, at the true values (the
figures of docs/photometry.md, step 4).

Renders a scene of lp.sim.cases (the rendered scenes of tests/test_measure.py, both cameras) for each seed, fits the photometry at the
true values with ``fit_shading`` (biweight, the default) and with ``tukey_c=None`` (least squares),
and prints the blur estimates and their mean ± sd.

    .venv/bin/python benchmarks/blur_fit.py cylinder 2.0 5.0 8 30 31 33 34      # scene blur noise clutter seeds...
    .venv/bin/python benchmarks/blur_fit.py sphere 2.0 5.0 8 30 31 32 33 34 35
    .venv/bin/python benchmarks/blur_fit.py cylinder 1.0 3.0 0 30 31 33

About 1 s an image.
"""
from __future__ import annotations

import argparse

import numpy as np

from lp.image.photometry import fit_shading, lambert_layers
from lp.sim import cases
from lp.sim.render import render


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scene", choices=("cylinder", "sphere", "complex"))
    p.add_argument("blur", type=float, help="blur σ (px)")
    p.add_argument("noise", type=float, help="noise σ (gray levels)")
    p.add_argument("clutter", type=int, help="background shapes per image")
    p.add_argument("seeds", type=int, nargs="+")
    args = p.parse_args(argv)
    part, cams = cases.scene_of(args.scene)
    _, truth = part.variables()
    robust, squares = [], []
    for seed in args.seeds:
        for i, c in enumerate(cams):
            img = render(part, c, "shaded", values=truth, blur_px=args.blur, noise_gray=args.noise,
                         clutter=args.clutter, background=cases.BACKGROUND, seed=[seed, i]).image
            cover, S = lambert_layers(part, c, truth)
            robust.append(fit_shading(img, cover, S).blur_px)
            squares.append(fit_shading(img, cover, S, tukey_c=None).blur_px)
            print(f"seed {seed} camera {i}: biweight {robust[-1]:.3f}  least squares {squares[-1]:.3f}", flush=True)
    r, q = np.array(robust), np.array(squares)
    print(f"{args.scene}, blur {args.blur:g}, noise {args.noise:g}, clutter {args.clutter}, {len(r)} images: "
          f"biweight {r.mean():.3f} ± {r.std():.3f} px, least squares {q.mean():.3f} ± {q.std():.3f} px, "
          f"largest difference {np.max(np.abs(r - q)):.3f} px")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
