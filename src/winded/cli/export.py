"""`winded export FORMAT CURVES -o OUT`: turn a curves file written by `winded animate`
(JSON or CSV, winded-curves format) into another output format without re-running the
pipeline: a Blender script, a Live Link Face CSV, a GLB on your own head, or the other curve
format."""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from winded.cli import options as o

Curves = Annotated[Path, typer.Argument(help="Curves written by `winded animate` (.json or .csv).")]
Output = Annotated[Path, typer.Option("-o", "--output", help="File to write.")]


def _read(curves: Path):
    from winded.errors import InputError
    from winded.export.curves import read_curves

    if not curves.is_file():
        raise InputError(f"{curves}: no such curves file")
    return read_curves(curves)


def _arkit(table, curves: Path):
    from winded.errors import InputError
    from winded.export.curves import arkit_columns

    names, w = arkit_columns(table)
    if not names:
        raise InputError(f"{curves}: no ARKit columns (arkit_<name>); expected curves written by `winded animate`")
    return names, w


def _done(path: Path, what: str, reduction=None) -> None:
    from winded.cli.common import wrote_line
    print(f"{what}: {wrote_line(path, reduction)}")


def register(app: typer.Typer) -> None:
    export = typer.Typer(help="Convert curves from `winded animate` into other formats.", no_args_is_help=True)
    app.add_typer(export, name="export")

    @export.command("blender")
    def blender_cmd(curves: Curves, output: Output,
                    names: Annotated[Optional[str], typer.Option("--names", help="Comma list of ARKit names to key (default: all).")] = None,
                    key_tolerance: o.KeyTolerance = o.DEFAULT_TOLERANCE):
        """A Blender script keying the curves onto the shape keys of the selected mesh (Blender 4.4+ slotted actions; older Blender too)."""
        from winded.export.blender import write_blender_script
        from winded.export.keys import check_tolerance
        from winded.retarget import canonical_arkit_name

        table = _read(curves)
        subset = None
        if names:
            subset = []
            for n in names.split(","):
                c = canonical_arkit_name(n.strip())
                if c is None:
                    from winded.errors import ParameterError
                    raise ParameterError(f"--names: {n.strip()!r} is not an ARKit blend-shape name")
                subset.append(c)
        reduction = write_blender_script(output, table, names=subset, key_tolerance=check_tolerance(key_tolerance))
        _done(output, "Blender script (run it in Blender with the face mesh selected)", reduction)

    @export.command("livelink")
    def livelink_cmd(curves: Curves, output: Output,
                     fps: Annotated[int, typer.Option("--fps", help="Frame rate of the take: 60 (the app's default) or 30; the curves are resampled to it.")] = 60,
                     start: Annotated[float, typer.Option("--start", help="Timecode of the first row, s.")] = 0.0):
        """A Live Link Face CSV (Unreal's LiveLinkFace importer, Blender add-ons)."""
        from winded.export.livelink import write_livelink_csv

        table = _read(curves)
        names, w = _arkit(table, curves)
        write_livelink_csv(output, table.time_s, w, fps=fps, names=names, start_s=start)
        _done(output, "Live Link Face CSV")

    @export.command("glb")
    def glb_cmd(curves: Curves, output: Output,
                head: Annotated[Optional[Path], typer.Option("--head", help="Your head: a GLB/glTF with ARKit morph targets or a folder of OBJ shapes (ICT FaceKit layout). Default: winded's procedural head.")] = None,
                key_tolerance: o.KeyTolerance = o.DEFAULT_TOLERANCE):
        """A glTF 2.0 binary with the head, its ARKit morph targets and their animation."""
        from winded.export.gltf import write_glb
        from winded.export.heads import load_head, procedural_head
        from winded.export.keys import check_tolerance

        table = _read(curves)
        names, w = _arkit(table, curves)
        h = load_head(head) if head is not None else procedural_head()
        reduction = write_glb(output, h, names, table.time_s, w, key_tolerance=check_tolerance(key_tolerance))
        _done(output, f"GLB ({len(h.target_names)} morph targets, {table.frame_count} frames)", reduction)

    @export.command("csv")
    def csv_cmd(curves: Curves, output: Output):
        """The curves as winded-curves CSV (units in the header)."""
        from winded.export.curves import write_csv
        write_csv(output, _read(curves))
        _done(output, "curves CSV")

    @export.command("json")
    def json_cmd(curves: Curves, output: Output):
        """The curves as winded-curves JSON (units and metadata)."""
        from winded.export.curves import write_json
        write_json(output, _read(curves))
        _done(output, "curves JSON")

