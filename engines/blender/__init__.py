"""winded: effort face -- a Blender add-on that bakes the face of physical effort in place.

Panel: 3D View > Sidebar (N) > winded.  Pick the armature and its frame range (its active
action, its NLA strips, the scene's range or a custom one), the face mesh or meshes, the
character (the options of `winded animate`, with the same defaults: the properties are built
from winded.character's fields) and the face engine; "Bake effort face" samples the evaluated
armature over the range, runs winded's pipeline on it and keys the ARKit shape keys of the
meshes (bake.py).  From the panel's button it runs as a modal operator on a timer, in steps
(bake.BakeJob), with a progress bar and its stage in Blender's status bar, Esc to cancel;
from a script or background Blender it runs blocking.  One undo step (Ctrl+Z) and a report of
which shape keys matched.
"""

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty, FloatVectorProperty,
                       IntProperty, PointerProperty, StringProperty)

from winded.export import DEFAULT_TOLERANCE  # winded: the wheel bundled with this extension

from . import bake as _bake

# ------------------------------------------------------------------ character properties
# Built from winded.character: its flat fields (FLAT_KEYS), defaults (Character().to_flat()),
# ranges (FIELD_RANGES), choices (FIELD_CHOICES) and help (FIELD_HELP), so the panel asks for
# exactly what `winded animate` asks for, with the same defaults.

_LABELS = {"hr_rest": "Resting HR", "hr_max": "Maximal HR", "vo2max": "VO2max", "load_left": "Load, left hand",
           "load_right": "Load, right hand", "load_back": "Load, back"}


def _label(key):
    return _LABELS.get(key, key.replace("_", " ").capitalize())


def _character_annotations():
    from winded.character import (FIELD_CHOICES, FIELD_HELP, FIELD_RANGES, FLAT_KEYS, NUMBER_FIELDS,
                                  OPTIONAL_NUMBER_FIELDS, Character)

    defaults = Character().to_flat()
    person = Character().person
    # an optional field's value when switched on starts at what winded would use without it
    optional_start = {"height": person.height_m, "hr_rest": person.hr_rest(), "hr_max": person.hr_max(),
                      "vo2max": person.vo2max()}
    ann = {}
    for key in FLAT_KEYS:
        help_text = FIELD_HELP[key]
        if key in FIELD_CHOICES:
            items = [(c, c.capitalize(), "") for c in FIELD_CHOICES[key]]
            ann[key] = EnumProperty(name=_label(key), description=help_text, items=items, default=defaults[key])
        elif key in NUMBER_FIELDS:
            lo, hi = FIELD_RANGES[key]
            ann[key] = FloatProperty(name=_label(key), description=help_text, default=float(defaults[key]),
                                     min=float(lo), max=float(hi))
        elif key in OPTIONAL_NUMBER_FIELDS:
            lo, hi = FIELD_RANGES[key]
            ann[f"use_{key}"] = BoolProperty(name=_label(key), description=help_text, default=defaults[key] is not None)
            ann[key] = FloatProperty(name=_label(key), description=help_text, min=float(lo), max=float(hi),
                                     default=float(defaults[key] if defaults[key] is not None else optional_start[key]))
        elif key == "expressiveness":
            lo, hi = FIELD_RANGES[key]
            ann[key] = FloatVectorProperty(name=_label(key), description=help_text, size=4, min=float(lo), max=float(hi),
                                           default=tuple(float(x) for x in defaults[key]))
        elif key == "seed":
            lo, hi = FIELD_RANGES[key]
            ann[key] = IntProperty(name=_label(key), description=help_text, default=int(defaults[key]), min=lo, max=hi)
        elif key == "engine":
            ann["engine"] = EnumProperty(name="Face engine", description=help_text, default="RULES", items=[
                ("RULES", "Rules", "winded's rules engine, built from the paper's observations (the default)"),
                ("MODEL", "Face model", "A face-model JSON file trained by `winded fit-face`")])
            ann["face_model"] = StringProperty(name="Face model", description="Face-model JSON file (winded fit-face)",
                                               subtype="FILE_PATH")
        else:  # a field this add-on does not know yet: fail at registration, not at bake time
            raise RuntimeError(f"winded add-on: no panel property for the character field {key!r}")
    return ann


