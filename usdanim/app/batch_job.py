"""One ``usdanim batch`` job, end to end, in a worker: its steps, its folder, its manifest.

A job (:class:`usdanim.app.jobs.Job`) writes the folder ``OUT/<name>/``:

- ``cutout``: ``cutout.usda`` with ``cutout_plate.png`` and ``cutout_overlay.png``
  (as ``usdanim cutout``);
- ``fit``: ``character.usda`` with its ``character_*.png`` files (as ``usdanim fit``);
- ``animate``: ``<motion>.usdc`` for each BVH (as ``usdanim animate``);
- ``render``: ``<motion>_sheet.png`` (a contact sheet), ``<motion>.mp4`` or
  ``<motion>.gif`` for each animated stage, ``character_still.png`` without animate;
- ``export``: ``<motion>.glb`` for each animated stage, ``character.glb`` without;
- ``job.json``: the manifest (:func:`manifest_problem` reads it back): the job's key,
  the tool's version, each output's size and SHA-256, the fit's quality, the time.

Every file is first written into a hidden work folder ``OUT/.usdanim.job.<name>.XXXX/``
(at the depth of the job's folder, so that the relative paths the stages record hold);
only when every step has succeeded does the whole folder go into place (a rename, the
previous folder of that name moved aside and removed), so a job's folder is always a
whole run of one key, and a failed, killed or stopped job leaves only its work folder,
which the next run removes (:func:`sweep_work_folders`). :func:`run_job` never raises
for a bad job: its result carries the one-line error.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from usdanim.app.jobs import file_digest
from usdanim.errors import InputError, UsdanimError

if TYPE_CHECKING:
    from usdanim.app.jobs import Job
    from usdanim.fit.prepared import PreparedTemplate

__all__ = [
    "MANIFEST",
    "WORK_PREFIX",
    "JobResult",
    "run_job",
    "manifest_problem",
    "read_manifest",
    "sweep_work_folders",
]

log = logging.getLogger(__name__)

MANIFEST = "job.json"
WORK_PREFIX = ".usdanim.job."
_SHEET_FRAMES = 8
_SIZE = "256x256"


@dataclass(frozen=True)
class JobResult:
    """What one job did: ``status`` ``done`` or ``failed`` (``error`` its one line).

    ``outputs`` are paths relative to the batch's OUT folder; ``quality`` the fit's
    record (``iou``, ``stretch``, ``joint_residual``, ``distortion``, ``gate``: pass,
    refused or forced) when the fit ran; ``reused``: done by an earlier run, not redone;
    ``worker``: the worker that ran it; ``detail`` a traceback for a bug.
    """

    index: int
    name: str
    key: str
    status: str
    seconds: float = 0.0
    error: str | None = None
    outputs: tuple[str, ...] = ()
    thumbnail: str | None = None
    quality: dict[str, Any] = field(default_factory=dict)
    steps: dict[str, float] = field(default_factory=dict)
    reused: bool = False
    worker: str = ""
    detail: str | None = None


# -- the worker's template, loaded and prepared once per process and template ----------

_TEMPLATES: dict[str | None, tuple[PreparedTemplate, str | None]] = {}
_LOGGING: list[int] = []


def _template(path: Path | None) -> tuple[PreparedTemplate, str | None]:
    from usdanim.app.fit_run import load_fit_template
    from usdanim.fit.prepared import PreparedTemplate

    key = None if path is None else str(path)
    if key not in _TEMPLATES:
        template, source = load_fit_template(key)
        _TEMPLATES[key] = PreparedTemplate(template), source
    return _TEMPLATES[key]


def _log_once(level: int) -> None:
    if _LOGGING and _LOGGING[0] == level:
        return
    import cv2

    from usdanim.app.workers import log_to_stderr

    log_to_stderr(level)
    _LOGGING[:] = [level]
    # one job at a time per worker, and one worker per core: OpenCV's own pool of a
    # thread per core would make two workers on two cores four threads
    cv2.setNumThreads(1)


# -- the steps ---------------------------------------------------------------------


def _cutout(job: Job, work: Path) -> None:
    from usdanim.app.cutout import prepare_picture, write_outputs

    prepared = prepare_picture(
        job.picture, mask=job.mask, rect=job.rect, kind=job.options.get("kind", "auto")
    )
    write_outputs(prepared, work / "cutout.usda", source=job.picture)


def _fit(job: Job, work: Path, quality: dict[str, Any]) -> None:
    """The fit, written into ``work``; ``quality`` gets its record (also when refused)."""
    from usdanim.app.fit_run import fit_picture, write_fitted

    prepared, source = _template(job.template)
    character = fit_picture(
        job.picture,
        template=prepared,
        template_source=source,
        mask=job.mask,
        rect=job.rect,
        kind=job.options.get("kind", "auto"),
        joints=job.joints,
        weights=job.options.get("weights", "template"),
    )
    q = character.quality
    if q is not None:
        quality.update(
            iou=round(float(q.iou), 4),
            stretch=round(float(q.stretch), 4),
            joint_residual=round(float(q.joint_residual), 4),
            distortion=round(float(q.distortion), 4),
        )
    quality["gate"] = "pass"
    if character.refusal is not None:
        if not job.options.get("force", False):
            quality["gate"] = "refused"
            why = character.refusal.replace("--force", "force=true in the jobs file")
            raise InputError(why.replace("--joints", "joints").replace("--template", "template"),
                             path=job.picture)  # fmt: skip
        log.warning("%s: written anyway (force): %s", job.picture, character.refusal)
        quality["gate"] = "forced"
    write_fitted(character, work / "character.usda", inputs=job.inputs)


def _animate(job: Job, work: Path) -> list[Path]:
    from usdanim.app.animate import AnimateOptions, animate

    o = job.options
    options = AnimateOptions(
        fps=o.get("fps"),
        start=o.get("start"),
        end=o.get("end"),
        in_place=o.get("in_place", False),
        ground_mode=o.get("ground_mode", "contact"),
    )
    out = []
    for bvh in job.bvh:
        result = animate(work / "character.usda", [bvh], work / f"{bvh.stem}.usdc", options)
        out += list(result.outputs)
    return out


def _render(stage_path: Path, target: Path, kind: str, size: str, count: int) -> None:

    from usdanim.render import output
    from usdanim.usd.evaluate import time_range
    from usdanim.usd.render_stage import RenderSession
    from usdanim.usd.stage import open_stage

    stage = open_stage(stage_path)
    start, end, _ = time_range(stage)
    times = [start + i for i in range(int(end - start) + 1)]
    if kind == "still":
        times = times[:1]
    elif kind == "sheet":
        times = [times[i] for i in output.sheet_indices(len(times), count)]
    w, h = (int(v) for v in size.lower().split("x"))
    session = RenderSession(
        stage, times, size=(w, h), transparent=kind == "still", source=str(stage_path)
    )
    as_kind = {"mp4": "movie", "gif": "movie", "sheet": "sheet", "still": "image"}[kind]
    output.write_frames(target, as_kind, session.frames(times), fps=session.fps)


def _renders(job: Job, work: Path, stages: list[Path]) -> list[Path]:
    kind = job.options.get("render", "sheet")
    size = job.options.get("size", _SIZE)
    count = job.options.get("frames", _SHEET_FRAMES)
    out = []
    if not stages:
        target = work / "character_still.png"
        _render(work / "character.usda", target, "still", size, count)
        return [target]
    for stage in stages:
        suffix = {"sheet": "_sheet.png", "mp4": ".mp4", "gif": ".gif"}[kind]
        target = work / f"{stage.stem}{suffix}"
        _render(stage, target, kind, size, count)
        out.append(target)
    return out


def _export(work: Path, stages: list[Path]) -> list[Path]:
    from usdanim.usd.gltf_export import export_gltf

    out = []
    for stage in stages or [work / "character.usda"]:
        target = work / f"{stage.stem}.glb"
        export_gltf(stage, target)
        out.append(target)
    return out


# -- a job ---------------------------------------------------------------------------


def _place(work: Path, final: Path) -> None:
    """Rename the finished ``work`` folder to ``final``, replacing an earlier one."""
    old = None
    if final.exists():
        old = Path(tempfile.mkdtemp(prefix=WORK_PREFIX + "old.", dir=final.parent))
        os.replace(final, old / final.name)
    os.replace(work, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"pid {os.getpid()}"


def run_job(
    job: Job, key: str, out_dir: str, version: str, level: int = logging.WARNING
) -> JobResult:
    """Run ``job``'s steps into ``out_dir/<name>/`` (module notes); never raises for a bad job.

    ``key`` is :func:`usdanim.app.jobs.job_key` of the job, written to its manifest with
    ``version``; ``level`` the log level of this worker's usdanim log on stderr.
    """
    from usdanim.logtag import tagged_log

    _log_once(level)
    started = time.perf_counter()
    out = Path(out_dir)
    final = out / job.name
    steps: dict[str, float] = {}
    quality: dict[str, Any] = {}
    work: Path | None = None
    step = "start"
    try:
        with tagged_log(job.name):
            # the work folder is at the depth of the job's folder, so the relative paths
            # the stages record (the picture, the template) hold once it is renamed
            work = Path(tempfile.mkdtemp(prefix=f"{WORK_PREFIX}{job.name}.", dir=out))
            os.chmod(work, 0o777 & ~_umask())  # mkdtemp's 0700 would shut out the studio
            stages: list[Path] = []
            for step in job.steps:
                t = time.perf_counter()
                if step == "cutout":
                    _cutout(job, work)
                elif step == "fit":
                    _fit(job, work, quality)
                elif step == "animate":
                    stages = _animate(job, work)
                elif step == "render":
                    _renders(job, work, stages)
                elif step == "export":
                    _export(work, stages)
                steps[step] = round(time.perf_counter() - t, 3)
            files = sorted(p for p in work.rglob("*") if p.is_file())
            seconds = round(time.perf_counter() - started, 3)
            manifest = {
                "job": job.name,
                "key": key,
                "tool": f"usdanim {version}",
                "steps": list(job.steps),
                "seconds": seconds,
                "quality": quality,
                "outputs": {
                    p.relative_to(work).as_posix(): {
                        "size": p.stat().st_size,
                        "sha256": file_digest(p),
                    }
                    for p in files
                },
            }
            text = json.dumps(manifest, indent=2, sort_keys=True) + "\n"
            (work / MANIFEST).write_text(text, encoding="utf-8")
            _place(work, final)
    except (UsdanimError, OSError, ValueError) as exc:
        return _failed(job, key, started, f"{step}: {_line(exc)}", work, steps, quality)
    except Exception as exc:  # a bug: its traceback goes into the report's JSON
        import traceback

        return _failed(job, key, started, f"{step}: internal error: {exc!r}", work, steps,
                       quality, traceback.format_exc())  # fmt: skip
    return _done(job, key, out, manifest, steps)


def _line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _failed(job, key, started, error, work, steps, quality, detail=None) -> JobResult:
    if work is not None:
        shutil.rmtree(work, ignore_errors=True)
    return JobResult(job.index, job.name, key, "failed", round(time.perf_counter() - started, 3),
                     error, quality=quality, steps=steps, worker=_worker_name(),
                     detail=detail)  # fmt: skip


def _thumbnail(name: str, outputs: list[str]) -> str | None:
    for suffix in ("_sheet.png", "_still.png", "_fit.png"):
        for rel in outputs:
            if rel.endswith(suffix):
                return f"{name}/{rel}"
    return None


def _done(job: Job, key: str, out: Path, manifest: dict, steps: dict, reused=False) -> JobResult:
    rel = sorted(manifest["outputs"])
    return JobResult(
        job.index,
        job.name,
        key,
        "done",
        float(manifest.get("seconds", 0.0)),
        None,
        tuple(f"{job.name}/{r}" for r in [*rel, MANIFEST]),
        _thumbnail(job.name, rel),
        dict(manifest.get("quality", {})),
        steps,
        reused,
        "" if reused else _worker_name(),
    )


# -- reruns ---------------------------------------------------------------------------


def read_manifest(folder: Path) -> dict | None:
    """The manifest of a job folder, or None when it has none (or an unreadable one)."""
    try:
        data = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def manifest_problem(folder: Path, key: str) -> str | None:
    """Why ``folder`` is not a valid finished run of ``key`` (None: it is, skip the job)."""
    data = read_manifest(folder)
    if data is None:
        return "no manifest"
    if data.get("key") != key:
        return "its inputs, options or the tool changed"
    outputs = data.get("outputs")
    if not isinstance(outputs, dict) or not outputs:
        return "a manifest without outputs"
    for rel, entry in outputs.items():
        path = folder / rel
        try:
            if path.stat().st_size != entry["size"] or file_digest(path) != entry["sha256"]:
                return f"{rel} changed"
        except (OSError, KeyError, TypeError):
            return f"{rel} is missing"
    return None


def reused_result(job: Job, key: str, out: Path) -> JobResult | None:
    """The result of an earlier run of ``job`` in ``out`` when it is done and valid."""
    folder = out / job.name
    if manifest_problem(folder, key) is not None:
        return None
    manifest = read_manifest(folder)
    assert manifest is not None
    return _done(job, key, out, manifest, {}, reused=True)


def sweep_work_folders(out: Path) -> int:
    """Remove the work folders a stopped or killed run left in ``out``; how many."""
    n = 0
    for entry in out.glob(WORK_PREFIX + "*"):
        if entry.is_dir():
            shutil.rmtree(entry, ignore_errors=True)
            n += 1
    return n
