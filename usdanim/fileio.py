"""Safe outputs: one transaction for every file a run writes.

Every output of a run (stage, textures, plate, overlays, media, frame folders,
usdz staging) is written under its own name into a hidden staging folder
(``.usdanim.<host>-<pid>.XXXX/``) inside the target's folder, so files that refer to each
other by relative path (a stage and its textures) still find each other, and
writers that choose a format by suffix still do. Only when every writer has
finished and closed without error are the files renamed into place (one
``os.replace`` each, on the same file system); on any error or signal the
staging folders are removed and no existing file is touched. An input is
never overwritten (:func:`check_not_input`). A staging folder that a killed run
(SIGKILL, a lost machine) could not remove is removed by the next run that writes
into the same folder on the same machine (:func:`sweep_dead_staging`), and an output
folder a run made goes again if the run stops before writing in it
(:func:`output_folder`).

Use :func:`transaction` around a run (the CLI does), :func:`atomic_output` for
each file, :func:`staged_folder` for a folder of files, :func:`resolve` to
read an output written earlier in the same run. Outside a transaction,
:func:`atomic_output` is a transaction of its own file.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from usdanim.errors import InputError, OutputError

__all__ = [
    "atomic_output",
    "check_not_input",
    "check_readable",
    "current",
    "discard",
    "resolve",
    "scratch_folder",
    "staged_folder",
    "transaction",
    "Transaction",
    "STAGING_PREFIX",
    "output_folder",
    "sweep_dead_staging",
]

STAGING_PREFIX = ".usdanim."


def _owner_prefix(pid: int | None = None) -> str:
    """``.usdanim.<host>-<pid>.``: whose staging folder it is (for :func:`sweep_dead_staging`)."""
    import socket

    host = "".join(c if c.isalnum() or c in "-_" else "_" for c in socket.gethostname()) or "host"
    return f"{STAGING_PREFIX}{host}-{os.getpid() if pid is None else pid}."


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # someone else's process
        return True
    return True


def sweep_dead_staging(folder: str | os.PathLike[str]) -> int:
    """Remove the staging folders in ``folder`` that a run on this machine left when it
    was killed (its process is gone); how many. Other machines' (a shared folder) and
    live runs' are left alone."""
    mine = _owner_prefix(0)[: -len("0.")]  # .usdanim.<host>-
    removed = 0
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return 0
    for entry in entries:
        if not entry.name.startswith(mine):
            continue
        pid_text = entry.name[len(mine) :].split(".", 1)[0]
        if not pid_text.isdigit() or int(pid_text) == os.getpid() or _alive(int(pid_text)):
            continue
        if entry.is_dir(follow_symlinks=False):
            shutil.rmtree(entry.path, ignore_errors=True)
            removed += 1
    return removed


@contextlib.contextmanager
def output_folder(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Create the folder ``path`` (and its parents) if missing; if the block fails or is
    interrupted and the folders it created are still empty, remove them again."""
    target = Path(path)
    created = []
    p = target.absolute()
    while not p.exists():
        created.append(p)
        p = p.parent
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError.from_os(target, exc) from None
    try:
        yield target
    except BaseException:
        for folder in created:  # the deepest first
            try:
                folder.rmdir()  # only when empty
            except OSError:
                break
        raise


def check_readable(path: str | os.PathLike[str], what: str = "file") -> Path:
    """Return ``path`` as a Path, or raise InputError if it is not a readable file."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{what} not found", path=p)
    if p.is_dir():
        raise InputError(f"expected a {what}, found a folder", path=p)
    if not os.access(p, os.R_OK):
        raise InputError(f"{what} is not readable (check its permissions)", path=p)
    return p


def check_not_input(
    output: str | os.PathLike[str], inputs: Iterable[str | os.PathLike[str]]
) -> None:
    """Raise InputError if ``output`` is the same file as any of ``inputs``."""
    out = Path(output).resolve()
    for src in inputs:
        if Path(src).resolve() == out:
            raise InputError(
                "output would overwrite an input; choose another output path", path=output
            )


def _folder_of(target: Path) -> Path:
    return target.parent if str(target.parent) else Path(".")


_SWEPT: set[Path] = set()  # folders swept by this process


