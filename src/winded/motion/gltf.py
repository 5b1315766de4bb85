"""glTF 2.0 / GLB, VRM 0.x / 1.0 and VRMA motion reader -> `Motion` (winded.motion.scene).

The document and its accessors are read with pygltflib and `winded.gltfio` (counts, offsets and
strides checked against the buffer); the animation's samplers are evaluated here with numpy,
vectorized over the sampling times, as the glTF 2.0 specification defines them (section 3.11
"Animations" and Appendix C "Interpolation"): LINEAR (spherical linear for rotations), STEP and
CUBICSPLINE (cubic Hermite with the stored in/out tangents scaled by the key interval; rotations
normalized after).  No well-kept Python library samples glTF animations (pygltflib only maps the
JSON; trimesh and pyrender ignore skins' animations), hence this module.

Which nodes are joints: the joints of every skin, plus the humanoid bones when the file names
them (VRM 1.0 `VRMC_vrm`, VRM 0.x `VRM`, VRMA `VRMC_vrm_animation` extensions: the exact bone map,
no name rule); when the file has neither skins nor a humanoid map, the animated nodes and the
nodes below them (meshes and cameras excepted).  A
joint's parent is its nearest ancestor among the joints; the world matrices include every
ancestor (an exporter's armature node, its scale or axis change).

Timing: the animation (`take`: its name or '#N') is sampled at its own key times when they are
uniform at 20 Hz or more, otherwise at 60 Hz, or at `sample_fps` when given
(winded.motion.scene.key_grid).  glTF is metres and Y up by the specification.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from winded import dsp
from winded.errors import InputError
from winded.gltfio import _accessor, _gltf_blob, _int, _node_matrix, read_gltf
from winded.motion.scene import check_sample_fps, choose_take, joint_order, key_grid, motion_from_world, unique_names
from winded.motion.types import Motion

_WIDTH = {"translation": 3, "rotation": 4, "scale": 3}
_INTERPOLATIONS = ("LINEAR", "STEP", "CUBICSPLINE")


def _slerp(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions (T, 4) along the shorter arc."""
    q0 = q0 / np.linalg.norm(q0, axis=1, keepdims=True)
    q1 = q1 / np.linalg.norm(q1, axis=1, keepdims=True)
    d = np.sum(q0 * q1, axis=1)
    q1 = np.where(d[:, None] < 0, -q1, q1)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    s = np.sin(theta)
    small = s < 1e-9
    s = np.where(small, 1.0, s)
    w0 = np.where(small, 1.0 - u, np.sin((1.0 - u) * theta) / s)
    w1 = np.where(small, u, np.sin(u * theta) / s)
    q = w0[:, None] * q0 + w1[:, None] * q1
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def sample_channel(times: np.ndarray, values: np.ndarray, interpolation: str, t: np.ndarray, *,
                   rotation: bool) -> np.ndarray:
    """Values (T, n) of one glTF sampler at times `t` (T,), held constant outside its key range.

    times : (K,) increasing key times, s
    values : (K, n) for LINEAR and STEP, (3K, n) for CUBICSPLINE (in-tangent, value, out-tangent
             per key, as stored)
    """
    k = times.size
    if interpolation == "CUBICSPLINE":
        tri = values.reshape(k, 3, -1)
        a, v, b = tri[:, 0], tri[:, 1], tri[:, 2]
    else:
        v = values
    if k == 1:
        out = np.repeat(v[:1], t.size, axis=0)
        return out / np.linalg.norm(out, axis=1, keepdims=True) if rotation else out
    i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, k - 1)
    if interpolation == "STEP":
        out = v[i]
        return out / np.linalg.norm(out, axis=1, keepdims=True) if rotation else out
    i = np.minimum(i, k - 2)
    dt = times[i + 1] - times[i]
    u = np.clip((t - times[i]) / np.where(dt > 0, dt, 1.0), 0.0, 1.0)
    if interpolation == "LINEAR":
        if rotation:
            return _slerp(v[i], v[i + 1], u)
        return v[i] + (v[i + 1] - v[i]) * u[:, None]
    u2, u3 = u * u, u * u * u
    h00, h10 = 2 * u3 - 3 * u2 + 1, (u3 - 2 * u2 + u) * dt
    h01, h11 = -2 * u3 + 3 * u2, (u3 - u2) * dt
    out = h00[:, None] * v[i] + h10[:, None] * b[i] + h01[:, None] * v[i + 1] + h11[:, None] * a[i + 1]
    if rotation:
        out = out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-12)
    return out


