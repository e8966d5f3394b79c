"""``usdanim batch`` job tables: read, check and key the jobs of a CSV or YAML file.

A jobs file is a CSV table with a header row, or a YAML list of mappings with the
same keys (``.yaml``/``.yml``). One row (mapping) is one job:

- ``picture`` (required), ``mask``, ``rect`` (``x,y,w,h``), ``joints``, ``template``:
  the fit's inputs, as for ``usdanim fit``;
- ``bvh``: motions for ``animate``, several joined by ``;``;
- ``steps``: from :data:`STEPS`, joined by ``;`` (default :data:`DEFAULT_STEPS`);
- ``name``: the job's folder under OUT (default the picture's stem, with ``_<line>``
  when two jobs would share it);
- the steps' options (:data:`OPTION_COLUMNS`).

An empty cell means "not given". Relative paths are relative to the jobs file's
folder. An unknown column, a bad value or a missing file is one
:class:`~usdanim.errors.InputError` naming the file, the line and the column, and
what would fix it; nothing is run.

Every job has a **key**: the SHA-256 of the tool's version, its steps, its options
and the contents of its input files (:func:`job_key`). A job whose folder holds a
manifest with the same key and the files it lists (same sizes and hashes) is done
(:mod:`usdanim.app.batch_job`).
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from usdanim import user_values
from usdanim.errors import InputError

__all__ = [
    "STEPS",
    "DEFAULT_STEPS",
    "COLUMNS",
    "OPTION_COLUMNS",
    "Job",
    "read_jobs",
    "job_key",
    "file_digest",
]

#: The steps a job can run, in the order they run.
STEPS = ("cutout", "fit", "animate", "render", "export")
DEFAULT_STEPS = ("fit", "animate", "render")
#: The steps' options: column -> (step, what it takes).
OPTION_COLUMNS: dict[str, tuple[str, str]] = {
    "kind": ("cutout, fit", "the cut-out kind: auto, photo or drawing"),
    "weights": ("fit", "template or fitted"),
    "force": ("fit", "true to write a fit the quality gate refuses"),
    "fps": ("animate", "resample to this frame rate (1 to 10000)"),
    "start": ("animate", "first BVH frame (0-based)"),
    "end": ("animate", "last BVH frame (inclusive)"),
    "in_place": ("animate", "true: no horizontal root travel"),
    "ground_mode": ("animate", "contact or constant"),
    "render": ("render", "sheet (a contact sheet PNG, default), mp4 or gif"),
    "size": ("render", "WIDTHxHEIGHT (default 256x256)"),
    "frames": ("render", "frames on the contact sheet (default 8)"),
}
_INPUT_COLUMNS = ("picture", "mask", "rect", "joints", "template", "bvh", "steps", "name")
#: Every column a jobs file may have.
COLUMNS = _INPUT_COLUMNS + tuple(OPTION_COLUMNS)
_KINDS = ("auto", "photo", "drawing")
_TRUE, _FALSE = ("true", "yes", "1", "on"), ("false", "no", "0", "off")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


@dataclass(frozen=True)
class Job:
    """One job of a batch: its inputs (absolute paths), steps and options.

    ``line`` is the job's line in the jobs file (1-based; the header is line 1 of a
    CSV file). ``options`` maps the given :data:`OPTION_COLUMNS` to checked values
    (bool, int, float or str); a missing one takes the step's default.
    """

    index: int
    name: str
    line: int
    picture: Path
    steps: tuple[str, ...]
    mask: Path | None = None
    rect: tuple[int, int, int, int] | None = None
    joints: Path | None = None
    template: Path | None = None
    bvh: tuple[Path, ...] = ()
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def inputs(self) -> tuple[Path, ...]:
        """The job's input files (hashed into its key; never overwritten)."""
        files = (self.picture, self.mask, self.joints, self.template, *self.bvh)
        return tuple(p for p in files if p is not None)

    def describe(self) -> dict[str, Any]:
        """What the key covers, as JSON-ready values (paths by content, not by name)."""
        return {
            "steps": list(self.steps),
            "rect": list(self.rect) if self.rect else None,
            "options": {k: self.options[k] for k in sorted(self.options)},
            "bvh_names": [p.stem for p in self.bvh],
        }


def file_digest(path: str | os.PathLike[str]) -> str:
    """SHA-256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def job_key(job: Job, version: str) -> str:
    """SHA-256 (hex) of ``version``, the job's steps and options and its inputs' contents.

    The inputs are hashed by role (picture, mask, joints, template, each motion), so
    renaming or moving a file keeps the key and editing its bytes changes it.
    """
    roles = {
        "picture": job.picture,
        "mask": job.mask,
        "joints": job.joints,
        "template": job.template,
    }
    payload = {
        "tool": f"usdanim {version}",
        "job": job.describe(),
        "inputs": {k: (file_digest(p) if p is not None else None) for k, p in roles.items()},
        "bvh": [file_digest(p) for p in job.bvh],
    }
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


# -- reading --------------------------------------------------------------------------


def _rows(path: Path) -> list[tuple[int, dict[str, tuple[int, str]]]]:
    """``(line, {column: (line, text)})`` per job; InputError for a malformed file."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(
            "not a UTF-8 text file; save the jobs table as CSV or YAML", path=path
        ) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", path=path) from None
    if path.suffix.lower() in (".yaml", ".yml"):
        return _yaml_rows(path, text)
    return _csv_rows(path, text)


