"""Measuring a CAD part in images: edge and segment features (:mod:`lp.image.features`), initial
values (:mod:`lp.image.initial`), moving-edge association (:mod:`lp.image.association`), photometry
(:mod:`lp.image.photometry`) and the coarse-to-fine measuring loop (:mod:`lp.image.measure`).
docs/tutorial-measure.md."""
