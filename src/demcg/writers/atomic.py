"""Atomic, guarded file writes: every output of demcg goes through :func:`atomic_path`.

* **Atomic.** The content is written to a temporary file in the target's folder, which then replaces the
  target (``os.replace``). A write that fails (an exception, a full disk, Ctrl-C, or a Ctrl-C recorded by
  :mod:`demcg.interrupt`) removes its temporary file and leaves any existing file at the target untouched;
  readers never see a half-written file. Writers whose library reports failure without raising (VTK) check
  that report themselves and raise, so a failed write is never renamed into place.
* **Never a file demcg did not write.** Every output carries demcg's mark (``written by demcg`` in text
  headers, ``# written_by: demcg`` in CSV, the ``demcg_version`` metadata entry in VTK and netCDF, the
  ``Software`` entry of a PNG, ``written_by`` in JSON);
  an existing target without it is not replaced unless the caller allows it (``overwrite=True``, the
  CLI's ``--overwrite``, or :func:`allow_overwrite`). An output of an earlier demcg run is replaced.
* **Problems in words.** A folder that is a file, a folder that cannot be written, a full disk, a read-only
  file system: one :class:`~demcg.errors.OutputError` naming the path and what is wrong.
"""

from __future__ import annotations

import contextlib
import contextvars
import errno
import gzip
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from .._version import __version__
from ..errors import OutputError
from ..interrupt import check as _check_interrupt

__all__ = ["atomic_path", "atomic_open", "atomic_write_text", "allow_overwrite", "written_by_demcg", "mark",
           "check_target", "check_folder", "ensure_folder", "MARK"]

#: the mark in the header of every text output
MARK = "written by demcg"
#: byte patterns that identify a file demcg wrote (text header mark; the CSV header line; the metadata entry
#: of VTK/netCDF/CSV; the PNG ``Software`` text chunk)
_SIGNATURES = (MARK.encode(), b"written_by: demcg", b"demcg_version", b"Software\x00demcg")
_HEAD = 1 << 16

_OVERWRITE: contextvars.ContextVar[bool] = contextvars.ContextVar("demcg_overwrite", default=False)

_WORDS = {
    errno.ENOSPC: "no space left on device",
    errno.EDQUOT: "disk quota exceeded",
    errno.EROFS: "read-only file system",
    errno.EACCES: "permission denied",
    errno.EPERM: "permission denied",
    errno.ENAMETOOLONG: "file name too long",
}


def mark() -> str:
    """The mark text with the version, e.g. ``"written by demcg 0.1.0"``."""
    return f"{MARK} {__version__}"


@contextlib.contextmanager
def allow_overwrite(enabled: bool = True) -> Iterator[None]:
    """Within the block, outputs may replace existing files that demcg did not write (the CLI's ``--overwrite``)."""
    token = _OVERWRITE.set(enabled)
    try:
        yield
    finally:
        _OVERWRITE.reset(token)


