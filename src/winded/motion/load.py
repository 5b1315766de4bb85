"""One entry point for every motion file winded reads: BVH, FBX, glTF/GLB, VRM and VRMA.

The reader is picked by the file's suffix, or, for an unknown suffix, by its first bytes (the
GLB magic "glTF", FBX's "Kaydara FBX Binary" or "; FBX" ASCII header, BVH's "HIERARCHY").
"""
from __future__ import annotations

from pathlib import Path

from winded.errors import InputError
from winded.motion.types import Motion

MOTION_SUFFIXES = (".bvh", ".fbx", ".glb", ".gltf", ".vrm", ".vrma")
_KINDS = {".bvh": "bvh", ".fbx": "fbx", ".glb": "gltf", ".gltf": "gltf", ".vrm": "gltf", ".vrma": "gltf"}


def motion_kind(path) -> str:
    """"bvh", "fbx" or "gltf" for `path` (suffix first, then content); InputError if neither."""
    path = Path(path)
    kind = _KINDS.get(path.suffix.lower())
    if kind:
        return kind
    try:
        with open(path, "rb") as f:
            head = f.read(64)
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror or e}); expected a motion file") from None
    text = head.lstrip(b"\xef\xbb\xbf \t\r\n")
    if head[:4] == b"glTF":
        return "gltf"
    if head.startswith(b"Kaydara FBX Binary") or text.startswith(b"; FBX"):
        return "fbx"
    if text[:9].upper() == b"HIERARCHY":
        return "bvh"
    if text[:1] == b"{" and b"asset" in head:
        return "gltf"
    raise InputError(f"{path}: unknown motion file type {path.suffix!r}; expected one of {', '.join(MOTION_SUFFIXES)}")


def load_motion(path, *, unit=None, fps=None, skip_frames=None, take=None, sample_fps=None) -> Motion:
    """Read any supported motion file into a `Motion` (metres, world Y up).

    unit, skip_frames : as for `load_bvh` (for FBX and glTF `unit` overrides the file's own unit)
    fps : BVH only: overrides the header's Frame Time
    take : FBX animation stack / glTF animation by name (or '#N'); None: the only one (several:
           InputError listing them).  A BVH file has one motion and ignores it.
    sample_fps : FBX and glTF: sampling rate, Hz (default: the file's frame rate / key times)
    """
    kind = motion_kind(path)
    if kind == "bvh":
        from winded.motion.bvh import load_bvh
        return load_bvh(path, unit=unit, fps=fps, skip_frames=skip_frames)
    if kind == "fbx":
        from winded.motion.fbx import load_fbx
        return load_fbx(path, take=take, sample_fps=sample_fps, unit=unit, skip_frames=skip_frames)
    from winded.motion.gltf import load_gltf_motion
    return load_gltf_motion(path, take=take, sample_fps=sample_fps, unit=unit, skip_frames=skip_frames)
