"""Scene files: reading a scene (TOML or YAML) into cameras, curves, CSG parts, observations and
options, and writing one (docs/scene-format.md).

The public face is :func:`load_scene` (a file -> :class:`Scene`) and :func:`scene_from_dict`; the
sections are read by the modules of this package, one per job.
"""
from __future__ import annotations

from lp.scene.sections import Scene, load_scene, scene_from_dict

__all__ = ["Scene", "load_scene", "scene_from_dict"]
