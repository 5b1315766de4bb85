"""Export stage: every output format behind one small interface.

`EXPORTERS[name] = Exporter(suffix, write)` where `write(session, path, **options)` writes one
file atomically and returns None, or for the keyframe animations (glb, blender) the
winded.export.keys.KeyReduction it applied (`key_tolerance=`, default DEFAULT_TOLERANCE; the
CSV, JSON and Live Link curves stay complete).  A new format is a new module plus one entry
here; `winded animate` and the preview only look formats up in this table.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

# Keyframe reduction of the glb and Blender keys, in weight (winded.export.keys): about a fifth
# of a percent of a blend-shape weight, below what a viewer sees on a face (an 8-bit colour step
# is 0.004 of full scale).  Size and error on the demo: bench/keyframes.py, docs/formats.md.
DEFAULT_TOLERANCE = 0.002


@dataclass(frozen=True)
class Exporter:
    suffix: str
    write: Callable
    description: str
    default: bool = True
    """Written when no format is named (a folder of `winded animate`); False: on request only."""


def _write_csv(session, path, **_):
    from winded.export.curves import write_csv
    write_csv(path, session.table())


def _write_json(session, path, **_):
    from winded.export.curves import write_json
    write_json(path, session.table())


def _skeleton(session):
    """The skeleton a session was animated on (its first clip's), or None (curves read back)."""
    sk = getattr(session, "skeleton", None)
    placements = getattr(session, "placements", None)
    return sk if sk is not None or not placements else placements[0].motion.skeleton


def _write_glb(session, path, *, head=None, key_tolerance=DEFAULT_TOLERANCE, **_):
    from winded.export.gltf import write_glb
    from winded.export.heads.procedural import procedural_head
    bones = None
    skeleton = _skeleton(session)
    if skeleton is not None:  # breathing on the body's own bones (winded.breath.breath_bones)
        from winded.breath import breath_body_curves, breath_bones
        table = session.table()
        bones = breath_bones(skeleton, breath_body_curves(table, _cues(session)), table.time_s)
    return write_glb(path, head if head is not None else procedural_head(), list(session.arkit_names),
                     session.time_s, session.arkit_weights, key_tolerance=key_tolerance, bones=bones)


def _write_livelink(session, path, *, livelink_fps=60, **_):
    from winded.export.livelink import write_livelink_csv
    # the app's rate whatever the session's (Unreal's importer knows only 30 and 60 fps)
    write_livelink_csv(path, session.time_s, session.arkit_weights, fps=livelink_fps)


def _write_blender(session, path, *, key_tolerance=DEFAULT_TOLERANCE, **_):
    from winded.export.blender import write_blender_script
    return write_blender_script(path, session.table(), key_tolerance=key_tolerance)


def _write_parquet(session, path, **_):
    from winded.export.parquet import write_parquet
    write_parquet(path, [session.table()])


def _write_plot(session, path, **_):
    from winded.export.plot import plot_session
    plot_session(path, session)


def _cues(session):
    cues = getattr(session, "cues", None)  # a layered take carries the breaths it placed
    if cues is None:
        from winded.breath import breath_cues
        cues = breath_cues(session.table())
    return cues


def _write_cues_json(session, path, **_):
    from winded.breath import write_cues_json
    write_cues_json(path, _cues(session), meta={"duration_s": float(session.time_s[-1] - session.time_s[0])})


def _write_cues_csv(session, path, **_):
    from winded.breath import write_cues_csv
    write_cues_csv(path, _cues(session))


def _write_breath_bvh(session, path, **_):
    from winded.breath import breath_body_curves, write_breath_bvh
    table = session.table()
    write_breath_bvh(path, table.time_s, breath_body_curves(table, _cues(session)))


EXPORTERS: dict[str, Exporter] = {
    "csv": Exporter(".csv", _write_csv, "per-frame curves with units in the header"),
    "json": Exporter(".json", _write_json, "curves with metadata (units, character, events)"),
    "glb": Exporter(".glb", _write_glb, "glTF 2.0 head with ARKit morph targets and their animation"),
    "livelink": Exporter(".livelink.csv", _write_livelink, "Live Link Face CSV (Unreal, Blender add-ons)"),
    "blender": Exporter(".blender.py", _write_blender, "Blender script keying the shape keys of the selected mesh"),
    "plot": Exporter(".png", _write_plot, "PNG plot of physiology and components over time"),
    "cues": Exporter(".cues.json", _write_cues_json, "breath cues for sound: inhalations, exhalations, puffs, gulps", False),
    "cues_csv": Exporter(".cues.csv", _write_cues_csv, "the breath cues as CSV", False),
    "breath_bvh": Exporter(".breath.bvh", _write_breath_bvh, "additive BVH of breathing (chest, clavicles)", False),
    "parquet": Exporter(".parquet", _write_parquet, "the curves as Parquet (float32, a member column; "
                        "winded.export.parquet)", False),
}
DEFAULT_FORMATS = tuple(k for k, e in EXPORTERS.items() if e.default)


def write_all(session, out_dir: str | Path, formats=None, *, stem: str = "winded", head=None,
              livelink_fps: int = 60, key_tolerance: float = DEFAULT_TOLERANCE,
              reductions: dict | None = None) -> list[Path]:
    """Write the chosen formats (default: DEFAULT_FORMATS) into `out_dir`; returns the paths written.
    livelink_fps: the Live Link Face CSV's rate, 60 or 30.  key_tolerance: of the glb and
    Blender keys (winded.export.keys).  reductions: a dict to fill with {file name: KeyReduction}."""
    out_dir = Path(out_dir)
    written = []
    for name in formats or DEFAULT_FORMATS:
        exp = EXPORTERS[name]
        path = out_dir / f"{stem}{exp.suffix}"
        info = exp.write(session, path, head=head, livelink_fps=livelink_fps, key_tolerance=key_tolerance)
        if info is not None and reductions is not None:
            reductions[path.name] = info
        written.append(path)
    return written