def _csv_rows(path: Path, text: str) -> list[tuple[int, dict[str, tuple[int, str]]]]:
    reader = csv.reader(text.splitlines())
    try:
        header = next(reader)
    except StopIteration:
        raise InputError("empty jobs table; the first row names the columns (picture, ...)",
                         path=path) from None  # fmt: skip
    except csv.Error as exc:
        raise InputError(f"not a CSV table: {exc}", path=path, line=1) from None
    names = [h.strip() for h in header]
    _check_columns(path, names, lambda i: (1, f"column {i + 1} ({names[i]!r})"))
    rows = []
    try:
        for values in reader:
            line = reader.line_num
            if not any(v.strip() for v in values):
                continue  # a blank line
            if len(values) > len(names):
                raise InputError(
                    f"{len(values)} cells but the header names {len(names)} columns; "
                    'quote cells that hold commas ("40,20,300,560")',
                    path=path,
                    line=line,
                )
            rows.append((line, {n: (line, v.strip()) for n, v in zip(names, values, strict=False)}))
    except csv.Error as exc:
        raise InputError(f"not a CSV table: {exc}", path=path, line=reader.line_num) from None
    return rows


def _yaml_rows(path: Path, text: str) -> list[tuple[int, dict[str, tuple[int, str]]]]:
    import yaml

    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        raise InputError(f"not a YAML file: {getattr(exc, 'problem', exc)}", path=path,
                         line=line) from None  # fmt: skip
    if not isinstance(root, yaml.SequenceNode):
        line = root.start_mark.line + 1 if root is not None else None
        raise InputError("expected a YAML list of jobs (- picture: ...)", path=path, line=line)
    rows = []
    for node in root.value:
        line = node.start_mark.line + 1
        if not isinstance(node, yaml.MappingNode):
            raise InputError("each job is a mapping (picture: ..., bvh: ...)", path=path, line=line)
        cells: dict[str, tuple[int, str]] = {}
        for key, value in node.value:
            name = str(key.value).strip()
            _check_columns(
                path, [name], lambda i, k=key, n=name: (k.start_mark.line + 1, f"key {n!r}")
            )
            vline = value.start_mark.line + 1
            if isinstance(value, yaml.SequenceNode):  # bvh: [a.bvh, b.bvh]
                items = [v.value for v in value.value if isinstance(v, yaml.ScalarNode)]
                cells[name] = (vline, ";".join(str(v) for v in items))
            elif isinstance(value, yaml.ScalarNode):
                cells[name] = (vline, "" if value.tag.endswith(":null") else str(value.value))
            else:
                raise InputError(f"{name}: expected a value or a list", path=path, line=vline)
        rows.append((line, cells))
    return rows


def _check_columns(path: Path, names: list[str], where) -> None:
    seen: set[str] = set()
    for i, name in enumerate(names):
        line, what = where(i)
        if name not in COLUMNS:
            raise InputError(
                f"{what}: unknown column; the columns are {', '.join(COLUMNS)} "
                "(rename or remove it)",
                path=path,
                line=line,
            )
        if name in seen:
            raise InputError(f"{what}: given twice; keep one", path=path, line=line)
        seen.add(name)


def _bool(text: str, fail) -> bool:
    low = text.lower()
    if low in _TRUE:
        return True
    if low in _FALSE:
        return False
    raise fail("expected true or false")


def _value(parse, text: str, fail):
    """``parse(text)`` (:mod:`usdanim.user_values`), its ValueError the cell's error."""
    try:
        return parse(text)
    except ValueError as exc:
        raise fail(str(exc)) from None


def _option(name: str, text: str, fail) -> Any:
    if name in ("force", "in_place"):
        return _bool(text, fail)
    if name == "kind":
        if text not in _KINDS:
            raise fail(f"expected one of {', '.join(_KINDS)}")
        return text
    if name == "weights":
        if text not in ("template", "fitted"):
            raise fail("expected template or fitted")
        return text
    if name == "ground_mode":
        if text not in ("contact", "constant"):
            raise fail("expected contact or constant")
        return text
    if name == "render":
        if text not in ("sheet", "mp4", "gif"):
            raise fail("expected sheet, mp4 or gif")
        return text
    if name in ("start", "end", "frames"):
        try:
            value = int(text)
        except ValueError:
            raise fail("expected a whole number") from None
        low = 1 if name == "frames" else 0
        if value < low or value > 1_000_000:
            raise fail(f"expected a whole number from {low}")
        return value
    if name == "fps":
        return _value(user_values.frame_rate, text, fail)
    if name == "size":
        w, h = _value(user_values.image_size, text, fail)
        return f"{w}x{h}"
    raise AssertionError(name)  # pragma: no cover - COLUMNS lists every option


