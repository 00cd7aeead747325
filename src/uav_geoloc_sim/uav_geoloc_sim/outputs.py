"""Output paths checked before any work: every entry point refuses an unwritable one in one line."""

from __future__ import annotations

import tempfile
from pathlib import Path


class OutputPathError(ValueError):
    """An output path that cannot be written; the message names the option and the path."""


def check_writable(opt: str, path: Path, *, directory: bool) -> None:
    """Refuse an output path that cannot be written, before the run.

    A probe file is created and removed where the output will go: in the directory, or in the
    nearest existing parent of what the run will create.

    Args:
        opt: the option, for the message (``--out``).
        path: the file or directory the run will write.
        directory: whether ``path`` is a directory (created by the run when missing).

    Raises:
        OutputPathError: when ``path`` (or a parent) is of the wrong kind or not writable.
    """
    if path.exists():
        if directory and not path.is_dir():
            raise OutputPathError(f"{opt}: {str(path)!r} exists and is not a directory")
        if not directory and path.is_dir():
            raise OutputPathError(f"{opt}: {str(path)!r} is a directory")
    where = path if directory and path.is_dir() else path.parent
    while not where.exists() and where != where.parent:
        where = where.parent
    if not where.is_dir():
        raise OutputPathError(f"{opt}: cannot create {str(path)!r}: {str(where)!r} is not a directory")
    try:
        with tempfile.TemporaryFile(dir=where):
            pass
        if not directory and path.exists():
            with path.open("ab"):
                pass
    except OSError as exc:
        raise OutputPathError(f"{opt}: cannot write {str(path)!r}: {exc.strerror or exc}") from None
