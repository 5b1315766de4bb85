"""Head meshes with ARKit-named morph targets, for the glTF export and the renders: one module per
source of heads, all returning the `Head` type (`types`).

* `procedural.procedural_head()`: the head winded builds itself.
* `load_head(path)`: a user's head, either a glTF/GLB with ARKit-named morph targets (`gltf`) or a
  folder of OBJ shapes sharing the neutral mesh's vertex order (`obj`, the ICT FaceKit layout).
"""
from __future__ import annotations

from pathlib import Path

from winded.errors import InputError
from winded.export.heads.gltf import _accessor, _gltf_blob, _load_gltf, read_gltf
from winded.export.heads.obj import ICT_MOUTH_SOCKET, ICT_VERTEX_COUNT, NEUTRAL_NAMES, OVERLAY_MATERIALS, _load_obj_folder, read_obj, read_obj_vertices
from winded.export.heads.procedural import PROCEDURAL_TARGETS, procedural_head
from winded.export.heads.types import Head, match_arkit_names, vertex_normals
__all__ = ["Head", "load_head", "match_arkit_names", "procedural_head", "read_gltf", "read_obj", "read_obj_vertices",
           "vertex_normals", "ICT_MOUTH_SOCKET", "ICT_VERTEX_COUNT", "NEUTRAL_NAMES", "OVERLAY_MATERIALS",
           "PROCEDURAL_TARGETS", "_accessor", "_gltf_blob"]


def load_head(path, *, scale: float | None = None, drop_overlays: bool = True) -> Head:
    """Load a head with ARKit morph targets.

    path : a .glb/.gltf file (targets named in mesh.extras.targetNames or primitive extras), or a
        folder of OBJ shapes (.obj or .obj.gz) sharing the neutral mesh's vertex order, the
        neutral named generic_neutral_mesh / neutral / base / basis (ICT FaceKit layout).
    scale : metres per file unit; default: glTF 1 (metres by the standard), OBJ guessed (a head
        more than 3 units across is taken to be in centimetres).
    drop_overlays : drop the ICT FaceKit transparent eye shells (OVERLAY_MATERIALS).

    Shape names are matched case-insensitively across ARKit spellings (``jawOpen``, ``JawOpen``,
    ``browDown_L``, ``eyeSquintLeft``); the two halves of an unsided ARKit shape
    (``cheekPuff_L`` + ``cheekPuff_R``) are summed.
    """
    path = Path(path)
    if path.is_dir():
        return _load_obj_folder(path, scale=scale, drop_overlays=drop_overlays)
    if not path.exists():
        raise InputError(f"{path}: no such file or folder; expected a .glb/.gltf head or a folder of OBJ shapes")
    if path.suffix.lower() in (".glb", ".gltf"):
        return _load_gltf(path, scale=scale)
    raise InputError(f"{path}: unknown head type {path.suffix!r}; expected a .glb/.gltf file or a folder of OBJ shapes")