def character_from(props):
    """The winded Character the panel's properties describe (winded validates the values)."""
    from winded.character import FLAT_KEYS, OPTIONAL_NUMBER_FIELDS, Character

    values = {}
    for key in FLAT_KEYS:
        if key in OPTIONAL_NUMBER_FIELDS:
            values[key] = float(getattr(props, key)) if getattr(props, f"use_{key}") else None
        elif key == "expressiveness":
            values[key] = [float(x) for x in props.expressiveness]
        elif key == "engine":
            values[key] = "rules" if props.engine == "RULES" else _bake.bpy_abspath(props.face_model)
        else:
            values[key] = getattr(props, key)
    return Character.from_flat(values, source="winded panel")


# ------------------------------------------------------------------ bake settings

def _is_armature(self, obj):
    return obj.type == "ARMATURE"


def _is_face_mesh(self, obj):
    return obj.type == "MESH" and obj.data.shape_keys is not None


class WINDED_PG_mesh(bpy.types.PropertyGroup):
    obj: PointerProperty(name="Mesh", type=bpy.types.Object, poll=_is_face_mesh,
                         description="A mesh with ARKit-named shape keys")


class WINDED_PG_settings(bpy.types.PropertyGroup):
    armature: PointerProperty(name="Armature", type=bpy.types.Object, poll=_is_armature,
                              description="The armature whose motion drives the face (any rig Blender plays)")
    range_mode: EnumProperty(name="Frames", default="ACTION", items=[
        ("ACTION", "Active action", "The frame range of the armature's active action"),
        ("NLA", "NLA strips", "From the first to the last unmuted NLA strip of the armature"),
        ("SCENE", "Scene", "The scene's frame range (its preview range when that is on)"),
        ("CUSTOM", "Custom", "The frames below")])
    frame_start: IntProperty(name="Start", default=1)
    frame_end: IntProperty(name="End", default=250)
    meshes: CollectionProperty(type=WINDED_PG_mesh)
    mesh_index: IntProperty()
    deform_only: BoolProperty(name="Deform bones only", default=True,
                              description="Map only the deform bones to winded's humanoid (keeps IK/FK controls out)")
    unit: EnumProperty(name="Lengths", default="AUTO", items=[
        ("AUTO", "Detect", "The length unit from the standing height, as winded does for a file "
                           "(a BVH imported at scale 1 keeps its file unit)"),
        ("SCENE", "Scene units", "Blender units times the scene's unit scale are metres")])
    bone_map: StringProperty(name="Bone map", subtype="FILE_PATH",
                             description="Optional JSON bone map {canonical: bone name}, as winded's --bone-map")
    key_tolerance: FloatProperty(name="Key tolerance", min=0.0, max=0.1, precision=4, default=DEFAULT_TOLERANCE,
                                 description="Drop the keys linear interpolation reproduces within this weight "
                                             "(0 = a key every frame), as winded's --key-tolerance")
    last_report: StringProperty(name="Last bake")


# ------------------------------------------------------------------ operators

# The bake running under the modal operator, if any: what the status bar draws (one at a time).
_running = {"job": None}
TIMER_STEP_S = 0.02  # timer period; each step then works ~BakeJob.step_s (0.05 s) before Blender redraws
# the errors a bake reports as one line (the rest are bugs and keep their traceback)
_USER_ERRORS = None


def _user_errors():
    global _USER_ERRORS
    if _USER_ERRORS is None:
        from winded.errors import WindedError
        from winded.export.blender_keying import KeyingError

        _USER_ERRORS = (_bake.BakeError, WindedError, KeyingError)
    return _USER_ERRORS


def draw_status(header, context):
    """Appended to the status bar's header (STATUSBAR_HT_header): the running bake's progress bar
    with its stage, and how to stop it."""
    job = _running["job"]
    if job is None:
        return
    row = header.layout.row(align=True)
    row.ui_units_x = 16
    row.progress(factor=job.fraction, type="BAR", text=f"Effort face: {job.stage}")
    header.layout.label(text="Esc: cancel")


def _redraw_status(context):
    # the status bar is a global area, not in screen.areas; clearing the workspace's status text
    # (as WorkSpace.status_text_set(None) does) is the API call that tags it for a redraw
    if context.workspace is not None:
        context.workspace.status_text_set_internal(None)


