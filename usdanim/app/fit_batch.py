"""``usdanim fit --image DIR -o OUTDIR/``: fit every character found in a folder.

:func:`plan_fit_batch` lists the characters of a folder, one level deep and
sorted by name; each is a :class:`PlannedCharacter`:

- **AnimatedDrawings layout**: a subfolder holding ``texture.png`` (the
  picture), ``mask.png`` (the cut-out) and ``char_cfg.yaml`` (the 2D joints),
  named after the subfolder. A subfolder without all three is skipped (logged
  at info level).
- **Loose pictures**: a ``.png .jpg .jpeg .tif .tiff .exr`` file in the folder
  whose stem does not end in ``_mask``, named after its stem, with optional
  sidecars beside it: ``<stem>_mask.png`` (the cut-out; without it the
  automatic cut-out runs) and ``<stem>_joints.json`` (our joints JSON or COCO
  keypoints) or ``<stem>_joints.yaml`` (an AnimatedDrawings char_cfg).

Each character is written to ``OUTDIR/<name>.<format>`` with its side files
(``<name>_texture.png``, ``_plate.png``, ``_mask.png``, ``_fit.png``,
``_skeleton.png``, and ``<name>.usdz`` with ``usdz``), the same bytes a
single ``usdanim fit --image ... -o OUTDIR/<name>.<format>`` writes.

:func:`fit_many` fits them, in worker processes when ``jobs > 1`` (spawned,
the template loaded once per worker), and yields one :class:`FitBatchResult`
per character as it finishes; a failed character (bad picture or sidecar, a
fit that fails, a fit the quality gate refuses without ``force``) is reported in
its result and leaves no file, the others go on (:mod:`usdanim.app.batch`).
Results carry their place in the plan, so callers can report them in plan
order whatever ``jobs`` is.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from usdanim.errors import InputError, OutputError, UsdanimError
from usdanim.logtag import tagged_log
from usdanim.names import USD_SUFFIXES

if TYPE_CHECKING:
    from usdanim.fit.prepared import PreparedTemplate
    from usdanim.template.model import Template

__all__ = [
    "PICTURE_SUFFIXES",
    "AD_FILES",
    "PlannedCharacter",
    "FitBatchResult",
    "find_characters",
    "plan_fit_batch",
    "fit_one",
    "fit_many",
]

log = logging.getLogger(__name__)

#: Suffixes of the loose pictures a folder is searched for (lower case).
PICTURE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".exr")
#: The files of an AnimatedDrawings character folder: picture, mask, joints.
AD_FILES = ("texture.png", "mask.png", "char_cfg.yaml")
_JOINT_SIDECARS = ("_joints.json", "_joints.yaml")


@dataclass(frozen=True)
class PlannedCharacter:
    """One character of a batch: its input files and its output stage.

    ``mask`` and ``joints`` are None when the character has none (the
    automatic cut-out runs; the fit starts from the template's rest pose).
    ``problem`` is a reason the character cannot be fitted found while
    planning (e.g. two joints sidecars), reported as its failure.
    """

    index: int
    name: str
    image: Path
    output: Path
    mask: Path | None = None
    joints: Path | None = None
    layout: str = "picture"  # "picture" or "animated-drawings"
    problem: str | None = None

    @property
    def inputs(self) -> tuple[Path, ...]:
        """The character's input files (never overwritten)."""
        return tuple(p for p in (self.image, self.mask, self.joints) if p is not None)


@dataclass(frozen=True)
class FitBatchResult:
    """The outcome of fitting one planned character.

    ``files`` are the files written, by role (see
    :func:`usdanim.app.fit_run.write_fitted`), empty on failure; ``summary`` a
    short description of the fit. ``error`` is the one-line message of a
    failure, naming the file (None on success); ``detail`` a traceback for
    unexpected errors (bugs), else None.
    """

    index: int
    name: str
    image: str
    output: str
    files: tuple[tuple[str, str], ...] = ()
    summary: str = ""
    error: str | None = None
    detail: str | None = None


def _is_picture(path: Path) -> bool:
    return (
        path.is_file()
        and not path.name.startswith(".")
        and path.suffix.lower() in PICTURE_SUFFIXES
        and not path.stem.lower().endswith("_mask")
    )


def find_characters(folder: str | os.PathLike[str]) -> list[PlannedCharacter]:
    """The characters in ``folder`` (module notes), sorted by name, without outputs.

    Returned with ``output`` set to the bare name (``Path(name)``);
    :func:`plan_fit_batch` places them. InputError if ``folder`` is not a
    folder or two entries would have the same name.
    """
    root = Path(folder)
    if not root.is_dir():
        raise InputError("expected a folder of pictures", path=root)
    found: dict[str, PlannedCharacter] = {}
    for entry in sorted(root.iterdir(), key=lambda p: p.name):
        if entry.name.startswith("."):
            continue
        item: PlannedCharacter | None = None
        if entry.is_dir():
            files = [entry / n for n in AD_FILES]
            missing = [f.name for f in files if not f.is_file()]
            if missing:
                log.info(
                    "%s: skipped (not an AnimatedDrawings character folder: no %s)",
                    entry,
                    ", ".join(missing),
                )
                continue
            picture, mask, joints = files
            item = PlannedCharacter(
                0, entry.name, picture, Path(entry.name), mask, joints, "animated-drawings"
            )
        elif _is_picture(entry):
            stem = entry.stem
            mask = entry.with_name(f"{stem}_mask.png")
            sidecars = [entry.with_name(stem + s) for s in _JOINT_SIDECARS]
            sidecars = [p for p in sidecars if p.is_file()]
            problem = None
            if len(sidecars) > 1:
                problem = (
                    f"{entry}: two joints sidecars ({sidecars[0].name} and {sidecars[1].name}); "
                    "keep one"
                )
            item = PlannedCharacter(
                0,
                stem,
                entry,
                Path(stem),
                mask if mask.is_file() else None,
                sidecars[0] if sidecars else None,
                "picture",
                problem,
            )
        if item is None:
            continue
        if item.name in found:
            raise InputError(
                f"{found[item.name].image} and {item.image} would both be written as "
                f"{item.name!r}; rename one",
                path=root,
            )
        found[item.name] = item
    return [found[name] for name in sorted(found)]


def plan_fit_batch(
    folder: str | os.PathLike[str], out_dir: str | os.PathLike[str], suffix: str = ".usda"
) -> list[PlannedCharacter]:
    """The characters of ``folder`` with their outputs ``out_dir/<name><suffix>``.

    InputError if ``suffix`` is not a USD format, ``out_dir`` is a file or the
    input folder itself (its outputs would be read as pictures on the next
    run), or ``folder`` holds no character. Nothing is created.
    """
    from usdanim.usd.stage import check_usd_suffix

    check_usd_suffix(Path("x" + suffix))
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError("with a folder of pictures, -o must be a folder, not a file", path=out)
    if out.suffix.lower() in USD_SUFFIXES and not out.is_dir():
        raise InputError(
            "with a folder of pictures, -o must be a folder (OUTDIR/); "
            "--format chooses the stages' format",
            path=out,
        )
    if Path(folder).is_dir() and out.resolve() == Path(folder).resolve():
        raise InputError(
            "write the characters into another folder than the pictures "
            "(their outputs would be read as pictures on the next run)",
            path=out,
        )
    found = find_characters(folder)
    if not found:
        raise InputError(
            "folder holds no character: expected pictures (" + " ".join(PICTURE_SUFFIXES) + ") "
            "or AnimatedDrawings subfolders (" + ", ".join(AD_FILES) + ")",
            path=folder,
        )
    plan = []
    for k, item in enumerate(found):
        plan.append(
            PlannedCharacter(
                k,
                item.name,
                item.image,
                out / (item.name + suffix),
                item.mask,
                item.joints,
                item.layout,
                item.problem,
            )
        )
    return plan


def _error_line(exc: Exception, image: Path) -> str:
    """One line naming a file: the error's own, else the character's picture."""
    if isinstance(exc, (InputError, OutputError)) and exc.path is not None:
        return str(exc)  # names its own file (an output, for a write error)
    return f"{image}: {exc}"


def fit_one(
    item: PlannedCharacter,
    template: Template | PreparedTemplate,
    template_source: str | None,
    *,
    kind: str = "auto",
    usdz: bool = False,
    force: bool = False,
    weights: str = "template",
    shape: str = "inflated",
) -> FitBatchResult:
    """Fit and write one planned character; never raises for a bad character.

    ``template`` is the :class:`~usdanim.template.model.Template` every
    character is fitted to (loaded once; a :class:`~usdanim.fit.prepared.PreparedTemplate`
    keeps its template-only work from one character to the next), ``template_source`` its file
    (None: the built-in one); ``weights`` and ``shape`` as for
    :func:`usdanim.app.fit_run.fit_picture`. Returns the files written, or the error. A
    character the quality gate refuses (:func:`usdanim.fit.quality.gate`) is
    an error naming its picture, with nothing written, unless ``force``: then
    it is written with a warning, as a single ``usdanim fit --force`` does.
    """

    def failed(message: str, detail: str | None = None) -> FitBatchResult:
        return FitBatchResult(
            item.index, item.name, str(item.image), str(item.output), error=message, detail=detail
        )

    if item.problem is not None:
        return failed(item.problem)
    # the fit's own warnings (e.g. a clamped thickness ratio) name the character
    with tagged_log(item.name):
        return _fit_one(item, template, template_source, kind=kind, usdz=usdz, force=force,
                        weights=weights, shape=shape, failed=failed)  # fmt: skip


def _fit_one(
    item, template, template_source, *, kind, usdz, force, weights, shape, failed
) -> FitBatchResult:
    from usdanim.app.batch import guarded
    from usdanim.app.fit_run import fit_picture, write_fitted
    from usdanim.fileio import check_not_input, check_readable

    inputs = [*item.inputs]
    if template_source is not None:
        inputs.append(Path(template_source))

    def work():
        log.info("fitting %s (%s)", item.name, item.image)
        for path in item.inputs:
            check_readable(path)
        check_not_input(item.output, inputs)
        character = fit_picture(
            item.image,
            template=template,
            template_source=template_source,
            mask=item.mask,
            kind=kind,
            joints=item.joints,
            weights=weights,
            shape=shape,
        )
        if character.refusal is not None:  # the quality gate, as for one picture
            if not force:
                raise InputError(character.refusal, path=item.image)
            log.warning("%s: written anyway (--force): %s", item.image, character.refusal)
        return character, write_fitted(character, item.output, inputs=inputs, usdz=usdz)

    done, error, detail = guarded(work, item.image, lambda exc: _error_line(exc, item.image))
    if done is None:
        return failed(error, detail)
    character, files = done
    from usdanim.fit.body.pipeline import BodyFit

    r = character.fit
    if isinstance(r, BodyFit):
        summary = (
            f"{r.posed.n_points} vertices, {r.posed.n_joints} joints, {len(r.silhouette)} "
            f"silhouette vertices, {len(r.anchors)} {r.anchor_source} correspondences"
        )
    else:
        summary = f"a flat character, {len(r.points)} vertices, {r.posed.n_joints} joints"
    return FitBatchResult(
        item.index,
        item.name,
        str(item.image),
        str(item.output),
        tuple((k, str(v)) for k, v in files.items()),
        summary,
    )


# The template of a worker process, loaded and prepared once by _init_worker:
# (template, source) or the error message of loading it.
_worker_template: tuple[PreparedTemplate, str | None] | str | None = None


def _init_worker(template: str | None) -> None:
    """Worker set-up (after :func:`usdanim.app.workers.log_to_stderr`): load the template once."""
    from usdanim.app.fit_run import load_fit_template
    from usdanim.fit.prepared import PreparedTemplate

    global _worker_template
    try:
        tpl, source = load_fit_template(template)
        _worker_template = PreparedTemplate(tpl), source
    except UsdanimError as exc:  # checked by the caller first; kept, not raised, to be safe
        _worker_template = str(exc)


def _fit_in_worker(
    item: PlannedCharacter, kind: str, usdz: bool, force: bool, weights: str, shape: str
) -> FitBatchResult:
    loaded = _worker_template
    if not isinstance(loaded, tuple):
        message = loaded or "the worker has no template (internal error)"
        return FitBatchResult(
            item.index, item.name, str(item.image), str(item.output), error=message
        )
    return fit_one(item, loaded[0], loaded[1], kind=kind, usdz=usdz, force=force,
                   weights=weights, shape=shape)  # fmt: skip


def fit_many(
    plan: list[PlannedCharacter],
    template: str | os.PathLike[str] | None = None,
    *,
    kind: str = "auto",
    usdz: bool = False,
    jobs: int = 1,
    force: bool = False,
    weights: str = "template",
    shape: str = "inflated",
) -> Iterator[FitBatchResult]:
    """Fit every planned character; returns an iterator of results as characters finish.

    ``template`` is a template file, None for the built-in one. It is loaded
    here, before any character is fitted (a bad template is one InputError
    raised by this call, not one per character): the template used in this
    process with ``jobs == 1``; with ``jobs > 1`` a template file is only
    checked here and every worker (a spawned process, so no USD thread state
    is forked) loads it once (:func:`usdanim.app.batch.run_batch`). Never stops
    at a failed character. Each character's files are the same bytes whatever
    ``jobs``. The output folders must exist when iteration starts. ``force``
    writes the characters the quality gate refuses (see :func:`fit_one`);
    ``weights`` (``"template"`` or ``"fitted"``) binds every character as
    ``usdanim fit --weights`` does, ``shape`` makes each as ``--shape`` does.
    """
    from usdanim.app.batch import check_jobs, in_process, run_batch
    from usdanim.app.fit_run import load_fit_template
    from usdanim.fit.bind import WEIGHTS

    check_jobs(jobs)
    if weights not in WEIGHTS:
        raise ValueError(f"weights must be one of {WEIGHTS}, got {weights!r}")
    path = None if template is None else str(template)
    from usdanim.fit.flat.pipeline import SHAPES

    if shape not in SHAPES:
        raise ValueError(f"shape must be one of {SHAPES}, got {shape!r}")
    calls = [(item, kind, usdz, force, weights, shape) for item in plan]
    if in_process(jobs, len(plan)):
        from usdanim.fit.prepared import PreparedTemplate

        tpl, source = load_fit_template(path)
        prepared = PreparedTemplate(tpl)

        def local(item, kind, usdz, force, weights, shape):
            return fit_one(item, prepared, source, kind=kind, usdz=usdz, force=force,
                           weights=weights, shape=shape)  # fmt: skip

        return run_batch(_fit_in_worker, calls, jobs=jobs, local=local)
    if path is not None:
        load_fit_template(path)  # a bad template: one error now, not one per character
    return run_batch(_fit_in_worker, calls, jobs=jobs, setup=_init_worker, setup_args=(path,))