def _job(path: Path, index: int, line: int, cells: dict[str, tuple[int, str]]) -> Job:
    base = path.parent

    def fail_at(column: str):
        at = cells.get(column, (line, ""))[0]

        def fail(message: str) -> InputError:
            return InputError(f"column {column}: {message}", path=path, line=at)

        return fail

    given = {k: v for k, (_, v) in cells.items() if v != ""}

    def file(column: str, text: str) -> Path:
        p = Path(text).expanduser()
        p = p if p.is_absolute() else base / p
        if not p.is_file():
            why = "is a folder" if p.is_dir() else "not found"
            raise fail_at(column)(f"{p}: {why} (paths are relative to the jobs file's folder)")
        if not os.access(p, os.R_OK):
            raise fail_at(column)(f"{p}: not readable (check its permissions)")
        return p

    if "picture" not in given:
        raise fail_at("picture")("missing: every job needs a picture")
    steps: tuple[str, ...] = DEFAULT_STEPS
    if "steps" in given:
        named = [s.strip().lower() for s in given["steps"].split(";") if s.strip()]
        bad = [s for s in named if s not in STEPS]
        if bad or not named:
            raise fail_at("steps")(
                f"unknown step {bad[0]!r}; use {', '.join(STEPS)} joined by ;" if bad
                else f"no step given; use {', '.join(STEPS)} joined by ;"
            )  # fmt: skip
        steps = tuple(s for s in STEPS if s in named)
    needs_fit = [s for s in steps if s in ("animate", "render", "export")]
    if needs_fit and "fit" not in steps:
        raise fail_at("steps")(f"{needs_fit[0]} needs the fit; add fit to the steps")
    bvh = tuple(file("bvh", t.strip()) for t in given.get("bvh", "").split(";") if t.strip())
    if "animate" in steps and not bvh:
        raise fail_at("bvh")("the animate step needs a motion; give bvh, or drop animate")
    if bvh and "animate" not in steps:
        raise fail_at("bvh")("motions are given but the steps have no animate; add it")
    if len({p.stem for p in bvh}) != len(bvh):
        raise fail_at("bvh")("two motions have the same file name; rename one")
    rect = None
    if "rect" in given:
        rect = _value(user_values.rectangle, given["rect"], fail_at("rect"))
    if "mask" in given and rect is not None:
        raise fail_at("rect")("give mask or rect, not both")
    options = {}
    for name in OPTION_COLUMNS:
        if name in given:
            options[name] = _option(name, given[name], fail_at(name))
    if "start" in options and "end" in options and options["end"] < options["start"]:
        raise fail_at("end")("the last frame is before the first (start)")
    name = given.get("name", "")
    if name and not _NAME.match(name):
        raise fail_at("name")(
            "letters, digits, '.', '_' and '-' only, starting with one of the first two"
        )
    return Job(
        index=index,
        name=name,
        line=line,
        picture=file("picture", given["picture"]),
        steps=steps,
        mask=file("mask", given["mask"]) if "mask" in given else None,
        rect=rect,
        joints=file("joints", given["joints"]) if "joints" in given else None,
        template=file("template", given["template"]) if "template" in given else None,
        bvh=bvh,
        options=options,
    )


def read_jobs(path: str | os.PathLike[str]) -> list[Job]:
    """The jobs of a CSV or YAML jobs file (module notes), named and checked.

    InputError (file, line, column, the fix) for the first problem found; a file with
    no job is one too.
    """
    from dataclasses import replace

    p = Path(path)
    if not p.is_file():
        raise InputError("jobs file not found" if not p.exists() else "expected a jobs file, "
                         "found a folder", path=p)  # fmt: skip
    jobs = [_job(p, i, line, cells) for i, (line, cells) in enumerate(_rows(p))]
    if not jobs:
        raise InputError("the jobs table holds no job; add a row with a picture", path=p)
    taken: dict[str, Job] = {}
    named = []
    for job in jobs:
        name = job.name or _safe(job.picture.stem)
        if name in taken and job.name:
            raise InputError(
                f"column name: {name!r} is also the name of the job on line "
                f"{taken[name].line}; names must be unique",
                path=p,
                line=job.line,
            )
        if name in taken:
            name = f"{name}_{job.line}"
        if name in taken:
            raise InputError(f"column name: two jobs would be named {name!r}; name them",
                             path=p, line=job.line)  # fmt: skip
        job = replace(job, name=name)
        taken[name] = job
        named.append(job)
    return named


def _safe(stem: str) -> str:
    text = re.sub(r"[^A-Za-z0-9._-]+", "_", stem).strip("._-")
    return text if text and text[0].isalnum() else f"job_{text}"
