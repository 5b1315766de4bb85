"""glTF 2.0 binary (.glb): a head mesh with ARKit-named morph targets and the animation of
their weights, built with pygltflib.

Layout (docs/formats.md):
* one node, one mesh, one triangle primitive: POSITION, NORMAL, COLOR_0 (when the head has
  vertex colours), uint32 indices; one morph target per head target (POSITION and NORMAL
  deltas), in the head's target order, named in ``mesh.extras.targetNames`` (three.js, Blender, glTFast and
  Babylon read the names there);
* one animation, one channel ``target.path = "weights"`` on the node, LINEAR sampler: input
  = keyframe times (s, float32), output = keyframes x targets float32, frame-major; with a key
  tolerance, only the frames linear interpolation needs (shared by every target: one channel);
* weights for names the head lacks are dropped; head targets with no curve stay at 0;
* ``asset.extras`` records the winded version and the names that were dropped;
* with breathing bones (`winded.breath.BreathBones`, when the session has a skeleton): the
  skeleton's joints as a node hierarchy in its rest pose (translations = rest offsets, no skin),
  and a second animation ``breathing`` with one LINEAR ``rotation`` channel per breathing bone
  (chest extension, clavicle elevation), rotations relative to the rest pose, so an engine can
  play it additively or retarget it by bone name.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from winded.errors import InputError, ParameterError
from winded.export.atomic import atomic_write_bytes

_FLOAT, _UINT32 = 5126, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


def glb_bytes(head, arkit_names, time_s, weights, *, name: str = "winded", morph_normals: bool = True,
              key_tolerance: float = 0.0, bones=None) -> bytes:
    """The .glb file as bytes; see `write_glb`."""
    return _glb(head, arkit_names, time_s, weights, name=name, morph_normals=morph_normals,
                key_tolerance=key_tolerance, bones=bones)[0]


BONE_KEY_TOLERANCE = 1e-5  # quaternion component: about 0.001 degree


def _glb(head, arkit_names, time_s, weights, *, name, morph_normals, key_tolerance, bones=None):
    """(the .glb as bytes, the KeyReduction of its weights channel)."""
    import pygltflib as g
    from winded import __version__
    from winded.export.heads.types import vertex_normals
    from winded.retarget import canonical_arkit_name

    t = np.asarray(time_s, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    names = list(arkit_names)
    if t.ndim != 1 or t.size == 0:
        raise ParameterError(f"glTF keyframe times must be a non-empty 1-D array, got shape {t.shape}")
    if w.shape != (t.size, len(names)):
        raise ParameterError(f"glTF weights must be (frames, names) = ({t.size}, {len(names)}), got {w.shape}")
    if not np.all(np.isfinite(t)) or (t.size > 1 and np.any(np.diff(t) <= 0)):
        raise ParameterError("glTF keyframe times must be finite and strictly increasing")
    if np.isnan(w).any():
        raise ParameterError("glTF weights contain NaN; expected numbers in 0..1")
    column = {}
    dropped = []
    for k, n in enumerate(names):
        c = canonical_arkit_name(n)
        if c is not None and c in head.targets:
            column.setdefault(c, k)
        else:
            dropped.append(n)
    target_names = head.target_names
    if not target_names:
        raise ParameterError(f"head {head.name!r} has no morph targets")
    out_w = np.zeros((t.size, len(target_names)), dtype=np.float32)
    for j, tn in enumerate(target_names):
        if tn in column:
            out_w[:, j] = w[:, column[tn]]
    np.clip(out_w, 0.0, 1.0, out=out_w)
    # one weights channel drives every target (glTF): the targets share their key times
    from winded.export.keys import KeyReduction, keep_mask, max_error
    kept = keep_mask(t, out_w, key_tolerance)
    key_t, key_w = t[kept].astype(np.float32), out_w[kept]
    reduction = KeyReduction(key_tolerance, out_w.size, int(key_w.size), max_error(t, out_w, key_t, key_w))

    chunks: list[bytes] = []
    views: list = []
    accessors: list = []
    offset = 0

    def add(array: np.ndarray, acc_type: str, target=None, minmax=False) -> int:
        nonlocal offset
        data = np.ascontiguousarray(array).tobytes()
        pad = (-len(data)) % 4
        views.append(g.BufferView(buffer=0, byteOffset=offset, byteLength=len(data), target=target))
        chunks.append(data + b"\0" * pad)
        offset += len(data) + pad
        arr2 = array.reshape(array.shape[0], -1)
        acc = g.Accessor(bufferView=len(views) - 1, byteOffset=0,
                         componentType=_UINT32 if array.dtype == np.uint32 else _FLOAT,
                         count=int(array.size if acc_type == "SCALAR" else array.shape[0]), type=acc_type)
        if minmax:
            flat = array.reshape(-1, 1) if acc_type == "SCALAR" else arr2
            acc.min = [float(x) for x in flat.min(axis=0)]
            acc.max = [float(x) for x in flat.max(axis=0)]
        accessors.append(acc)
        return len(accessors) - 1

    pos = head.positions.astype(np.float32)
    attrs = g.Attributes(POSITION=add(pos, "VEC3", _ARRAY_BUFFER, minmax=True),
                         NORMAL=add(head.normals.astype(np.float32), "VEC3", _ARRAY_BUFFER))
    if head.colors is not None:
        attrs.COLOR_0 = add(np.clip(head.colors, 0, 1).astype(np.float32), "VEC3", _ARRAY_BUFFER)
    idx = add(head.indices.astype(np.uint32).reshape(-1), "SCALAR", _ELEMENT_ARRAY_BUFFER, minmax=True)
    targets = []
    for n in target_names:
        d = head.targets[n].astype(np.float32)
        attrs_t = g.Attributes(POSITION=add(d, "VEC3", _ARRAY_BUFFER, minmax=True))
        if morph_normals:
            # normal deltas so that shading follows the deformation (three.js, Babylon, glTFast use them)
            nd = vertex_normals(head.positions + d, head.indices) - head.normals
            attrs_t.NORMAL = add(nd.astype(np.float32), "VEC3", _ARRAY_BUFFER)
        targets.append(attrs_t)
    t_acc = add(key_t, "SCALAR", minmax=True)
    w_acc = add(key_w.reshape(-1), "SCALAR")
    nodes = [g.Node(name=head.name, mesh=0)]
    scene_nodes = [0]
    animations = []
    if bones is not None:
        first = len(nodes)
        for k, nm in enumerate(bones.names):
            nodes.append(g.Node(name=str(nm), translation=[float(x) for x in bones.offsets_m[k]]))
        for k, p in enumerate(bones.parents):
            if p >= 0:
                nodes[first + int(p)].children.append(first + k)
            else:
                scene_nodes.append(first + k)
        order = sorted(bones.rotations)
        quats = np.concatenate([bones.rotations[j] for j in order], axis=1)
        kept_b = keep_mask(bones.time_s, quats, BONE_KEY_TOLERANCE)
        bt_acc = add(bones.time_s[kept_b].astype(np.float32), "SCALAR", minmax=True)
        samplers, channels = [], []
        for j in order:
            samplers.append(g.AnimationSampler(input=bt_acc, output=add(bones.rotations[j][kept_b].astype(np.float32), "VEC4"),
                                               interpolation="LINEAR"))
            channels.append(g.AnimationChannel(sampler=len(samplers) - 1,
                                               target=g.AnimationChannelTarget(node=first + j, path="rotation")))
        animations.append(g.Animation(name="breathing", samplers=samplers, channels=channels))
    blob = b"".join(chunks)

    # double-sided: through the mouth and eye openings one sees the inside of the face shell
    material = g.Material(name="skin", doubleSided=True,
                          pbrMetallicRoughness=g.PbrMetallicRoughness(baseColorFactor=[1, 1, 1, 1],
                                                                      metallicFactor=0.0, roughnessFactor=0.6))
    prim = g.Primitive(attributes=attrs, indices=idx, material=0, mode=4, targets=targets)
    mesh = g.Mesh(name=head.name, primitives=[prim], weights=[0.0] * len(target_names),
                  extras={"targetNames": list(target_names)})
    anim = g.Animation(name=name,
                       samplers=[g.AnimationSampler(input=t_acc, output=w_acc, interpolation="LINEAR")],
                       channels=[g.AnimationChannel(sampler=0, target=g.AnimationChannelTarget(node=0, path="weights"))])
    animations.insert(0, anim)
    gltf = g.GLTF2(
        asset=g.Asset(version="2.0", generator=f"winded {__version__}",
                      extras={"winded_version": __version__, "head_source": head.source, "dropped_curves": dropped}),
        scene=0, scenes=[g.Scene(nodes=scene_nodes)], nodes=nodes,
        meshes=[mesh], materials=[material], accessors=accessors, bufferViews=views,
        buffers=[g.Buffer(byteLength=len(blob))], animations=animations)
    gltf.set_binary_blob(blob)
    return b"".join(gltf.save_to_bytes()), reduction


def write_glb(path, head, arkit_names, time_s, weights, *, name: str = "winded", morph_normals: bool = True,
              key_tolerance: float = 0.0, bones=None):
    """Write a .glb with `head` and the animation of its morph-target weights, atomically.

    head : winded.export.heads.Head.
    arkit_names : K names (any ARKit spelling) of the columns of `weights`.
    time_s : (F,) keyframe times, s, strictly increasing.
    weights : (F, K) 0..1 (clipped).  Names the head lacks are dropped; head targets without a
        curve stay at 0.
    morph_normals : also store NORMAL deltas per target (the normals of the fully deformed mesh
        minus the neutral's), so lighting follows the shapes.
    key_tolerance : drop the frames that linear interpolation reproduces within this weight for
        every target (winded.export.keys; 0 keeps every frame).
    bones : optional winded.breath.BreathBones: the skeleton as nodes and its ``breathing``
        animation (module docstring).
    Returns the KeyReduction (keys kept, the largest error against the full curves).
    """
    data, reduction = _glb(head, arkit_names, time_s, weights, name=name, morph_normals=morph_normals,
                           key_tolerance=key_tolerance, bones=bones)
    atomic_write_bytes(path, data)
    return reduction


def read_glb_weights(path):
    """(target names, keyframe times (F,) s, weights (F, K)) of the first weights animation of a .glb."""
    from winded.export.heads.gltf import _accessor, _gltf_blob, read_gltf

    path = Path(path)
    gltf = read_gltf(path)
    blob = _gltf_blob(gltf, path)
    for anim in gltf.animations or []:
        for ch in anim.channels:
            if ch.target.path != "weights":
                continue
            node = gltf.nodes[ch.target.node]
            mesh = gltf.meshes[node.mesh]
            names = list((mesh.extras or {}).get("targetNames") or [])
            if not names:
                names = list((mesh.primitives[0].extras or {}).get("targetNames") or [])
            k = len(mesh.primitives[0].targets or [])
            sampler = anim.samplers[ch.sampler]
            times = _accessor(gltf, blob, sampler.input, path)[:, 0]
            values = _accessor(gltf, blob, sampler.output, path)[:, 0]
            if values.size != times.size * k:
                raise InputError(f"{path}: weights sampler has {values.size} values; expected {times.size} x {k}")
            return names, times, values.reshape(times.size, k)
    raise InputError(f"{path}: no animation channel with path 'weights'")
