"""Inside Blender: key ARKit curves onto the shape keys of meshes.

One piece of code for both ways winded reaches Blender: the generated keying script
(`winded.export.blender` embeds this module's source text, so the script needs no winded) and
the Blender add-on (engines/blender, which imports it from the bundled winded).  It uses only
the standard library and `bpy` (imported where it is needed: this module is importable outside
Blender, where nothing calls it).

* `match_curves` matches each curve to shape keys by ARKit name across spellings (``jawOpen``,
  ``JawOpen``, ``jaw_open``, ``browDown_L``, ``browDownLeft``, ``BrowDownLeft``,
  ``mouthStretch.R``); an unsided shape (``cheekPuff``) drives both halves when the mesh splits
  it (``cheekPuff_L``/``_R``);
* `key_curves` writes LINEAR keys at ``frame_start + time_s * fps``: on Blender 4.4+ through the
  slotted-action API, one action with a slot per shape-key datablock (``action.slots.new``,
  ``action.layers.new``, ``strips.new(type="KEYFRAME")``, ``strip.channelbag(slot, ensure=True)``,
  assigned with ``animation_data.action`` + ``action_slot``); on older Blender one action per
  mesh through ``action.fcurves``.

The curve data is ``{"names", "time_s", "frames" (per curve, indices of its keys into time_s),
"values" (per curve, at those keys)}`` (`winded.export.blender.keying_data`).
"""
import re


class KeyingError(Exception):
    """Nothing to key: no curve matches a shape key of the meshes (the message lists theirs)."""


def _norm(name):
    """ARKit spelling-insensitive key: 'browDown_L', 'BrowDownLeft', 'brow_down.l' -> 'browdownleft'."""
    s = name.split(":")[-1]
    s = re.sub(r"(?i)[._\s-]?(l|left)$", "Left", s) if re.search(r"(?i)([._\s-]l|left)$", s) else s
    s = re.sub(r"(?i)[._\s-]?(r|right)$", "Right", s) if re.search(r"(?i)([._\s-]r|right)$", s) else s
    return re.sub(r"[^a-z0-9]", "", s.lower())


def has_shape_keys(obj):
    return obj.type == "MESH" and obj.data.shape_keys is not None


def match_curves(key, names):
    """{curve name: [shape key names]} for the curves (of `names`) this Key datablock has."""
    by_norm = {}
    for kb in key.key_blocks[1:]:
        by_norm.setdefault(_norm(kb.name), []).append(kb.name)
    out = {}
    for curve in names:
        n = _norm(curve)
        if n in by_norm:
            out[curve] = by_norm[n]
        elif n + "left" in by_norm or n + "right" in by_norm:
            out[curve] = by_norm.get(n + "left", []) + by_norm.get(n + "right", [])
    return out


def _fcurve_factories(keys, action_name):
    """One f-curve maker per shape-key datablock.  Blender 4.4+: one slotted action with a slot
    per Key (layer 'winded', one keyframe strip, a channelbag per slot); older: an action each."""
    import bpy

    props = bpy.types.Action.bl_rna.properties
    if "slots" in props and "layers" in props:
        action = bpy.data.actions.new(action_name)
        layer = action.layers.new("winded")
        strip = layer.strips.new(type="KEYFRAME")
        makers = []
        for key in keys:
            ad = key.animation_data or key.animation_data_create()
            slot = action.slots.new(id_type="KEY", name=key.name)
            bag = strip.channelbag(slot, ensure=True)
            ad.action = action
            ad.action_slot = slot
            makers.append(lambda path, bag=bag: bag.fcurves.new(path))
        return makers
    makers = []
    for key in keys:
        ad = key.animation_data or key.animation_data_create()
        action = bpy.data.actions.new(f"{action_name}_{key.name}" if len(keys) > 1 else action_name)
        ad.action = action  # Blender < 4.4: legacy flat f-curve list
        makers.append(lambda path, action=action: action.fcurves.new(path))
    return makers


def key_curves(objs, data, *, frame_start, fps, action_name="winded", progress=None):
    """Key the curves of `data` onto the shape keys of the meshes `objs` (LINEAR keys at
    frame_start + time_s * fps) and return what was done:
    {"keyed": shape keys keyed, "objects": [names of the meshes keyed], "matched": {mesh name:
    {curve: [shape keys]}}, "unmatched": [curves no mesh has], "frames": (first, last)}.
    The meshes without a matching shape key are left alone; KeyingError when none has one.
    progress(done, total) is called after each curve."""
    import bpy

    names = data["names"]
    keys = [o.data.shape_keys for o in objs]
    matches = [match_curves(k, names) for k in keys]
    if not any(matches):
        listing = "; ".join(f"{o.name}: {', '.join(kb.name for kb in k.key_blocks[1:][:10])}" for o, k in zip(objs, keys))
        raise KeyingError(f"none of the {len(names)} curves matches a shape key of "
                          f"{', '.join(repr(o.name) for o in objs)} (their keys: {listing})")
    chosen = [(o, k, m) for o, k, m in zip(objs, keys, matches) if m]
    frames = [frame_start + t * fps for t in data["time_s"]]
    makers = _fcurve_factories([k for _, k, _ in chosen], action_name)
    linear = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["LINEAR"].value
    keyed, done, total = 0, 0, sum(len(m) for _, _, m in chosen)
    for (obj, key, match), new_fcurve in zip(chosen, makers):
        for curve, knames in match.items():
            c = names.index(curve)
            values = data["values"][c]
            at = [frames[i] for i in data["frames"][c]]  # this curve's keys (the rest interpolate within tolerance)
            co = [x for pair in zip(at, values) for x in pair]
            for kname in knames:
                fc = new_fcurve(f'key_blocks["{kname}"].value')
                fc.keyframe_points.add(len(at))
                fc.keyframe_points.foreach_set("co", co)
                fc.keyframe_points.foreach_set("interpolation", [linear] * len(at))
                fc.update()
                keyed += 1
            done += 1
            if progress is not None:
                progress(done, total)
    used = set(c for _, _, m in chosen for c in m)
    return {"keyed": keyed, "objects": [o.name for o, _, _ in chosen],
            "matched": {o.name: m for o, _, m in chosen}, "unmatched": [n for n in names if n not in used],
            "frames": (frames[0], frames[-1])}
