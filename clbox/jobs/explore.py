"""The explore job: a scene's variations along one or two axes, rendered as small cells and laid out
on a labelled contact sheet.

    result = explore("animations/paper/fig3d.toml", ["fractal.scale=-2.5:-1.5:5", "fractal.iterations=8,17"],
                     "sheet.png")

The axes are ``--vary`` arguments (clbox.anim.vary: ranges, log ranges, lists; any scene key or
$param). Each cell is a frame of a sequence job (clbox.jobs.sequence): rendered on the same
executors as an animation (serial, a local Dask cluster, a Dask cluster), written atomically into a
folder beside the sheet (``sheet_cells/cell_C_R.png``: column C and row R, from 0) with the cell's
scene as provenance, recorded in that folder's manifest, and skipped when a later run finds it
current. ``clbox render --from sheet_cells/cell_2_1.png --size 1920x1080`` renders the pick. The
sheet has the first axis along its rows (one column per value) and the second down its columns,
every cell labelled with its values, and a title; a failed cell leaves a marked placeholder.
"""
from __future__ import annotations

import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..anim.vary import MAX_CELLS, Axis, VaryError, VarySpec
from ..config import Settings
from ..errors import ClboxError, RenderError, SceneError, did_you_mean

__all__ = ["Cell", "ExplorePlan", "ExploreResult", "DEFAULT_CELL_WIDTH", "explore", "parse_cell", "plan_explore"]

DEFAULT_CELL_WIDTH = 160  # pixels; the height follows the scene's aspect


@dataclass
class Cell:
    index: int                     # row by row from 0: the cell's frame number in the folder's manifest
    position: tuple[int, ...]      # (column,) or (column, row), from 0
    path: Path
    values: dict[str, Any]         # "fractal.scale" / "$spin" -> the value this cell has
    lines: list[str]               # its label, one line per axis: "fractal.scale=-2.25"
    scene: Any                     # clbox.scene.model.Scene

    @property
    def label(self) -> str:
        return "  ".join(self.lines)


@dataclass
class ExplorePlan:
    scene: Any                     # the base scene (overrides, cell size and the first $param values applied)
    axes: list[Axis]
    sheet: Path
    folder: Path
    cells: list[Cell]
    job: Any                       # clbox.anim.frames.Job: the cells as a sequence
    cell_size: tuple[int, int]

    @property
    def columns(self) -> int:
        return len(self.axes[0])

    @property
    def rows(self) -> int:
        return len(self.axes[1]) if len(self.axes) > 1 else 1

    @property
    def title(self) -> str:
        name = self.scene.name or "scene"
        if len(self.axes) == 1:
            return f"{name}: {self.axes[0].spec}"
        return f"{name}: columns {self.axes[0].spec}, rows {self.axes[1].spec}"

    def describe(self) -> dict:
        """The sheet's record of what it shows (stored in its metadata as ``explore``)."""
        return {"scene": self.scene.name, "title": self.title, "columns": self.columns, "rows": self.rows,
                "cell_size": list(self.cell_size), "axes": [a.to_dict() for a in self.axes],
                "folder": str(self.folder),
                "cells": [{"file": c.path.name, "position": list(c.position), "values": c.values} for c in self.cells]}


@dataclass
class ExploreResult:
    plan: ExplorePlan
    summary: Any                   # clbox.jobs.sequence.Summary of the cells
    sheet: Path | None             # None when no cell could be rendered
    failed: dict[int, str] = field(default_factory=dict)

    @property
    def cells(self) -> list[Cell]:
        return self.plan.cells

    @property
    def labels(self) -> list[str]:
        return ["\n".join(c.lines) for c in self.plan.cells]


