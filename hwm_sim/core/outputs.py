"""Output directories written aside and renamed into place only when complete.

Every command that writes a directory (a bag, a report, a study, an imported data set, a
benchmark, plots) does it through :class:`StagedOutput`, the one mechanism for it:

- the work goes into ``<parent>/.<name>.<random>.partial/<name>``, a sibling on the same file
  system, so the target appears by one atomic rename and a bag inside keeps its own name;
- creating that sibling is the first thing a command does, so an unwritable ``--out`` fails
  before any work;
- when the writer is done, the marker file :data:`MARKER` goes into the new directory and it is
  renamed to the target; a target that already existed (``--force``) is moved aside first and
  deleted only once the new one is in place;
- ``--force`` replaces only a directory that carries the marker: hwm never deletes what it did
  not write, nor a directory that holds the current directory or one of the command's inputs;
- a failure or an interrupt removes the sibling, so nothing half-written is ever left at the
  target (``keep_partial`` instead moves what was produced into place, marked incomplete, for
  runs whose partial output is worth keeping); a full disk is a named error.

This module does file mechanics only (no ROS, no bag format), so every layer can use it.
"""
from __future__ import annotations

import errno
import json
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Iterable
from pathlib import Path

from hwm_sim.core.errors import CoreError

MARKER = ".hwm-output.json"
# write failures that mean "no room", whatever the file system calls it
_NO_ROOM = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS}


class OutputError(CoreError):
    """An output cannot be written or would replace something hwm did not write."""


def written_by_hwm(path: str | Path) -> bool:
    """Whether ``path`` is a directory that hwm wrote (it holds the :data:`MARKER` file)."""
    return (Path(path) / MARKER).is_file()


def marked_incomplete(path: str | Path) -> bool:
    """Whether ``path`` is what hwm kept of a run that stopped early (its marker says
    ``"complete": false``, as ``keep_partial`` writes it)."""
    try:
        return json.loads((Path(path) / MARKER).read_text()).get("complete") is False
    except (OSError, UnicodeDecodeError, ValueError, AttributeError):
        return False


def safe_name(name: object, what: str) -> str:
    """``name`` if it is usable as one file name inside an output directory, else an error.

    Names that come from data (run_ids, mapping entries) must never reach outside ``--out``:
    no separator, no ``.``/``..``, no leading dot (hidden, and our staging names), no control
    character, not empty, at most 200 characters.
    """
    text = name if isinstance(name, str) else ""
    bad = (not text or len(text) > 200 or text.startswith(".") or "/" in text or "\\" in text
           or any(ord(c) < 32 or ord(c) == 127 for c in text))
    if bad:
        raise OutputError(f"{what}: {name!r} cannot be used as a file name (it must be one path component: "
                          "no '/', no leading '.', no control characters, 1-200 characters)")
    return text


def _no_room(exc: BaseException | None) -> OSError | None:
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, OSError) and exc.errno in _NO_ROOM:
            return exc
        exc = exc.__cause__ or exc.__context__
    return None


def _contains(outer: Path, inner: Path) -> bool:
    return inner == outer or outer in inner.parents


def write_file_atomic(path: str | Path, data: str | bytes) -> Path:
    """Write one file aside and rename it into place, so ``path`` is never half-written."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode() if isinstance(data, str) else data)
        os.replace(tmp, path)
    except BaseException as exc:
        os.unlink(tmp)
        full = _no_room(exc)
        if full is not None:
            raise OutputError(f"{path}: {full.strerror}; the file was not written") from None
        raise
    return path


class StagedOutput:
    """``with StagedOutput(out, force=...) as path:`` write the output directory at ``path``.

    ``path`` does not exist yet (a bag writer creates it); the target appears only when the
    block ends without an exception.  ``flag`` names the argument in messages; ``inputs`` are
    paths the output must not contain (``hwm diagnose DS --out DS --force``).  With
    ``keep_partial`` an interrupted or failed run still moves what it produced into place
    (when the target is free), marked incomplete; ``log`` reports that.
    """

    def __init__(self, target: str | Path, *, force: bool = False, flag: str = "--out",
                 inputs: Iterable[str | Path] = (), keep_partial: bool = False,
                 log: Callable[[str], None] | None = None) -> None:
        self.target = Path(target)
        self.force, self.flag, self.keep_partial, self.log = force, flag, keep_partial, log
        self.inputs = [Path(p) for p in inputs]
        # both set by __enter__: the staging sibling and the output's path inside it
        self._staging = Path()
        self.path = Path()
        self._made: list[Path] = []

    def _check_target(self) -> None:
        target = self.target
        where = f"{self.flag} {target}"
        real = Path(os.path.realpath(target))
        if _contains(real, Path.cwd().resolve()):
            raise OutputError(f"{where} is the current directory or holds it; choose another {self.flag}")
        for item in self.inputs:
            if _contains(real, Path(os.path.realpath(item))):
                raise OutputError(f"{where} holds the input {item}; choose another {self.flag}")
        if not (target.exists() or target.is_symlink()):
            return
        if not self.force:
            raise OutputError(f"{where} exists; choose another {self.flag} or pass --force to replace it")
        if target.is_symlink() or not target.is_dir() or not written_by_hwm(target):
            raise OutputError(f"{where} exists and was not written by hwm (no {MARKER} in it); --force replaces "
                              "only hwm's own output, so it was not touched")

    def __enter__(self) -> Path:
        self._check_target()
        parent = self.target.parent
        missing = [p for p in (parent, *parent.parents) if not p.exists()]
        try:
            parent.mkdir(parents=True, exist_ok=True)
            self._made = missing
            self._staging = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.", suffix=".partial", dir=parent))
        except OSError as exc:
            self._remove_made()
            raise OutputError(f"{self.flag} {self.target}: cannot write there ({exc.strerror or exc})") from None
        self.path = self._staging / self.target.name
        return self.path

    def _remove_made(self) -> None:
        for p in self._made:          # innermost first: only the folders this output created
            try:
                p.rmdir()
            except OSError:
                break
        self._made = []

    def _mark(self, complete: bool) -> None:
        if self.path.is_dir():
            (self.path / MARKER).write_text(json.dumps(
                {"written_by": "hwm_sim", "complete": complete,
                 "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}) + "\n")

    def _commit(self, complete: bool) -> None:
        if not self.path.exists():
            raise OutputError(f"{self.flag} {self.target}: the command wrote nothing")
        self._mark(complete)
        if not self.target.exists():
            os.rename(self.path, self.target)
            self._staging.rmdir()
            return
        old = self._staging / ".replaced"
        os.rename(self.target, old)
        try:
            os.rename(self.path, self.target)
        except BaseException:
            os.rename(old, self.target)
            raise
        shutil.rmtree(self._staging)

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc is None:
            try:
                self._commit(True)
            except BaseException as failure:
                self._discard()
                self._raise_no_room(failure)
                raise
            return
        if self.keep_partial and self.path.exists() and not self.target.exists() and _no_room(exc) is None:
            self._commit(False)
            if self.log:
                self.log(f"{self.target}: kept what was produced before the run stopped (marked incomplete)")
            return
        self._discard()
        self._raise_no_room(exc)

    def _discard(self) -> None:
        shutil.rmtree(self._staging, ignore_errors=True)
        self._remove_made()

    def _raise_no_room(self, exc: BaseException) -> None:
        full = _no_room(exc)
        if full is not None:
            raise OutputError(f"{self.flag} {self.target}: {full.strerror} while writing; nothing was left there "
                              "(the partial output was removed)") from None
