"""Runs inside Blender (bpy): the scene winded's add-on is tested and shown in.

Shared by tests/test_blender_addon.py and docs/render_blender_bake.py, each in a bpy
subprocess whose BLENDER_USER_RESOURCES is a temporary folder (the extension installs there,
not into the user's Blender).  Every step goes through Blender's own operators: the extension
installer, the BVH importer, the OBJ importer and "Join as Shapes".
"""
import gzip
import tempfile
from pathlib import Path

import bpy


def install_extension(zip_path):
    """Install and enable the built extension zip as a user would (Install from Disk)."""
    r = bpy.ops.extensions.package_install_files(filepath=str(zip_path), repo="user_default", enable_on_install=True)
    if r != {"FINISHED"} or not hasattr(bpy.types.Scene, "winded"):
        raise RuntimeError(f"installing {zip_path} gave {r}; the add-on did not register")


def import_bvh(path, global_scale=1.0):
    """Blender's BVH importer (scene frame rate set to the file's); returns the armature."""
    if bpy.ops.import_anim.bvh(filepath=str(path), global_scale=global_scale, update_scene_fps=True,
                               update_scene_duration=True) != {"FINISHED"}:
        raise RuntimeError(f"Blender did not import {path}")
    return bpy.context.active_object


def import_ict_head(folder, name="ICT_head"):
    """The ICT FaceKit head (a folder of gzipped OBJ shapes sharing one vertex order): each OBJ
    through Blender's OBJ importer (cm -> m; Y up -> Z up), the shapes joined onto the neutral
    as shape keys named like the files (browDown_L, jawOpen, ...)."""
    folder = Path(folder)
    tmp = Path(tempfile.mkdtemp(prefix="ict_"))
    neutral = folder / "generic_neutral_mesh.obj.gz"
    shapes = sorted(p for p in folder.glob("*.obj.gz") if p != neutral)
    for mtl in folder.glob("*.mtl"):  # the materials the OBJ files name (M_Face, M_Teeth, ...)
        (tmp / mtl.name).write_bytes(mtl.read_bytes())
    objs = []
    for p in [neutral] + shapes:
        obj_path = tmp / p.name[:-len(".gz")]
        obj_path.write_bytes(gzip.decompress(p.read_bytes()))
        bpy.ops.wm.obj_import(filepath=str(obj_path), global_scale=0.01, use_split_objects=False,
                              use_split_groups=False)
        objs.append(bpy.context.selected_objects[0])
    head = objs[0]
    head.name = name
    bpy.ops.object.select_all(action="DESELECT")
    for o in objs[1:]:
        o.select_set(True)
    head.select_set(True)
    bpy.context.view_layer.objects.active = head
    bpy.ops.object.join_shapes()
    for o in objs[1:]:
        bpy.data.objects.remove(o)
    if len(head.data.shape_keys.key_blocks) != len(shapes) + 1:
        raise RuntimeError(f"joined {len(head.data.shape_keys.key_blocks) - 1} of {len(shapes)} ICT shapes")
    return head


def shape_key_curves(obj):
    """{shape key: fcurve} of the action keying obj's shape keys (slotted on Blender 4.4+)."""
    ad = obj.data.shape_keys.animation_data
    act = ad.action
    if hasattr(act, "layers") and len(act.layers):
        fcurves = act.layers[0].strips[0].channelbag(ad.action_slot).fcurves
    else:
        fcurves = act.fcurves
    return {fc.data_path.split('"')[1]: fc for fc in fcurves}
