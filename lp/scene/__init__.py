"""Scene files: reading a scene (TOML or YAML) into cameras, curves, CSG parts, observations and
options, and writing one (docs/scene-format.md).

The public face: :func:`load_scene` (a file -> :class:`Scene`) and :func:`scene_from_dict`;
:func:`load_cameras` and :func:`load_part`, the ``[cameras]`` or one ``[parts.NAME]`` of a file
alone. The sections are read by the modules of this package, one per job (docs/scene-format.md,
"Modules").
"""
from __future__ import annotations

from lp.scene.cameras import CameraSection, load_cameras
from lp.scene.model import Scene
from lp.scene.parts import LoadedPart, load_part
from lp.scene.sections import load_scene, scene_from_dict

__all__ = ["Scene", "load_scene", "scene_from_dict", "load_cameras", "CameraSection", "load_part", "LoadedPart"]
