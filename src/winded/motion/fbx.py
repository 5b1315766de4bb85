"""FBX motion reader (binary and ASCII, FBX 6.1-7.7) through `ufbx` (PyPI: bindings of the ufbx C
library, which is fuzzed and reads every FBX version from 3.0 to 7.7) -> `Motion`
(winded.motion.scene).

- Unit and axis system: ufbx converts the file's GlobalSettings (UnitScaleFactor, UpAxis,
  FrontAxis, CoordAxis) to metres, right-handed Y up (`target_unit_meters=1`,
  `target_axes=axes_right_handed_y_up`); the conversion sits in the root node's transform, which
  every world matrix includes.
- Skeleton: the nodes with a bone attribute (FBX LimbNode / Skeleton), or, in a file without
  any, every node but the meshes, cameras and lights (Assimp's FBX writer makes bones Null
  nodes); a joint's parent is its nearest joint ancestor.  World matrices come from ufbx's evaluation of the whole scene at each
  sampling time (`Scene.evaluate`), so pivots, pre/post rotations and every inheritance mode
  are ufbx's, not re-implemented here.
- Rest pose (offsets, and the rest that rotations are relative to): the bind pose (an FBX
  BindPose of a skinned mesh) where it has the bone, a bone it lacks placed on its parent by its
  own unanimated local transform; in a file without a bind pose, the unanimated node
  transforms (Blender writes the pose of its current frame there, not the rest).
- Takes: the animation stacks (`take` by name or '#N'; several stacks and no take: the error
  lists them).  Sampled at the file's frame rate (GlobalSettings TimeMode / CustomFrameRate,
  snapped to the whole or NTSC rate within 0.01 %: exporters store it as float32) from the
  stack's start to its end, or at `sample_fps`.

The ufbx 0.0.5 bindings crash (segfault) on a few properties (Node.inherit_mode, iterating a
Props list) and in the garbage collector when ufbx objects outlive their scene (seen in the test
suite, long after a read).  So the file is read in a child process (`python -m
winded.motion.fbx`, about 0.3 s of start-up): a crash there is one error line naming the file,
and no ufbx object ever lives in winded's own process.  The child reads only the properties the
tests exercise and hands back numpy arrays (.npy files in a temporary folder).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from winded.errors import InputError
from winded.motion.scene import (check_sample_fps, choose_take, joint_order, motion_from_world, snap_rate, uniform_grid,
                                 unique_names)
from winded.motion.types import Motion

# the largest FBX file read: a Mixamo character with its mesh and textures embedded is 30-80 MB;
# ignore_geometry / ignore_embedded keep ufbx from holding the meshes and images in memory
MAX_FBX_FILE_BYTES = 1 << 30
# FBX's default frame rate when the file states none (TimeMode eFrames30 is the SDK's default)
FBX_DEFAULT_FPS = 30.0


def _matrix(m) -> np.ndarray:
    """4x4 numpy matrix of a ufbx Matrix (four column Vec3s)."""
    out = np.eye(4)
    out[:3, :4] = np.array(m, dtype=np.float64).T
    return out


_NEVER_FREED = []  # the ufbx scenes the child read (see _read_scene)


def _read_scene(path: Path, take, sample_fps):
    """Everything the reader needs, as plain Python and numpy (no ufbx object escapes)."""
    import ufbx

    try:
        with open(path, "rb") as f:
            binary = f.read(18) == b"Kaydara FBX Binary"
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror or e}); expected an FBX file") from None
    # ignore_geometry saves the meshes' memory, but ufbx 0.0.5 then loses everything after the
    # first mesh of an ASCII file (Assimp's: 1 node, no stacks instead of 41 and 2), so only binary
    opts = dict(target_axes=ufbx.axes_right_handed_y_up, target_unit_meters=1.0, ignore_geometry=binary,
                ignore_embedded=True, load_external_files=False)
    try:
        scene = ufbx.load_file(str(path), **opts)
    except ufbx.UfbxError as e:
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise InputError(f"{path}: not a readable FBX file ({type(e).__name__}: {msg}); expected a binary or "
                         "ASCII FBX (6.1-7.7)") from None
    except (OSError, RuntimeError, ValueError) as e:
        raise InputError(f"{path}: cannot read FBX ({e}); expected a binary or ASCII FBX (6.1-7.7)") from None
    # the scene is never freed (no `with scene:`, and kept referenced): ufbx 0.0.5 segfaults
    # freeing some scenes (the Maya FBX 6.1 file in tests/data/fbx); this runs in a child process
    # that ends with os._exit, which frees everything
    _NEVER_FREED.append(scene)
    meta = scene.metadata
    if meta.file_format != ufbx.FileFormat.FBX:
        raise InputError(f"{path}: not an FBX file (ufbx reads it as {meta.file_format.name}); expected a "
                         "binary or ASCII FBX")
    info = {"format": "fbx", "fbx_version": int(meta.version), "fbx_ascii": bool(meta.ascii),
            "fbx_creator": str(meta.creator)}
    settings = scene.settings
    info["unit"] = "m"
    info["file_unit_m"] = float(settings.original_unit_meters)
    info["metres_per_unit"] = 1.0
    stacks = list(scene.anim_stacks)
    names = [str(s.name) for s in stacks]
    k = choose_take(names, take, path, what="animation stack")
    stack = stacks[k]
    info["take"], info["takes"] = names[k] or f"#{k}", [n or f"#{i}" for i, n in enumerate(names)]
    file_fps = float(settings.frames_per_second)
    if not (1.0 <= file_fps <= 10000.0):
        file_fps, info["fps_source"] = FBX_DEFAULT_FPS, "default"
    else:
        info["fps_source"] = "file"
        file_fps = snap_rate(file_fps)
    fps = file_fps if sample_fps is None else sample_fps
    if sample_fps is not None:
        info["fps_source"] = "override"
    info["file_fps"] = file_fps
    begin, end = float(stack.time_begin), float(stack.time_end)
    t = uniform_grid(begin, end, fps, path)
    nodes = list(scene.nodes)
    bones = [n.typed_id for n in nodes if n.bone is not None]
    info["joints_from"] = "bones"
    if not bones:  # a skeleton of Null nodes (Assimp's FBX writer, some mocap tools)
        bones = [n.typed_id for n in nodes
                 if not n.is_root and n.mesh is None and n.camera is None and n.light is None]
        info["joints_from"] = "null nodes"
    if not bones:
        raise InputError(f"{path}: no skeleton (no LimbNode, Skeleton or Null node among its {len(nodes)} nodes); "
                         "expected an animated skeleton")
    parent_of = {}
    for n in nodes:
        p = n.parent
        parent_of[n.typed_id] = None if p is None else p.typed_id
    node_names = {n.typed_id: str(n.name) for n in nodes}
    order, parents = joint_order(parent_of, set(bones))
    # rest: the bind pose (in the converted space, as ufbx gives it) where it has the bone;
    # a bone it lacks (Blender's leaf bones) sits on its parent's rest by its own unanimated
    # local transform; without any bind pose, the unanimated node transforms
    at = {j: k for k, j in enumerate(order)}
    bind_world = {}
    for pose in scene.poses:
        if not pose.is_bind_pose:
            continue
        for bp in pose.bone_poses:
            node = bp.bone_node
            if node is not None and node.typed_id in at:
                bind_world[node.typed_id] = _matrix(bp.bone_to_world)
    rest = np.empty((len(order), 4, 4))
    for k, j in enumerate(order):
        if j in bind_world:
            rest[k] = bind_world[j]
        elif bind_world and parents[k] >= 0:
            rest[k] = rest[parents[k]] @ _matrix(nodes[j].node_to_parent)
        else:
            rest[k] = _matrix(nodes[j].node_to_world)
    info["rest_pose"] = "bind pose" if bind_world else "node transforms"
    info["bind_pose_bones"] = len(bind_world)
    anim = stack.anim
    world = np.empty((t.size, len(order), 4, 4))
    world[:, :, 3] = (0.0, 0.0, 0.0, 1.0)
    for i, ti in enumerate(t.tolist()):
        with scene.evaluate(anim, ti) as ev:
            ev_nodes = ev.nodes
            world[i, :, :3, :] = [np.array(ev_nodes[j].node_to_world).T for j in order]
    del nodes, stacks, stack, anim, settings, meta
    return info, [node_names[j] for j in order], parents, t, world, rest


# ASCII FBX is scanned for its blocks in pieces of about this many bytes, cut at line ends
# (strings and comments never span lines): a few arrays of that size, whatever the file's size
ASCII_SCAN_BYTES = 8 << 20


def check_ascii_blocks(path: Path) -> None:
    """An ASCII FBX must close every block it opens.  ufbx 0.0.5 reads an ASCII file cut short
    inside its last block as complete: the Maya FBX 7.5 file of tests/data/fbx cut at 95 % of
    its length, inside Connections, read as 20 frames with the curves after the cut silently
    unconnected.  So braces are counted here, outside "strings" and ; comments (vectorized,
    line-aligned pieces), and a truncated or unbalanced file is one error line naming the line.
    Binary files (the "Kaydara FBX Binary" magic) are left to ufbx, which checks their sizes."""
    with open(path, "rb") as f:
        if f.read(18) == b"Kaydara FBX Binary":
            return
        f.seek(0)
        depth, line0, outer_line, rest = 0, 0, 0, b""
        while True:
            chunk = f.read(ASCII_SCAN_BYTES)
            data = rest + chunk
            if chunk:
                cut = data.rfind(b"\n") + 1
                if cut == 0:
                    rest = data
                    continue
                data, rest = data[:cut], data[cut:]
            else:
                rest = b""
            if data:
                depth, outer_line = _scan_blocks(path, data, depth, line0, outer_line)
                line0 += data.count(b"\n")
            if not chunk:
                break
    if depth > 0:
        raise InputError(f"{path}: the file ends inside {depth} unclosed block(s), the outermost opened at line "
                         f"{outer_line}; expected a complete ASCII FBX (truncated?)")


# the bytes that matter to the block count: '"' 34, ';' 59, newline 10, '{' 123, '}' 125
_SPECIAL = np.zeros(256, dtype=bool)
_SPECIAL[[10, 34, 59, 123, 125]] = True


def _scan_blocks(path, data: bytes, depth: int, line0: int, outer_line: int) -> tuple[int, int]:
    """Carry the block depth over `data` (whole lines); (depth after it, line where the outermost
    block still open was opened).  Works on the few bytes that matter (quotes, semicolons,
    newlines, braces), not on every byte."""
    a = np.frombuffer(data, dtype=np.uint8)
    at = np.flatnonzero(_SPECIAL[a])
    c = a[at]
    newline = c == 10
    line = np.cumsum(newline) - newline  # line index (within data) of each of them
    newlines = np.flatnonzero(newline)

    def before_in_line(mask):
        # how many `mask` bytes come before each one on its own line
        before = np.cumsum(mask) - mask
        return before - np.concatenate(([0], before[newlines] + mask[newlines]))[line]

    in_string = before_in_line(c == 34) % 2 == 1             # after an odd number of quotes
    in_comment = before_in_line((c == 59) & ~in_string) > 0  # after a ; outside a string
    live = ~in_string & ~in_comment
    step = ((c == 123) & live).astype(np.int64) - ((c == 125) & live)
    braces = np.flatnonzero(step)
    if braces.size == 0:
        return depth, outer_line
    levels = depth + np.cumsum(step[braces])
    if levels.min() < 0:
        bad = braces[int(np.argmax(levels < 0))]
        raise InputError(f"{path}: line {line0 + int(line[bad]) + 1}: '}}' closes no block; expected a "
                         "well-formed ASCII FBX")
    closed = np.flatnonzero(levels == 0)
    if levels[-1] > 0:
        # the outermost block still open: opened right after the last time the depth was 0
        if closed.size:
            outer_line = line0 + int(line[braces[closed[-1] + 1]]) + 1
        elif depth == 0:
            outer_line = line0 + int(line[braces[0]]) + 1
    return int(levels[-1]), outer_line


def load_fbx(path, *, take=None, sample_fps=None, unit=None, skip_frames=None) -> Motion:
    """Read an FBX file's animation stack into a `Motion` (metres, Y up).

    take : None (the only stack; several -> InputError listing them), a name, or '#N'
    sample_fps : None (the file's frame rate) or a sampling rate, Hz
    unit : None (the file's unit, from its GlobalSettings) or metres per unit overriding it
    skip_frames : None, a count or "auto" (as for BVH)
    Motion.info: format "fbx", fbx_version, fbx_ascii, fbx_creator, file_unit_m, take, takes,
    fps, fps_source ("file"/"default"/"override"), rest_pose ("bind pose"/"node transforms"), ...
    """
    from winded.gltfio import check_file

    fps = check_sample_fps(sample_fps)
    path = Path(path)
    check_file(path, max_bytes=MAX_FBX_FILE_BYTES, what="FBX file")
    check_ascii_blocks(path)
    info, names, parents, t, world, rest = _read_in_child(path, take, fps)
    info["fps_stated"] = "the file's frame rate gives a frame time" if info["fps_source"] != "override" \
        else "the sampling frame time"
    return motion_from_world(world, unique_names(names), parents, t, path=path, info=info, rest_world=rest,
                             unit=unit, skip_frames=skip_frames)


def _read_in_child(path: Path, take, fps):
    """`_read_scene` in a child process (`python -m winded.motion.fbx`): a crash of the bindings
    is one error line naming the file, never the end of winded; the arrays come back as .npy."""
    import json
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory(prefix="winded-fbx-") as tmp:
        args = [sys.executable, "-m", "winded.motion.fbx", str(path), tmp, "" if take is None else str(take),
                "" if fps is None else repr(fps)]
        proc = subprocess.run(args, capture_output=True, text=True, stdin=subprocess.DEVNULL)
        if proc.returncode == 2 and proc.stderr.startswith("InputError: "):
            raise InputError(proc.stderr[len("InputError: "):].strip().splitlines()[0])
        if proc.returncode != 0:
            why = f"signal {-proc.returncode}" if proc.returncode < 0 else f"exit {proc.returncode}"
            last = proc.stderr.strip().splitlines()[-1][:160] if proc.stderr.strip() else ""
            raise InputError(f"{path}: the FBX reader (ufbx) failed on this file ({why}{': ' + last if last else ''}); "
                             "expected a well-formed binary or ASCII FBX (6.1-7.7)")
        meta = json.loads(Path(tmp, "meta.json").read_text(encoding="utf-8"))
        arrays = {k: np.load(Path(tmp, f"{k}.npy")) for k in ("parents", "t", "world", "rest")}
    return meta["info"], meta["names"], arrays["parents"], arrays["t"], arrays["world"], arrays["rest"]


def _child(argv: list[str]) -> int:
    import gc
    import json

    # no garbage collection in the child: ufbx 0.0.5's objects crash the collector (a Maya FBX
    # 6.1 file, tests/data/fbx, segfaulted in a collection during `with scene:`); the child
    # reads one file and exits, so nothing needs collecting
    gc.disable()
    path, out, take, fps = argv
    try:
        info, names, parents, t, world, rest = _read_scene(Path(path), take or None, float(fps) if fps else None)
    except InputError as e:
        print(f"InputError: {e}", file=sys.stderr)
        return 2
    for k, v in (("parents", parents), ("t", t), ("world", world), ("rest", rest)):
        np.save(Path(out, f"{k}.npy"), v)
    Path(out, "meta.json").write_text(json.dumps({"info": info, "names": names}), encoding="utf-8")
    sys.stdout.flush()
    os._exit(0)  # skip the interpreter's teardown of ufbx objects (where the bindings crash)


if __name__ == "__main__":
    import os
    import sys

    sys.exit(_child(sys.argv[1:]))