def _humanoid_nodes(gltf, path, n_nodes: int) -> tuple[dict[str, int], str]:
    """{VRM bone name: node index} from the VRM 1.0, VRM 0.x or VRMA extension, and its name."""
    ext = gltf.extensions if isinstance(gltf.extensions, dict) else {}
    for name in ("VRMC_vrm_animation", "VRMC_vrm", "VRM"):
        if name not in ext:
            continue
        doc = ext[name]
        hum = doc.get("humanoid") if isinstance(doc, dict) else None
        bones = hum.get("humanBones") if isinstance(hum, dict) else None
        where = f"{path}: extensions.{name}.humanoid.humanBones"
        items = []
        if name == "VRM":  # 0.x: a list of {"bone": "hips", "node": 3, ...}
            if not isinstance(bones, list):
                raise InputError(f"{where} is {type(bones).__name__}; expected a list of {{\"bone\", \"node\"}} objects")
            for k, b in enumerate(bones):
                if not isinstance(b, dict) or not isinstance(b.get("bone"), str):
                    raise InputError(f"{where}[{k}] is {str(b)[:60]}; expected {{\"bone\": name, \"node\": index}}")
                items.append((b["bone"], b.get("node"), f"{where}[{k}].node"))
        else:  # 1.0 and VRMA: {"hips": {"node": 3}, ...}
            if not isinstance(bones, dict):
                raise InputError(f"{where} is {type(bones).__name__}; expected an object {{bone: {{\"node\": index}}}}")
            for bone, b in bones.items():
                if not isinstance(b, dict):
                    raise InputError(f"{where}.{bone} is {str(b)[:60]}; expected {{\"node\": index}}")
                items.append((bone, b.get("node"), f"{where}.{bone}.node"))
        out = {}
        for bone, node, what in items:
            j = _int(node, what.split(": ", 1)[1], path, 0, n_nodes - 1)
            if bone in out:
                raise InputError(f"{where}: bone {bone!r} given twice; expected each bone once")
            out[bone] = j
        return out, name
    return {}, ""


def _channels(gltf, blob, anim, path, n_nodes: int):
    """[(node, path, times (K,), values, interpolation)] of an animation's TRS channels."""
    out = []
    samplers = anim.samplers or []
    for c, ch in enumerate(anim.channels or []):
        target = ch.target
        if target is None or target.path not in _WIDTH:
            continue  # morph weights, KHR_animation_pointer: not body motion
        node = target.node
        if node is None:
            continue
        node = _int(node, f"animation channel {c} target node", path, 0, n_nodes - 1)
        s = _int(ch.sampler, f"animation channel {c} sampler", path, 0, max(len(samplers) - 1, 0))
        if not samplers:
            raise InputError(f"{path}: animation channel {c} refers to sampler {s}, but the animation has none")
        smp = samplers[s]
        interp = smp.interpolation or "LINEAR"
        if interp not in _INTERPOLATIONS:
            raise InputError(f"{path}: animation sampler {s} interpolation {interp!r}; expected one of {', '.join(_INTERPOLATIONS)}")
        times = _accessor(gltf, blob, smp.input, path)
        if times.shape[1] != 1:
            raise InputError(f"{path}: animation sampler {s} input has {times.shape[1]} components; expected SCALAR key times")
        times = times[:, 0]
        if not np.all(np.isfinite(times)) or np.any(np.diff(times) < 0):
            raise InputError(f"{path}: animation sampler {s} key times are not finite and increasing; expected "
                             "increasing seconds")
        values = _accessor(gltf, blob, smp.output, path)
        width = _WIDTH[target.path]
        need = times.size * (3 if interp == "CUBICSPLINE" else 1)
        if values.shape != (need, width):
            raise InputError(f"{path}: animation sampler {s} ({target.path}, {interp}) has {values.shape[0]} values of "
                             f"{values.shape[1]} components; expected {need} of {width}")
        if not np.all(np.isfinite(values)):
            raise InputError(f"{path}: animation sampler {s} values contain NaN or infinity")
        if target.path == "rotation" and np.any(np.linalg.norm(values if interp != "CUBICSPLINE"
                                                               else values.reshape(-1, 3, 4)[:, 1], axis=1) < 1e-9):
            raise InputError(f"{path}: animation sampler {s} has a zero rotation quaternion; expected unit quaternions")
        out.append((node, target.path, times, values, interp))
    return out


