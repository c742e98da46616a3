"""Measuring a CAD part in images: edge and segment features (:mod:`lp.image.features`), initial
values (:mod:`lp.image.initial`), moving-edge association (:mod:`lp.image.association`), photometry
(:mod:`lp.image.photometry`) and the coarse-to-fine measuring loop (:mod:`lp.image.measure`) with its
holds (:mod:`lp.image.holds`), lost leaves and shared edges (:mod:`lp.image.leaves`), correction by
synthesis (:mod:`lp.image.synthesis`) and overlays (:mod:`lp.image.overlays`).
docs/tutorial-measure.md."""