def parse_cell(text: str | tuple[int, int] | None, option: str = "--cell") -> tuple[int, int] | None:
    """'256x144' -> (256, 144); a VaryError (exit 2) pointing at what is wrong otherwise."""
    if text is None or isinstance(text, tuple):
        if text is not None and (len(text) != 2 or min(text) < 1):
            raise ClboxError(f"cell size {text!r}: give (width, height), both at least 1")
        return text
    w, x, h = text.lower().partition("x")
    for part, start, name in ((w, 0, "WIDTH"), (h, len(w) + 1, "HEIGHT")):
        if not x:
            raise VaryError("write WIDTHxHEIGHT, e.g. 256x144", text, len(text), len(text) + 1, option=option)
        if not part.strip().isdigit() or int(part) < 1:
            raise VaryError(f"{name} must be a whole number of pixels >= 1, got {part.strip()!r}", text, start,
                            start + max(1, len(part)), option=option)
        if int(part) > 65536:
            raise VaryError(f"{name} must be at most 65536", text, start, start + len(part), option=option)
    return int(w), int(h)


def _base_scene(scene, from_file: Path | None, sets: list[str]):
    from ..scene.loader import dump_scene_toml, load_scene, scene_from_text
    from ..scene.model import Scene

    if from_file is not None:
        from .still import scene_from_image

        return scene_from_image(Path(from_file), sets)
    if isinstance(scene, Scene):
        return scene_from_text(dump_scene_toml(scene), f"<{scene.name or 'scene'}>", sets) if sets else scene
    if scene is None:
        raise ClboxError("explore needs a scene: a scene file, a Scene, or from_file= a clbox image")
    return load_scene(Path(scene), sets)


def _check_sheet_path(sheet: Path) -> None:
    if "\x00" in str(sheet):
        raise RenderError(f"{str(sheet)!r}: a file name cannot contain a NUL character")
    if sheet.suffix.lower() != ".png":
        raise RenderError(f"{sheet}: a sheet is written as .png (the cells can be any format: --cell-format)")


def _unbound_by_typo(err: SceneError, axes: Sequence[Axis]) -> None:
    """A scene left with an unbound $spin by a ``--vary spn=..``: say so at the --vary."""
    m = re.match(r"unbound \$(\w+)", err.message)
    if m is None:
        return
    for a in axes:
        if a.path[0] == "params" and a.source is not None and did_you_mean(a.path[1], [m.group(1)]):
            raise a.source.fail(f"${a.path[1]} is not used by the scene, which needs ${m.group(1)}"
                                f"{did_you_mean(a.path[1], [m.group(1)])}", a.source.key) from None


def _cell_name(position: tuple[int, ...], axes: Sequence[Axis], suffix: str) -> str:
    digits = [len(str(len(a) - 1)) for a in axes]
    return "cell_" + "_".join(f"{p:0{d}d}" for p, d in zip(position, digits)) + suffix


def plan_explore(scene, vary: Sequence[str | VarySpec], output: str | Path | None = None, *,
                 overrides: Sequence[str] = (), from_file: str | Path | None = None,
                 cell: str | tuple[int, int] | None = None, cells: str | Path | None = None,
                 cell_format: str = "png", max_cells: int = MAX_CELLS) -> ExplorePlan:
    """What a sheet will render, every cell's scene validated, without rendering or writing anything.

    ``scene`` is a scene file or a Scene (or None with ``from_file``, a clbox image whose provenance
    is the scene: explore around a cell of an earlier sheet); ``overrides`` are ``--set`` strings;
    ``cell`` the cells' size (default 160 wide, the scene's aspect); ``cells`` their folder (default
    ``<sheet>_cells`` beside the sheet); ``cell_format`` png, exr, tif or jpg."""
    from ..anim.animation import Animation
    from ..anim.frames import FrameTask, Job, frame_hash
    from ..anim.vary import cell_scenes, check_params, first_values, grid_indices, resolve_axes
    from ..output import check_output

    axes = resolve_axes(vary, max_cells=max_cells)
    size = parse_cell(cell)
    suffix = "." + str(cell_format).lower().lstrip(".")
    check_output(Path("cell" + suffix))  # a bad format fails before anything is loaded or written
    if output is not None:
        _check_sheet_path(Path(output))
    try:
        base = _base_scene(scene, Path(from_file) if from_file is not None else None,
                           [*overrides, *first_values(axes)])
    except SceneError as err:
        _unbound_by_typo(err, axes)
        raise
    if size is None:
        w, h = int(base.render.width), int(base.render.height)
        size = (DEFAULT_CELL_WIDTH, max(1, round(DEFAULT_CELL_WIDTH * h / w)))
    base = base.replace(**{"render.width": size[0], "render.height": size[1]})
    check_params(axes, base)
    scenes = cell_scenes(base, axes)  # every cell validated (errors point into its --vary)
    sheet = Path(output) if output is not None else Path("renders") / f"{base.name or 'scene'}_explore.png"
    folder = Path(cells) if cells is not None else sheet.parent / f"{sheet.stem}_cells"
    out_cells, tasks = [], []
    for index, (position, cs) in enumerate(zip(grid_indices(axes), scenes)):
        path = folder / _cell_name(position, axes, suffix)
        values = {(".".join(a.path) if a.path[0] != "params" else "$" + a.path[1]):
                  (list(a.values[i]) if isinstance(a.values[i], tuple) else a.values[i])
                  for a, i in zip(axes, position)}
        out_cells.append(Cell(index, position, path, values, [a.label(i) for a, i in zip(axes, position)], cs))
        tasks.append(FrameTask(index, cs, path, frame_hash(cs, path)))
    source = Path(scene) if isinstance(scene, (str, Path)) else None
    anim = Animation(name=f"{base.name or 'scene'}-explore", path=source, base=base, fps=24.0, frames=len(tasks))
    job = Job(anim, str(folder / ("cell_*" + suffix)), folder, tasks)
    return ExplorePlan(base, axes, sheet, folder, out_cells, job, size)