def _node_parents(gltf, path) -> dict[int, int | None]:
    nodes = gltf.nodes or []
    parent: dict[int, int | None] = {i: None for i in range(len(nodes))}
    for i, nd in enumerate(nodes):
        if not isinstance(nd.children or [], list):
            raise InputError(f"{path}: node {i} children must be a list of node indices")
        for c in nd.children or []:
            c = _int(c, f"node {i} child", path, 0, len(nodes) - 1)
            if parent[c] is not None or c == i:
                raise InputError(f"{path}: node {c} has two parents (nodes {parent[c]} and {i}); expected a tree")
            parent[c] = i
    return parent


def _world(gltf, path, parent, needed: list[int], animated: dict, n_t: int) -> dict[int, np.ndarray]:
    """World matrices (T, 4, 4) of `needed` nodes and their ancestors; `animated[node][path]` is
    (T, n) sampled values overriding the node's own TRS."""
    nodes = gltf.nodes
    local: dict[int, np.ndarray] = {}
    world: dict[int, np.ndarray] = {}

    def local_of(i):
        if i in local:
            return local[i]
        nd = nodes[i]
        ch = animated.get(i, {})
        if nd.matrix is not None and ch:
            raise InputError(f"{path}: node {i} has a matrix and is animated; expected translation/rotation/scale "
                             "(glTF 2.0 section 3.11)")
        m0 = _node_matrix(nd, path, i)
        if not ch:
            local[i] = m0[None]
            return local[i]
        from winded.textfile import json_numbers
        t = ch.get("translation")
        if t is None:
            t = np.broadcast_to(json_numbers(nd.translation, f"{path}: node {i} translation", max_abs=1e12)
                                if nd.translation is not None else np.zeros(3), (n_t, 3))
        r = ch.get("rotation")
        if r is None:
            r = np.broadcast_to(json_numbers(nd.rotation, f"{path}: node {i} rotation", max_abs=1e12)
                                if nd.rotation is not None else np.array([0.0, 0, 0, 1]), (n_t, 4))
        s = ch.get("scale")
        if s is None:
            s = np.broadcast_to(json_numbers(nd.scale, f"{path}: node {i} scale", max_abs=1e12)
                                if nd.scale is not None else np.ones(3), (n_t, 3))
        m = np.zeros((n_t, 4, 4))
        m[:, :3, :3] = dsp.quat_to_matrix(r) * s[:, None, :]
        m[:, :3, 3] = t
        m[:, 3, 3] = 1.0
        local[i] = m
        return m

    for j in needed:
        chain = []
        i = j
        while i is not None and i not in world:
            chain.append(i)
            i = parent[i]
        acc = world[i] if i is not None else None
        for k in reversed(chain):
            lm = local_of(k)
            acc = lm if acc is None else acc @ lm
            world[k] = acc
    return world


