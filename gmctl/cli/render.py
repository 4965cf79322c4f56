"""``gmctl render``: PNG pictures of grasps (or of an object alone), headless."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import click

from gmctl.cli.common import FiniteFloat, always_json_option, emit, hooks, input_source, iter_ndjson, source_name

#: File names in an output folder (``-o DIR/``): the grasp's position in the input.
FOLDER_PATTERN = "grasp-{n:03d}.png"


def _parse_size(ctx: click.Context, param: click.Parameter | None, value: Any) -> tuple[int, int] | None:
    try:
        width, height = (int(part) for part in value.lower().split("x"))
    except ValueError:
        raise click.BadParameter(f"{value!r} is not WIDTHxHEIGHT, e.g. 480x360", ctx=ctx, param=param) from None
    if not (16 <= width <= 4096 and 16 <= height <= 4096):
        raise click.BadParameter(f"{value} is outside 16x16 to 4096x4096 pixels", ctx=ctx, param=param)
    return width, height


def _targets(output: str, count: int, grid: bool, indices: list[int | None], ctx: click.Context) -> list[Path]:
    """The file each picture goes to: one path (a sheet or one picture) or one per picture."""
    is_folder = output.endswith(("/", os.sep)) or Path(output).is_dir()
    if is_folder:
        if grid:
            raise click.UsageError("--grid writes one file: give -o FILE.png, not a folder", ctx=ctx)
        folder = Path(output)
        return [folder / FOLDER_PATTERN.format(n=n) for n in range(count)]
    if "{" in output:
        if grid:
            raise click.UsageError("--grid writes one file: give -o FILE.png, not a pattern", ctx=ctx)
        try:
            names = [output.format(n=n, index=n if indices[n] is None else indices[n]) for n in range(count)]
        except (KeyError, IndexError, ValueError) as exc:
            raise click.BadParameter(f"pattern {output!r} is not usable ({exc}); use {{n}} (position in the "
                                     "input) or {index} (the record's index), e.g. grasp-{n:03d}.png",
                                     ctx=ctx, param_hint="'-o'") from None
        if len(set(names)) != len(names):
            raise click.BadParameter(f"pattern {output!r} gives the same file to two grasps; use {{n}}",
                                     ctx=ctx, param_hint="'-o'")
        paths = [Path(name) for name in names]
    else:
        paths = [Path(output)]
    for path in paths:
        if path.suffix.lower() != ".png":
            raise click.BadParameter(f"{path} does not end in .png; pictures are PNG files",
                                     ctx=ctx, param_hint="'-o'")
    return paths


@click.command("render")
@click.argument("source", metavar="[FILE|-]", required=False, default=None)
@click.option("-o", "--output", required=True, metavar="FILE.png|DIR/|PATTERN",
              help="FILE.png: one picture, or a contact sheet of all grasps; DIR/: one picture a grasp "
                   f"({FOLDER_PATTERN}); a pattern such as 'grasp-{{n:03d}}.png' ({{n}}: position in the "
                   "input, {index}: the record's index).")
@click.option("--grid", is_flag=True, help="One contact sheet of all grasps (the default for FILE.png "
                                           "and more than one grasp).")
@click.option("--columns", type=click.IntRange(min=1), default=None, help="Cells per row of the sheet.")
@click.option("--views", type=click.IntRange(min=1, max=3), default=2, show_default=True,
              help="Views per grasp, side by side (camera directions fixed in the palm frame).")
@click.option("--size", default="480x360", show_default=True, callback=_parse_size, metavar="WxH",
              help="Size of each view (pixels); the caption band is added above.")
@click.option("--object", "object_name", metavar="NAME", default=None,
              help="Render a built-in object alone (no records).")
@click.option("--mesh", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="A mesh file: rendered alone without FILE; with FILE (or '-') the object of the "
                   "records (their mesh_hash must match).")
@click.option("--scale", type=FiniteFloat(low=0, low_open=True), default=1.0, show_default=True, help="Scale of --mesh (e.g. 0.001 for mm).")
@click.option("--support-plane", is_flag=True,
              help="With --object/--mesh alone: the object resting on a table in a stable pose (records "
                   "planned with plan --support-plane show their table by themselves).")
@click.option("--pose-index", type=click.IntRange(0, 1000), default=0, show_default=True,
              help="With --support-plane: the stable pose, 0 = most probable.")
@click.option("--no-caption", is_flag=True, help="Leave out the caption band.")
@click.option("--force", is_flag=True, help="Replace output files that exist.")
@click.pass_context
@always_json_option
def command(ctx: click.Context, source: str | None, output: str, grid: bool, columns: int | None, views: int,
            size: tuple[int, int], object_name: str | None, mesh: Path | None, scale: float, support_plane: bool,
            pose_index: int | None, no_caption: bool, force: bool) -> None:
    """Draw grasps as PNG pictures: the object, the SDH at each grasp's pose and joints,
    the contacts as coloured spheres with their normals (finger1 red, thumb green,
    finger2 blue), and a caption with index, Q, epsilon and validity (or, for outcomes of
    gmctl execute, success and reason).

    Reads gmctl.grasp/1 or gmctl.outcome/1 records (NDJSON) from FILE or stdin; every
    record is checked before anything is rendered or written (exit 3 naming the line;
    exit 1 for an input without records).
    Rendering is headless (pybullet's TinyRenderer, no display, no GPU). With -o FILE.png
    and several grasps, or with --grid, all grasps go into one contact sheet. Existing files
    are refused (exit 3) unless --force. Prints one gmctl.render/1 record listing the files.

    \b
    Examples:
      gmctl plan --object box -n 4 | gmctl render -o grasps.png
      gmctl plan --object rivella -n 6 | gmctl render -o shots/ --views 3 --size 640x480
      gmctl plan --object box -n 20 | gmctl execute --no-record | gmctl render -o 'out-{n:02d}.png'
      gmctl render --object jug -o jug.png
      gmctl plan --object jug -n 4 --support-plane | gmctl render -o jug-on-table.png
      gmctl plan --mesh part.stl --scale 0.001 -n 3 | gmctl render - --mesh part.stl --scale 0.001 -o part.png
    """
    from gmctl.sim.render import RenderSettings
    from gmctl.sim.support import SupportSettings
    from gmctl.workflow.execute import object_loader
    from gmctl.workflow.render import RenderJob, object_alone, read_pictures, render_pictures

    width, height = size
    if object_name is not None and mesh is not None:
        raise click.UsageError("give one of --object NAME or --mesh PATH", ctx=ctx)
    if object_name is not None and source is not None:
        raise click.UsageError("--object renders an object alone; to render records give FILE (and --mesh "
                               "PATH for a user mesh)", ctx=ctx)
    alone = source is None and (object_name is not None or mesh is not None)
    if (support_plane or pose_index) and not alone:
        raise click.UsageError("--support-plane and --pose-index apply to an object rendered alone (--object or "
                               "--mesh); records carry their own support", ctx=ctx)
    if pose_index and not support_plane:
        raise click.UsageError("--pose-index needs --support-plane", ctx=ctx)
    if not alone:
        source = input_source(source, "pipe grasp records into it (gmctl plan ... | gmctl render -o FILE.png), "
                                      "give --object NAME to render an object alone")
    if alone:
        support = SupportSettings(pose_index=pose_index) if support_plane else None
        pictures, indices = [object_alone(object_name or mesh, scale, support)], [None]
    else:
        where = source_name(source)
        records = iter_ndjson(source, "grasp record (gmctl.grasp/1) or outcome (gmctl.outcome/1)")
        pictures, indices = read_pictures(records, object_loader(mesh, scale), where)
    job = RenderJob(paths=tuple(_targets(output, len(pictures), grid, indices, ctx)),
                    settings=RenderSettings(width=width, height=height, views=views, caption=not no_caption),
                    grid=grid, columns=columns, folder=Path(output) if output.endswith(("/", os.sep)) else None,
                    force=force, object_only=alone)
    emit(render_pictures(pictures, job, hooks()))
