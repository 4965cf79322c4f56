"""``gmctl render`` as library calls: which pictures the records make, where they go, rendering them.

The CLI turns ``-o`` into the list of target files; this module reads the records into pictures
(every record checked first, nothing rendered yet), refuses targets that cannot be written
(before anything is rendered), decides a contact sheet or one file a picture, renders and
returns the ``gmctl.render/1`` record.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gmctl.errors import EmptyInputError, InputError
from gmctl.objects import load_object
from gmctl.objects.reference import ObjectLoader
from gmctl.sim.render import (
    GraspPicture,
    GraspRenderer,
    RenderSettings,
    object_picture,
    picture_from_record,
    render_grid,
    write_png,
)
from gmctl.sim.support import SupportSettings, support_for
from gmctl.workflow.hooks import SILENT, Hooks

RENDER_SCHEMA = "gmctl.render/1"


def read_pictures(records: Iterable[tuple[int, Any]], loader: ObjectLoader,
                  where: str = "the input") -> tuple[list[GraspPicture], list[int | None]]:
    """Every record checked first: one picture a grasp (or outcome) record, and each record's index.

    Parameters
    ----------
    records : iterable of (line, record)
        ``gmctl.grasp/1`` or ``gmctl.outcome/1`` records.
    loader : ObjectLoader
        Loads each record's object (``--mesh`` first when the user gave one).
    where : str
        The input's name for the message of an empty input.

    Returns
    -------
    pictures : list of GraspPicture
    indices : list of int or None
        The records' ``index`` (None where a record has none), for output patterns with ``{index}``.

    Raises
    ------
    InputError
        ``line N: ...`` for the first malformed record.
    EmptyInputError
        An input without records (exit 1, as ``execute``: a broken upstream stage is noticed).
    """
    pictures: list[GraspPicture] = []
    indices: list[int | None] = []
    for line, record in records:
        try:
            obj = loader.load(record["object"]) if record.get("object") is not None else loader.override
            if obj is None:
                raise InputError("the record names no object; give object {name, mesh_hash} or pass --mesh PATH")
            pictures.append(picture_from_record(record, obj, index=len(pictures)))
        except InputError as exc:
            raise InputError(f"line {line}: {exc}") from None
        index = record.get("index")
        indices.append(index if isinstance(index, int) and not isinstance(index, bool) else None)
    if not pictures:
        raise EmptyInputError(f"no grasp records in {where}; pipe the output of gmctl plan or gmctl execute, "
                              "or give --object NAME to render an object alone")
    return pictures, indices


def object_alone(name_or_path: str | os.PathLike, scale: float = 1.0,
                 support: SupportSettings | None = None) -> GraspPicture:
    """The picture of an object without a hand: in free space, or resting on a table (``support``)."""
    obj = load_object(name_or_path, scale=scale)
    return object_picture(obj, support_for(obj, support) if support is not None else None)


def check_writable(paths: Sequence[Path], force: bool, create_folder: Path | None = None) -> None:
    """Refuse, before rendering, outputs that exist (without ``force``) or cannot be written.

    ``create_folder``: a folder the pictures go into that may not exist yet (its parent must).
    """
    if create_folder is not None and not create_folder.exists():
        parent = create_folder.parent if str(create_folder.parent) else Path(".")
        if not parent.is_dir():
            raise InputError(f"cannot create the folder {create_folder}: {parent} does not exist")
        if not os.access(parent, os.W_OK):
            raise InputError(f"cannot create the folder {create_folder}: {parent} is not writable")
    for path in paths:
        if path.is_dir():
            raise InputError(f"{path} is a folder; give a file name ending in .png for -o")
        if path.exists() and not force:
            raise InputError(f"{path} exists; pass --force to replace it or choose another -o")
        folder = path.parent if str(path.parent) else Path(".")
        if create_folder is not None and folder == create_folder and not folder.exists():
            continue
        if not folder.is_dir():
            raise InputError(f"cannot write {path}: the folder {folder} does not exist")
        if not os.access(folder, os.W_OK):
            raise InputError(f"cannot write {path}: the folder {folder} is not writable")


@dataclass(frozen=True)
class RenderJob:
    """Where and how pictures are written.

    Attributes
    ----------
    paths : tuple of Path
        One file (a single picture, or a contact sheet of all), or one file a picture.
    settings : RenderSettings
        Size, views and caption of each picture.
    grid : bool
        One contact sheet even of a single picture (more than one picture into one file is a
        sheet anyway).
    columns : int or None
        Cells per row of a sheet (None: roughly square).
    folder : Path or None
        The folder the pictures go into, created when missing (``-o DIR/``).
    force : bool
        Replace files that exist.
    object_only : bool
        The pictures show an object alone (the record counts no grasps).
    """

    paths: tuple[Path, ...]
    settings: RenderSettings = field(default_factory=RenderSettings)
    grid: bool = False
    columns: int | None = None
    folder: Path | None = None
    force: bool = False
    object_only: bool = False


def _file_record(path: Path, image: np.ndarray, grasps: list[int]) -> dict:
    return {"path": str(path), "width": int(image.shape[1]), "height": int(image.shape[0]), "grasps": grasps}


def render_pictures(pictures: Sequence[GraspPicture], job: RenderJob, hooks: Hooks = SILENT) -> dict:
    """Render the pictures into ``job.paths`` (headless) and return the ``gmctl.render/1`` record.

    Raises
    ------
    InputError
        As many paths as pictures are needed unless there is one (a sheet); an output that
        exists (without ``force``) or cannot be written, found before anything is rendered.
    """
    paths = list(job.paths)
    if len(paths) != 1 and len(paths) != len(pictures):
        raise InputError(f"{len(pictures)} pictures need one file (a sheet) or {len(pictures)} files, "
                         f"got {len(paths)}")
    check_writable(paths, job.force, job.folder)
    sheet = len(paths) == 1 and (job.grid or len(pictures) > 1)
    files = []
    with GraspRenderer(job.settings) as renderer:
        if sheet:
            with hooks.progress("rendering", None):
                image = render_grid(pictures, columns=job.columns, renderer=renderer)
            files.append(_file_record(write_png(image, paths[0], overwrite=job.force), image,
                                      list(range(len(pictures)))))
        else:
            if job.folder is not None:
                job.folder.mkdir(exist_ok=True)
            with hooks.progress("rendering", len(pictures)) as advance:
                for n, (picture, path) in enumerate(zip(pictures, paths, strict=True)):
                    image = renderer.render(picture).image
                    files.append(_file_record(write_png(image, path, overwrite=job.force), image, [n]))
                    advance()
    hooks.info(f"wrote {len(files)} picture{'s' if len(files) != 1 else ''}"
               + (f" ({len(pictures)} grasps in one sheet)" if sheet else ""))
    return {
        "schema": RENDER_SCHEMA,
        "files": files,
        "grasps": 0 if job.object_only else len(pictures),
        "object_only": job.object_only,
        "grid": sheet,
        "views": job.settings.views,
        "view_size": [job.settings.width, job.settings.height],
        "caption": job.settings.caption,
        "renderer": "pybullet TinyRenderer",
    }


__all__ = ["RENDER_SCHEMA", "RenderJob", "check_writable", "object_alone", "read_pictures",
           "render_pictures"]