def written_by_demcg(path: str | Path) -> bool:
    """True when ``path`` is a file that carries demcg's mark (gzip-compressed files are looked into)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(_HEAD)
        if head[:2] == b"\x1f\x8b":
            with gzip.open(path, "rb") as gz:
                head = gz.read(_HEAD)
    except (OSError, EOFError):
        return False
    return any(sig in head for sig in _SIGNATURES)


def _words(exc: OSError) -> str:
    return _WORDS.get(exc.errno or 0, exc.strerror or str(exc))


def check_target(path: str | Path, overwrite: bool | None = None) -> Path:
    """Raise :class:`OutputError` unless ``path`` can be written as a file here; returns it.

    Checks, in words: the nearest existing ancestor is a folder and writable; ``path`` itself is not a
    folder; an existing ``path`` is demcg's own output, or ``overwrite`` (default: :func:`allow_overwrite`'s
    setting) allows replacing it.
    """
    target = Path(path)
    allowed = _OVERWRITE.get() if overwrite is None else overwrite
    if target.is_dir():
        raise OutputError(target, "is a folder, not a file")
    if target.exists() and not allowed and not written_by_demcg(target):
        raise OutputError(target, "exists and was not written by demcg: left as it is (use --overwrite, or "
                                  "overwrite=True in Python, to replace it; or choose another name)")
    anc = target.parent
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if anc.exists() and not anc.is_dir():
        raise OutputError(target, f"cannot be created: {anc} is a file, not a folder")
    if anc.is_dir() and not os.access(anc, os.W_OK | os.X_OK):
        raise OutputError(target, f"cannot be created: the folder {anc} is not writable")
    return target


def check_folder(path: str | Path) -> Path:
    """Raise :class:`OutputError` unless ``path`` is, or can be created as, a writable folder (nothing is
    created: call it before the work, :func:`ensure_folder` when writing)."""
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise OutputError(folder, "is a file, not a folder (this output is a folder of files)")
    anc = folder
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if anc.exists() and not anc.is_dir():
        raise OutputError(folder, f"cannot be created: {anc} is a file, not a folder")
    if anc.is_dir() and not os.access(anc, os.W_OK | os.X_OK):
        raise OutputError(folder, f"cannot be written: the folder {anc} is not writable")
    return folder


def ensure_folder(path: str | Path) -> Path:
    """Create the output folder ``path`` (and its parents), or raise :class:`OutputError` in words."""
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise OutputError(folder, "is a file, not a folder (the output must be a folder here)")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError as exc:  # a parent is a file
        raise OutputError(folder, f"cannot be created: {exc.filename or 'a parent'} is a file, not a folder") \
            from exc
    except NotADirectoryError as exc:
        raise OutputError(folder, "cannot be created: a parent folder is a file") from exc
    except OSError as exc:
        raise OutputError(folder, f"cannot be created: {_words(exc)}") from exc
    return folder


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str | None = None, overwrite: bool | None = None) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; when the block succeeds it replaces ``path``.

    The temporary name keeps the target's extension (``suffix``, default ``path``'s) so that writers that
    choose the format from the extension (pyvista/VTK) work. The folder is created if missing. See the
    module doc for the checks (``overwrite``: as :func:`check_target`).
    """
    target = check_target(path, overwrite)
    ensure_folder(target.parent)
    ext = target.suffix if suffix is None else suffix
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=f".tmp{ext}", dir=target.parent)
    except OSError as exc:
        raise OutputError(target, f"cannot be written: {_words(exc)}") from exc
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        try:
            yield tmp
            _check_interrupt()  # a Ctrl-C swallowed by a finaliser still stops the commit
            os.chmod(tmp, _final_mode(target))
            os.replace(tmp, target)
        except OSError as exc:
            kept = "the existing file is unchanged" if target.exists() else "nothing was written"
            raise OutputError(target, f"cannot be written: {_words(exc)} ({kept})") from exc
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _final_mode(target: Path) -> int:
    """Permissions of the final file: the existing file's, else 0o666 minus the umask."""
    try:
        return os.stat(target).st_mode & 0o7777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w", encoding: str | None = "utf-8",
                newline: str | None = "", overwrite: bool | None = None) -> Iterator[IO[str]]:
    """Open a temporary file next to ``path`` for writing; it replaces ``path`` when the block succeeds."""
    with atomic_path(path, overwrite=overwrite) as tmp:
        kwargs = {} if "b" in mode else {"encoding": encoding, "newline": newline}
        with open(tmp, mode, **kwargs) as fh:  # type: ignore[call-overload]
            yield fh
            fh.flush()
            os.fsync(fh.fileno())


def atomic_write_text(path: str | Path, text: str, overwrite: bool | None = None) -> Path:
    """Write ``text`` to ``path`` atomically; returns the path."""
    with atomic_open(path, overwrite=overwrite) as fh:
        fh.write(text)
    return Path(path)
