"""Do the points' weights depend on the noise that moved them? Offsets and σ at the true values.

Renders the sphere (or the cylinder) of lp.sim.cases (those of tests/test_measure.py) K times per view with fresh noise,
searches it at the truth (range 4 px) and corrects it by the fitted photometry's synthesis as
``lp measure`` does (4 noisy copies, the background test). Per view and feature it prints the mean
offset of the found points from the true curve (px, along the model's normal) unweighted and
weighted by 1/σ², and the correlation of offset and weight, for two σ: the one propagated through
the photograph's own noisy response (what the search returns) and the one through the synthetic,
noise-free response (what ``lp measure`` uses with a synthesis; docs/photometry.md).

    .venv/bin/python benchmarks/point_weights.py sphere 1.0 3.0 12

About 4 s a realisation and view.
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


def _line(name, e, s):
    w = 1.0 / s**2
    return (f"{name} mean {e.mean():+.4f} ± {e.std(ddof=1) / np.sqrt(len(e)):.4f}, weighted "
            f"{np.sum(w * e) / np.sum(w):+.4f}, corr(offset, 1/σ²) {np.corrcoef(e, w)[0, 1]:+.3f}, "
            f"σ {s.min():.3f}-{s.max():.3f} (median {np.median(s):.3f})")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scene", choices=("sphere", "cylinder"), help="a scene of tests/test_measure.py")
    p.add_argument("blur", type=float, help="blur σ (px)")
    p.add_argument("noise", type=float, help="noise σ (gray levels)")
    p.add_argument("realisations", type=int, help="noise realisations per view")
    args = p.parse_args(argv)
    part, cams = cases.scene_of(args.scene)
    _, truth = part.variables()
    feats = extend_features(cad.identify_edges(part, truth, strict=False).features, 0.1)
    opt = AssociationOptions(range_px=4.0)
    E, S_photo, S_syn = {}, {}, {}
    for ci, cam in enumerate(cams):
        vis = visible(part, feats, cam, opt.spacing, truth, True)
        for k in range(args.realisations):
            img = render(part, cam, "shaded", values=truth, blur_px=args.blur, noise_gray=args.noise,
                         background=cases.BACKGROUND, seed=[2000 + k, ci]).image
            ev = ImageEvidence(img, opt.sigma, opt.edge_model)
            a = associate(ev, cam, part, truth, feats, opt, name=cam.name, visibility=vis)
            photo = {tr.key: tr.sigma_px.copy() for tr in a.tracks}
            correct_by_synthesis(a, FittedShading(part, {cam.name: img})(cam, truth), ev, opt,
                                  background_tolerance=0.5, noisy_copies=4)
            for tr in a.tracks:
                if not tr.found.any():
                    continue
                key = (cam.name, tr.label[:40])
                E.setdefault(key, []).append(normal_offsets(tr, cam, [truth[v] for v in tr.curve.vars],
                                                            tr.q[tr.found]))
                S_photo.setdefault(key, []).append(photo[tr.key][tr.found])
                S_syn.setdefault(key, []).append(tr.sigma_px[tr.found])
    print(f"{args.scene}: blur {args.blur:g} px, noise {args.noise:g}, {args.realisations} realisations per view")
    for key in E:
        e = np.concatenate(E[key])
        print(f"{key[0]} {key[1]} ({len(e)} points)")
        print("  " + _line("σ of the noisy response:    ", e, np.concatenate(S_photo[key])))
        print("  " + _line("σ of the synthetic response:", e, np.concatenate(S_syn[key])))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