class Transaction:
    """The files of one run: staged in hidden folders, renamed into place by :meth:`commit`."""

    def __init__(self) -> None:
        self._staging: dict[Path, Path] = {}  # real folder (resolved) -> its staging folder
        self._files: dict[Path, tuple[Path, Path]] = {}  # resolved target -> (staged, target)
        self._folders: dict[Path, tuple[Path, Path]] = {}  # same, for folders of files

    def _staging_for(self, folder: Path, target: Path) -> Path:
        key = folder.resolve()
        if key in self._staging:
            return self._staging[key]
        if not folder.exists():
            raise InputError("output folder does not exist; create it first", path=folder)
        if not folder.is_dir():
            raise OutputError(target, "the folder it goes in is a file, not a folder")
        if key not in _SWEPT:  # a killed run's staging folders go on the next run's first write
            _SWEPT.add(key)
            sweep_dead_staging(folder)
        try:
            staging = Path(tempfile.mkdtemp(prefix=_owner_prefix(), dir=folder))
        except OSError as exc:
            raise OutputError.from_os(target, exc) from None
        self._staging[key] = staging
        return staging

    @staticmethod
    def _check_name(target: Path, folder: Path) -> None:
        try:
            limit = os.pathconf(folder, "PC_NAME_MAX")
        except (OSError, ValueError):
            limit = 255
        if len(os.fsencode(target.name)) > limit:
            raise OutputError(target, f"file name too long (more than {limit} bytes)")

    def stage(self, path: str | os.PathLike[str]) -> Path:
        """The staged path of the file ``path`` (created by the caller's writer)."""
        target = Path(path)
        folder = _folder_of(target)
        self._check_name(target, folder)
        staging = self._staging_for(folder, target)
        staged = staging / target.name
        self._files[target.resolve()] = (staged, target)
        return staged

    def stage_folder(self, path: str | os.PathLike[str]) -> Path:
        """A staged, empty folder whose files are moved into the folder ``path`` at commit."""
        target = Path(path)
        if target.exists() and not target.is_dir():
            raise InputError("the output exists and is not a folder", path=target)
        parent = target.resolve().parent
        self._check_name(target.resolve(), parent)
        staged = self._staging_for(parent, target) / target.resolve().name
        staged.mkdir(exist_ok=True)
        self._folders[target.resolve()] = (staged, target)
        return staged

    def scratch(self, folder: str | os.PathLike[str], target: str | os.PathLike[str]) -> Path:
        """A fresh working folder inside ``folder``'s staging folder (never put into place)."""
        staging = self._staging_for(Path(folder), Path(target))
        try:
            return Path(tempfile.mkdtemp(prefix="scratch.", dir=staging))
        except OSError as exc:
            raise OutputError.from_os(target, exc) from None

    def resolve(self, path: str | os.PathLike[str]) -> Path:
        """Where the output ``path`` is while staged (``path`` itself if it is not)."""
        p = Path(path)
        key = p.resolve()
        if key in self._files:
            return self._files[key][0]
        for folder, (staged, _) in self._folders.items():
            if key.parent == folder:
                return staged / key.name
        return p

    def discard(self, path: str | os.PathLike[str]) -> None:
        """Drop the staged output ``path`` (it will not be written)."""
        entry = self._files.pop(Path(path).resolve(), None)
        if entry is not None:
            entry[0].unlink(missing_ok=True)

    def staged(self) -> list[Path]:
        """The targets staged so far, in order."""
        return [target for _, target in self._files.values()]

    def commit(self) -> None:
        """Rename every staged file into place; remove the staging folders."""
        try:
            for staged, target in self._files.values():
                if not staged.is_file():
                    raise OutputError(target, "the writer produced no file")
                if target.is_dir():
                    raise OutputError(target, "a folder of that name is in the way")
            for _, target in self._folders.values():
                if target.exists() and not target.is_dir():
                    raise OutputError(target, "a file of that name is in the way")
            for staged, target in self._files.values():
                try:
                    os.replace(staged, target)
                except OSError as exc:
                    raise OutputError.from_os(target, exc) from None
            for staged, target in self._folders.values():
                try:
                    if not target.exists():  # a new folder goes in whole, in one rename
                        os.replace(staged, target)
                        continue
                    for f in sorted(staged.iterdir()):
                        os.replace(f, target / f.name)
                except OSError as exc:
                    raise OutputError.from_os(target, exc) from None
        finally:
            self.rollback()

    def rollback(self) -> None:
        """Remove every staging folder (and so every file not yet renamed into place)."""
        for staging in self._staging.values():
            shutil.rmtree(staging, ignore_errors=True)
        self._staging.clear()
        self._files.clear()
        self._folders.clear()


_STACK: list[Transaction] = []


def current() -> Transaction | None:
    """The innermost open transaction, if any."""
    return _STACK[-1] if _STACK else None


@contextlib.contextmanager
def transaction() -> Iterator[Transaction]:
    """All outputs written inside go into place together at the end, or none do.

    Transactions nest: an inner one commits on its own (a batch item).
    """
    t = Transaction()
    _STACK.append(t)
    try:
        yield t
    except BaseException:
        _STACK.remove(t)
        t.rollback()
        raise
    _STACK.remove(t)
    t.commit()


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield the staged path to write ``path`` to; it goes into place with the transaction.

    The staged file keeps ``path``'s name (so writers that choose a format by
    suffix still do). An OSError inside becomes an :class:`OutputError`
    naming ``path``; on any exception the staged file is dropped.
    """
    t = current()
    if t is None:
        with transaction(), atomic_output(path) as staged:
            yield staged
        return
    staged = t.stage(path)
    try:
        yield staged
    except OSError as exc:
        t.discard(path)
        raise OutputError.from_os(Path(path), exc) from None
    except BaseException:
        t.discard(path)
        raise


@contextlib.contextmanager
def staged_folder(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a staged folder; its files go into the folder ``path`` with the transaction."""
    t = current()
    if t is None:
        with transaction(), staged_folder(path) as staged:
            yield staged
        return
    staged = t.stage_folder(path)
    try:
        yield staged
    except OSError as exc:
        raise OutputError.from_os(Path(path), exc) from None


@contextlib.contextmanager
def scratch_folder(target: str | os.PathLike[str]) -> Iterator[Path]:
    """A working folder beside ``target`` for building it (e.g. usdz staging), removed
    with the transaction's staging folder."""
    t = current()
    if t is None:
        with transaction(), scratch_folder(target) as folder:
            yield folder
        return
    target = Path(target)
    folder = t.scratch(_folder_of(target), target)
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def resolve(path: str | os.PathLike[str]) -> Path:
    """Where an output of the current run is while staged (else ``path``)."""
    for t in reversed(_STACK):
        p = t.resolve(path)
        if p != Path(path):
            return p
    return Path(path)


def discard(path: str | os.PathLike[str]) -> None:
    """Drop a staged output of the current run (it will not be written)."""
    t = current()
    if t is not None:
        t.discard(path)
