"""Scene files: reading a scene (TOML or YAML) into cameras, curves, CSG parts, observations and
options, and writing one (docs/scene-format.md).

The public face: :func:`load_scene` (a file -> :class:`Scene`) and :func:`scene_from_dict`;
:func:`load_cameras` and :func:`load_part`, the ``[cameras]`` or one ``[parts.NAME]`` of a file
alone. The sections are read by the modules of this package, one per job (docs/scene-format.md,
"Modules"). The names are loaded on first use (PEP 562), so that importing one module of this
package (``lp.scene.reading``, ``lp.scene.observations``) does not import all of them.
"""
from __future__ import annotations

from lp.lazy import lazy_names

#: public name -> the module of this package that defines it
_API = {
    "CameraSection": "lp.scene.cameras", "load_cameras": "lp.scene.cameras",
    "Scene": "lp.scene.model",
    "LoadedPart": "lp.scene.parts", "load_part": "lp.scene.parts",
    "load_scene": "lp.scene.sections", "scene_from_dict": "lp.scene.sections",
}

__all__ = ["Scene", "load_scene", "scene_from_dict", "load_cameras", "CameraSection", "load_part", "LoadedPart"]


__getattr__, __dir__ = lazy_names(__name__, _API, __all__)