def new_job(context, *, threaded, step_s):
    """A BakeJob for the scene's panel settings (BakeError / winded errors when they are wrong)."""
    return _bake.BakeJob(context, context.scene.winded, character_from(context.scene.winded_character),
                         threaded=threaded, step_s=step_s)


def finish(op, context, done):
    """Report a finished bake (operator reports and the panel's last line); {"FINISHED"}."""
    settings = context.scene.winded
    matched = "; ".join(f"{obj}: {', '.join(sorted({k for ks in m.values() for k in ks}))}"
                        for obj, m in done["matched"].items())
    text = (f"winded: keyed {done['keyed']} shape keys over frames {done['first']}-{done['last']} "
            f"at {done['fps']:g} fps ({done['keys']} of {done['full_keys']} keys kept); "
            f"matched {matched}; {len(done['unmatched'])} ARKit curves had no shape key"
            + (f": {', '.join(done['unmatched'])}" if done["unmatched"] else ""))
    settings.last_report = text
    for w in done["warnings"]:
        op.report({"WARNING"}, f"winded: {w}")
    op.report({"INFO"}, text)
    return {"FINISHED"}


def end_modal(op, context):
    """Take the running bake off the status bar and remove the operator's timer."""
    if op._timer is not None:
        context.window_manager.event_timer_remove(op._timer)
        op._timer = None
    _running["job"] = None
    _redraw_status(context)


def modal_step(op, context, event):
    """The modal operator's event handling (WINDED_OT_bake_effort_face.modal): a timer event
    does one step of the bake, Esc cancels it (nothing keyed, the frame restored), other input
    is held while it runs so the scene stays the one being sampled."""
    job = op._job
    if event.type == "ESC" and event.value == "PRESS":
        job.cancel()
        end_modal(op, context)
        op.report({"WARNING"}, "winded: bake cancelled; nothing was keyed")
        return {"CANCELLED"}
    if event.type != "TIMER":
        return {"RUNNING_MODAL"}
    try:
        finished = job.step()
    except _user_errors() as e:
        end_modal(op, context)
        op.report({"ERROR"}, f"winded: {e}")
        return {"CANCELLED"}
    except BaseException:
        job.cancel()
        end_modal(op, context)
        raise
    _redraw_status(context)
    if not finished:
        return {"RUNNING_MODAL"}
    end_modal(op, context)
    return finish(op, context, job.result)


class WINDED_OT_bake_effort_face(bpy.types.Operator):
    """Run winded on the armature's motion over the frame range and key the meshes' ARKit shape keys"""
    bl_idname = "winded.bake_effort_face"
    bl_label = "Bake effort face"
    bl_options = {"REGISTER", "UNDO"}

    _job = None
    _timer = None

    def execute(self, context):
        """Blocking: scripts (bpy.ops.winded.bake_effort_face()) and background Blender."""
        try:
            done = new_job(context, threaded=False, step_s=None).run()
        except _user_errors() as e:
            self.report({"ERROR"}, f"winded: {e}")
            return {"CANCELLED"}
        return finish(self, context, done)

    def invoke(self, context, event):
        """The panel's button: modal, in steps on a timer, with a progress bar in the status bar.
        Background Blender has no event loop to drive a modal operator: it runs blocking."""
        if bpy.app.background or context.window is None:
            return self.execute(context)
        if _running["job"] is not None:
            self.report({"ERROR"}, "winded: a bake is running; wait for it or press Esc")
            return {"CANCELLED"}
        try:
            self._job = new_job(context, threaded=True, step_s=_bake.STEP_S)
        except _user_errors() as e:
            self.report({"ERROR"}, f"winded: {e}")
            return {"CANCELLED"}
        wm = context.window_manager
        self._timer = wm.event_timer_add(TIMER_STEP_S, window=context.window)
        wm.modal_handler_add(self)
        _running["job"] = self._job
        _redraw_status(context)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        return modal_step(self, context, event)

    def cancel(self, context):
        """Blender ends the operator (a file loads, Blender quits): stop the bake, key nothing."""
        if self._job is not None:
            self._job.cancel()
        end_modal(self, context)


