"""Synthetic data: cameras and noisy observations of curves (:mod:`lp.sim.curves`), the visible edges
and outlines of CSG parts (:mod:`lp.sim.part`), rendered images (:mod:`lp.sim.render`) and Monte-Carlo
re-simulation of a scene's noise (:mod:`lp.sim.montecarlo`). docs/simulation.md."""