def explore(scene, vary: Sequence[str | VarySpec], output: str | Path | None = None, *,
            overrides: Sequence[str] = (), from_file: str | Path | None = None,
            cell: str | tuple[int, int] | None = None, cells: str | Path | None = None, cell_format: str = "png",
            max_cells: int = MAX_CELLS, settings: Settings | None = None, executor=None, renderer=None,
            progress: bool = True, chunk: int = 1, retries: int | None = None,
            max_worker_failures: int | None = None, wait: bool = False, on_wait=None, force: bool = False,
            command: str | None = None, plan: ExplorePlan | None = None) -> ExploreResult:
    """Render a sheet of variations of a scene and return what was made (see plan_explore for the
    arguments that say what; the rest are the sequence job's: clbox.jobs.sequence.run).

    The cells' folder is locked for the whole job (OutputLocked names another job writing it, or
    ``wait``); cells already rendered from the same scene are kept. The sheet is written last,
    atomically, even when some cells failed (their places are marked; ``result.failed`` lists them
    and a re-run renders only those)."""
    from .lock import OutputLock
    from .sequence import job_id, run

    plan = plan or plan_explore(scene, vary, output, overrides=overrides, from_file=from_file, cell=cell,
                                cells=cells, cell_format=cell_format, max_cells=max_cells)
    lock = OutputLock(plan.folder, kind="folder", job=job_id(plan.job), command=command or " ".join(sys.argv))
    lock.acquire(wait=wait, on_wait=on_wait)
    try:
        summary = run(plan.job, settings=settings, progress=progress, renderer=renderer, executor=executor,
                      chunk=chunk, retries=retries, max_worker_failures=max_worker_failures, lock=lock, force=force)
        summary.took_over = lock.took_over
        sheet = write_sheet(plan, summary.failed)
    finally:
        lock.release()
    return ExploreResult(plan, summary, sheet, dict(summary.failed))


def write_sheet(plan: ExplorePlan, failed: dict[int, str] | None = None) -> Path | None:
    """The contact sheet of a plan's cells (the failed ones as placeholders); None if none is there."""
    from ..output import contact_sheet

    failed = failed or {}
    frames = [None if c.index in failed or not c.path.is_file() else c.path for c in plan.cells]
    if all(f is None for f in frames):
        return None
    labels = [c.lines + (["FAILED"] if c.index in failed else []) for c in plan.cells]
    try:
        plan.sheet.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise RenderError(f"cannot create the folder {plan.sheet.parent}: {err.strerror}") from None
    return contact_sheet(frames, plan.sheet, columns=plan.columns, thumb_width=plan.cell_size[0], labels=labels,
                         title=plan.title, metadata={"explore": plan.describe()})