class WINDED_OT_mesh_add(bpy.types.Operator):
    """Add the selected meshes with shape keys to the face meshes"""
    bl_idname = "winded.mesh_add"
    bl_label = "Add selected meshes"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        settings = context.scene.winded
        have = {item.obj for item in settings.meshes}
        added = 0
        for obj in context.selected_objects:
            if _is_face_mesh(None, obj) and obj not in have:
                settings.meshes.add().obj = obj
                added += 1
        if not added:
            self.report({"WARNING"}, "winded: select meshes with shape keys to add them")
        return {"FINISHED"}


class WINDED_OT_mesh_remove(bpy.types.Operator):
    """Remove the highlighted mesh from the face meshes"""
    bl_idname = "winded.mesh_remove"
    bl_label = "Remove mesh"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        settings = context.scene.winded
        if 0 <= settings.mesh_index < len(settings.meshes):
            settings.meshes.remove(settings.mesh_index)
            settings.mesh_index = max(0, settings.mesh_index - 1)
        return {"FINISHED"}


# ------------------------------------------------------------------ panel

class WINDED_UL_meshes(bpy.types.UIList):
    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        layout.prop(item, "obj", text="", emboss=False, icon="MESH_DATA")


class WINDED_PT_bake(bpy.types.Panel):
    bl_label = "Effort face"
    bl_idname = "WINDED_PT_bake"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "winded"

    def draw(self, context):
        s = context.scene.winded
        c = context.scene.winded_character
        col = self.layout.column()
        col.prop(s, "armature")
        col.prop(s, "range_mode")
        if s.range_mode == "CUSTOM":
            row = col.row(align=True)
            row.prop(s, "frame_start")
            row.prop(s, "frame_end")
        col.label(text="Face meshes (empty: the selected ones)")
        row = col.row()
        row.template_list("WINDED_UL_meshes", "", s, "meshes", s, "mesh_index", rows=2)
        sub = row.column(align=True)
        sub.operator("winded.mesh_add", icon="ADD", text="")
        sub.operator("winded.mesh_remove", icon="REMOVE", text="")
        box = col.box()
        box.label(text="Character")
        from winded.character import FLAT_KEYS, OPTIONAL_NUMBER_FIELDS

        for key in FLAT_KEYS:
            if key in OPTIONAL_NUMBER_FIELDS:
                row = box.row(align=True)
                row.prop(c, f"use_{key}", text="")
                sub = row.row()
                sub.enabled = getattr(c, f"use_{key}")
                sub.prop(c, key)
            elif key == "engine":
                box.prop(c, "engine")
                if c.engine == "MODEL":
                    box.prop(c, "face_model")
            else:
                box.prop(c, key)
        box = col.box()
        box.label(text="Bake")
        box.prop(s, "unit")
        box.prop(s, "deform_only")
        box.prop(s, "bone_map")
        box.prop(s, "key_tolerance")
        col.operator("winded.bake_effort_face", icon="SHAPEKEY_DATA")
        if s.last_report:
            for line in _wrap(s.last_report, 60):
                col.label(text=line)


def _wrap(text, width):
    import textwrap

    return textwrap.wrap(text, width)[:12]


# ------------------------------------------------------------------ registration

_CLASSES = (WINDED_PG_mesh, WINDED_PG_settings, WINDED_OT_bake_effort_face, WINDED_OT_mesh_add,
            WINDED_OT_mesh_remove, WINDED_UL_meshes, WINDED_PT_bake)
_character_class = None


def register():
    global _character_class
    _character_class = type("WINDED_PG_character", (bpy.types.PropertyGroup,),
                            {"__annotations__": _character_annotations()})
    bpy.utils.register_class(_character_class)
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.winded = PointerProperty(type=WINDED_PG_settings)
    bpy.types.Scene.winded_character = PointerProperty(type=_character_class)
    bpy.types.STATUSBAR_HT_header.append(draw_status)


def unregister():
    global _character_class
    if _running["job"] is not None:
        _running["job"].cancel()
        _running["job"] = None
    bpy.types.STATUSBAR_HT_header.remove(draw_status)
    del bpy.types.Scene.winded_character
    del bpy.types.Scene.winded
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
    bpy.utils.unregister_class(_character_class)
    _character_class = None
