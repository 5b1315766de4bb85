"""Heads from a glTF 2.0 / GLB file with ARKit-named morph targets (`mesh.extras.targetNames` or
primitive extras); accessors are read with pygltflib plus numpy views.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from winded.errors import InputError
from winded.export.heads.types import Head, _unit_scale, check_head_arrays, match_arkit_names, vertex_normals
from winded.gltfio import MAX_ACCESSOR_ELEMENTS, _accessor, _gltf_blob, _int, _node_matrix, _view, read_gltf  # noqa: F401 (re-exported)

def _accessor_of(gltf, blob, index, path, what: str, widths: tuple, *, count: int | None = None,
                 integer: bool = False) -> np.ndarray:
    """`_accessor` with the shape its use needs: `widths` components per element, `count`
    elements (the primitive's vertex count), integer component types for indices."""
    out = _accessor(gltf, blob, index, path)
    if out.shape[1] not in widths:
        raise InputError(f"{path}: {what} accessor {index} has {out.shape[1]} components; expected {' or '.join(map(str, widths))}")
    if count is not None and out.shape[0] != count:
        raise InputError(f"{path}: {what} accessor {index} has {out.shape[0]} elements; expected {count} (one per vertex)")
    if integer and gltf.accessors[index].componentType not in (5121, 5123, 5125):
        raise InputError(f"{path}: {what} accessor {index} has componentType {gltf.accessors[index].componentType}; "
                         "expected unsigned integers (5121, 5123, 5125)")
    return out


def _load_gltf(path: Path, *, scale=None) -> Head:
    gltf = read_gltf(path)
    if not gltf.meshes:
        raise InputError(f"{path}: no meshes; expected a head mesh with ARKit-named morph targets")
    blob = _gltf_blob(gltf, path)
    mesh = None
    names = None
    for m in gltf.meshes:
        if not isinstance(m.primitives, list):
            raise InputError(f"{path}: mesh {m.name!r} has no list of primitives")
        prims = [p for p in m.primitives if p.targets]
        if not prims:
            continue
        cand = (m.extras or {}).get("targetNames") if isinstance(m.extras, dict) else None
        if not cand:
            for p in prims:
                if isinstance(p.extras, dict) and p.extras.get("targetNames"):
                    cand = p.extras["targetNames"]
                    break
        if cand:
            if not isinstance(cand, list) or not all(isinstance(n, str) for n in cand):
                raise InputError(f"{path}: targetNames of mesh {m.name!r} must be a list of strings, got {str(cand)[:60]}")
            mesh, names = m, list(cand)
            break
    if mesh is None:
        raise InputError(f"{path}: no mesh with named morph targets; expected targets named in mesh.extras.targetNames")
    matches = match_arkit_names(names)
    if not matches:
        raise InputError(f"{path}: morph targets {', '.join(map(str, names[:8]))} are not ARKit names; "
                         "expected names like jawOpen, mouthStretchLeft")
    pos_parts, nrm_parts, idx_parts, col_parts = [], [], [], []
    target_parts: dict[int, list] = {k: [] for k in range(len(names))}
    offset = 0
    for prim in mesh.primitives:
        if prim.mode not in (None, 4):
            continue  # points/lines carry no face
        a = prim.attributes
        if a.POSITION is None:
            continue
        p = _accessor_of(gltf, blob, a.POSITION, path, "POSITION", (3,))
        if not isinstance(prim.targets or [], list) or len(prim.targets or []) != len(names):
            raise InputError(f"{path}: a primitive has {len(prim.targets or [])} morph targets; expected {len(names)} "
                             "(one per name in targetNames)")
        if prim.indices is not None:
            flat = _accessor_of(gltf, blob, prim.indices, path, "indices", (1,), integer=True).ravel()
        else:
            flat = np.arange(len(p))
        if flat.size % 3:
            raise InputError(f"{path}: {flat.size} triangle indices; expected a multiple of 3 (triangles)")
        idx = flat.astype(np.int64).reshape(-1, 3)
        if idx.size and (idx.min() < 0 or idx.max() >= len(p)):
            raise InputError(f"{path}: a triangle refers to vertex {int(idx.max())}; the primitive has vertices 0..{len(p) - 1}")
        pos_parts.append(p)
        idx_parts.append(idx + offset)
        nv = len(p)
        nrm_parts.append(_accessor_of(gltf, blob, a.NORMAL, path, "NORMAL", (3,), count=nv) if a.NORMAL is not None else None)
        col_parts.append(_accessor_of(gltf, blob, a.COLOR_0, path, "COLOR_0", (3, 4), count=nv)[:, :3]
                         if a.COLOR_0 is not None else None)
        for k, t in enumerate(prim.targets):
            ti = t.get("POSITION") if isinstance(t, dict) else getattr(t, "POSITION", None)
            target_parts[k].append(_accessor_of(gltf, blob, ti, path, f"morph target {names[k]!r} POSITION", (3,), count=nv)
                                   if ti is not None else np.zeros_like(p))
        offset += len(p)
    if not pos_parts:
        raise InputError(f"{path}: the morph-target mesh has no triangle primitive with POSITION")
    P = np.concatenate(pos_parts)
    I = np.concatenate(idx_parts)
    if not np.all(np.isfinite(P)):
        raise InputError(f"{path}: vertex positions contain NaN or infinity")
    s = _unit_scale(P, scale) if scale is not None else 1.0  # glTF is metres by the standard
    # the scene places the mesh through its node's world transform (an exporter's unit scale or
    # axis change often sits there): bake it in, as winded writes the head on an identity node
    world = _mesh_world_matrix(gltf, gltf.meshes.index(mesh), path)
    lin = world[:3, :3] * s
    det = np.linalg.det(lin)
    if not (np.all(np.isfinite(world)) and abs(det) > 1e-12 * max(float(np.abs(lin).max()), 1e-300) ** 3):
        raise InputError(f"{path}: the head's node transform is singular or not finite (a zero scale?); "
                         "expected an invertible transform")
    P = P @ lin.T + world[:3, 3] * s
    if all(n is not None for n in nrm_parts):
        normals = np.concatenate(nrm_parts) @ np.linalg.inv(lin)
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    else:
        normals = vertex_normals(P, I)
    if det < 0:  # a mirroring transform flips the winding
        I = I[:, ::-1]
    colors = np.concatenate(col_parts) if all(c is not None for c in col_parts) else None
    targets: dict[str, np.ndarray] = {}
    for k, n in enumerate(names):
        if n in matches:
            d = np.concatenate(target_parts[k]) @ lin.T
            c = matches[n]
            targets[c] = targets[c] + d if c in targets else d
    check_head_arrays(path, P, I, targets, normals)
    return Head(positions=P, normals=normals, indices=I, targets=targets, name=str(mesh.name or path.stem),
                source=str(path), colors=colors,
                info={"units_scale_m": s, "node_transform": world.tolist(),
                      "ignored_targets": [n for n in names if n not in matches]})


def _mesh_world_matrix(gltf, mesh_index: int, path) -> np.ndarray:
    """World matrix (4x4) of the first node that instances `mesh_index` (identity if none)."""
    nodes = gltf.nodes or []
    parent = {}
    for i, nd in enumerate(nodes):
        if not isinstance(nd.children or [], list):
            raise InputError(f"{path}: node {i} children must be a list of node indices")
        for c in nd.children or []:
            parent[_int(c, f"node {i} child", path, 0, len(nodes) - 1)] = i
    for i, nd in enumerate(nodes):
        if nd.mesh == mesh_index:
            m = _node_matrix(nd, path, i)
            j = parent.get(i)
            seen = {i}
            while j is not None and j not in seen:
                seen.add(j)
                m = _node_matrix(nodes[j], path, j) @ m
                j = parent.get(j)
            return m
    return np.eye(4)