def load_gltf_motion(path, *, take=None, sample_fps=None, unit=None, skip_frames=None) -> Motion:
    """Read a glTF/GLB, VRM or VRMA file's animation into a `Motion` (metres, Y up).

    take : None (the only animation; several -> InputError listing them), a name, or '#N'
    sample_fps : None (the key times if uniform at >= 20 Hz, else 60 Hz) or a rate, Hz
    unit : None (metres, as glTF defines) or an override as for BVH (--unit)
    skip_frames : None, a count or "auto" (as for BVH)
    Motion.info: format, take, takes, fps, fps_source ("keys"/"default"/"override"),
    humanoid_extension, joints_from ("skins"/"humanoid"/"animated nodes"), ...
    """
    fps = check_sample_fps(sample_fps)
    path = Path(path)
    gltf = read_gltf(path, what="glTF/GLB/VRM/VRMA motion file")
    blob = _gltf_blob(gltf, path)
    nodes = gltf.nodes or []
    if not nodes:
        raise InputError(f"{path}: no nodes; expected a skeleton of nodes and an animation")
    anims = gltf.animations or []
    names = [str(a.name or "") for a in anims]
    a = choose_take(names, take, path)
    anim = anims[a]
    chans = _channels(gltf, blob, anim, path, len(nodes))
    if not chans:
        raise InputError(f"{path}: animation {names[a] or '#%d' % a!r} moves no node (no translation, rotation or scale "
                         "channel); expected a skeleton animation")
    parent = _node_parents(gltf, path)
    humanoid_nodes, ext = _humanoid_nodes(gltf, path, len(nodes))
    joints: set[int] = set()
    for sk in gltf.skins or []:
        if not isinstance(sk.joints, list):
            raise InputError(f"{path}: a skin's joints must be a list of node indices")
        joints.update(_int(j, "skin joint", path, 0, len(nodes) - 1) for j in sk.joints)
    joints_from = "skins" if joints else ""
    if humanoid_nodes:
        joints.update(humanoid_nodes.values())
        joints_from = joints_from or "humanoid"
    if not joints:  # a plain node hierarchy: the animated nodes and every node below them
        joints = {c[0] for c in chans}
        frontier = list(joints)
        while frontier:
            n = frontier.pop()
            for c in nodes[n].children or []:
                if c not in joints and nodes[c].mesh is None and nodes[c].camera is None:
                    joints.add(c)
                    frontier.append(c)
        joints_from = "animated nodes"
    order, parents = joint_order(parent, joints)
    t, fps_source = key_grid(np.concatenate([c[2] for c in chans]), fps, path)
    sampled: dict[int, dict[str, np.ndarray]] = {}
    for node, what, times, values, interp in chans:
        sampled.setdefault(node, {})[what] = sample_channel(times, values, interp, t, rotation=what == "rotation")
    world = _world(gltf, path, parent, order, sampled, t.size)
    rest = _world(gltf, path, parent, order, {}, 1)
    W = np.empty((t.size, len(order), 4, 4))
    for k, j in enumerate(order):
        W[:, k] = world[j]
    R = np.stack([rest[j][0] for j in order])
    joint_names = unique_names([str(nodes[j].name or "") for j in order])
    at = {j: k for k, j in enumerate(order)}
    humanoid = {bone: joint_names[at[j]] for bone, j in humanoid_nodes.items()}
    suffix = path.suffix.lower().lstrip(".")
    info = {
        "format": suffix if suffix in ("glb", "gltf", "vrm", "vrma") else "gltf",
        "take": names[a] or f"#{a}", "takes": [n or f"#{i}" for i, n in enumerate(names)],
        "fps_source": fps_source, "fps_stated": "the animation's key times give a frame time" if fps_source == "keys"
        else "the sampling frame time",
        "key_time_range_s": [float(t[0]), float(t[-1])],
        "humanoid_extension": ext, "joints_from": joints_from, "unit": "m", "metres_per_unit": 1.0,
        "file_unit_m": 1.0,
    }
    return motion_from_world(W, joint_names, parents, t, path=path, info=info, rest_world=R,
                             humanoid=humanoid or None, unit=unit, skip_frames=skip_frames)
