"""Edge-locator calibration at the true values: predicted point σ against Monte-Carlo scatter, and the
mean offset per feature (the bias figures of docs/tutorial-measure.md, "Limits").

Renders the cylinder of lp.sim.cases (that of tests/test_measure.py, the fixture's first camera, 512 px) K times with fresh
noise, searches it at the true values (range 4 px), corrects each search by the fitted photometry's
synthesis (lp.image.photometry.FittedShading), and compares every found point with the true projected
curve. Per feature it prints the median predicted σ, the median empirical σ over the realisations,
their median ratio, and the mean offset over all samples and realisations with its standard error
(sign: along the model's normal).

    .venv/bin/python benchmarks/locator_bias.py 1.0 3.0 24     # blur px, noise gray, realisations
    .venv/bin/python benchmarks/locator_bias.py 2.0 5.0 16
    .venv/bin/python benchmarks/locator_bias.py 1.0 3.0 24 --scene sphere --copies 4 --background-tolerance 0.5

About 2 s a realisation.
"""
from __future__ import annotations

import argparse

import numpy as np

from lp.image.association import AssociationOptions, ImageEvidence, associate, extend_features, visible
from lp.image.synthesis import correct_by_synthesis
from lp.image.photometry import FittedShading
from lp.sim import cases
from lp.sim.cases import normal_offsets
from lp.sim.render import render
from lp.primitives import cad


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("blur", type=float, help="blur σ (px)")
    p.add_argument("noise", type=float, help="noise σ (gray levels)")
    p.add_argument("realisations", type=int, help="noise realisations")
    p.add_argument("--scene", choices=("cylinder", "sphere", "complex"), default="cylinder",
                   help="the test scene (cylinder; complex: the Table 11 object)")
    p.add_argument("--view", type=int, default=0, help="the camera (index; default 0)")
    p.add_argument("--copies", type=int, default=0,
                   help="noisy copies of the synthesis (MeasureOptions.synthesis_noise_copies; default 0)")
    p.add_argument("--background-tolerance", type=float, default=None,
                   help="the background test (MeasureOptions.background_tolerance; default off)")
    args = p.parse_args(argv)
    part, cams = cases.scene_of(args.scene)
    _, truth = part.variables()
    feats = extend_features(cad.identify_edges(part, truth, strict=False).features, 0.1)
    opt = AssociationOptions(range_px=4.0)
    cam = cams[args.view]
    vis = visible(part, feats, cam, opt.spacing, truth, True)
    err, sig = {}, {}
    for k in range(args.realisations):
        img = render(part, cam, "shaded", values=truth, blur_px=args.blur, noise_gray=args.noise,
                     background=cases.BACKGROUND, seed=[1000 + k, args.view]).image
        ev = ImageEvidence(img, opt.sigma, opt.edge_model)
        a = associate(ev, cam, part, truth, feats, opt, name=cam.name, visibility=vis)
        correct_by_synthesis(a, FittedShading(part, {cam.name: img})(cam, truth), ev, opt,
                              background_tolerance=args.background_tolerance, noisy_copies=args.copies)
        for tr in a.tracks:
            e = np.full(len(tr.t), np.nan)
            if tr.found.any():
                e[tr.found] = normal_offsets(tr, cam, [truth[v] for v in tr.curve.vars], tr.q[tr.found])
            err.setdefault(tr.label, []).append(e)
            sig.setdefault(tr.label, []).append(np.where(tr.found, tr.sigma_px, np.nan))
    print(f"{args.scene}: blur {args.blur:g} px, noise {args.noise:g}, {args.realisations} realisations, "
          f"{args.copies} noisy copies, background tolerance {args.background_tolerance}")
    for label in err:
        e, s = np.array(err[label]), np.array(sig[label])
        ok = np.isfinite(e).sum(axis=0) >= max(2, args.realisations // 2)
        if not ok.any():
            continue
        e, s = e[:, ok], s[:, ok]
        emp = np.nanstd(e, axis=0, ddof=1)
        pred = np.sqrt(np.nanmean(s**2, axis=0))
        vals = e[np.isfinite(e)]
        print(f"{label[:40]:40s} samples {ok.sum():4d}  predicted σ {np.median(pred):.4f}  empirical σ "
              f"{np.median(emp):.4f}  ratio {np.median(emp / pred):.2f}  mean offset {vals.mean():+.4f} "
              f"± {vals.std(ddof=1) / np.sqrt(len(vals)):.4f} px")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
