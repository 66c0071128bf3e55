"""Checks of the files and folders a command will write, made before it runs anything.

A run of minutes that ends in "cannot write the figure" wastes the run, and a traceback after it
can lose the result on stdout. So every output path is checked first, by trying: the folder of an
output file must exist and take a file (a probe file is created and removed again: permission
bits say nothing for root or a read-only mount); an output folder is created (with its parents)
and probed the same way. A failure is a :class:`UsageError` naming the option, the path and the
reason (one line, exit code 2).
"""

from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path

from .errors import UsageError


def _probe(folder: Path) -> str | None:
    """None if a file can be created in folder, else the reason."""
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".flexswim-probe-"):
            pass
    except OSError as exc:
        if exc.errno == errno.ENOENT and folder.is_dir():  # the OS's words would say it does not exist
            return "the folder exists but takes no new files: a virtual file system, such as /proc or /sys"
        return exc.strerror or type(exc).__name__
    return None


def check_output_file(path: Path, option: str) -> None:
    """UsageError unless ``path`` can be written: not a folder, its folder exists and is writable,
    and an existing file there may be replaced."""
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{option} {path}: is a folder, expected a file name")
    folder = path.parent
    if not folder.is_dir():
        what = "is not a folder" if folder.exists() else "does not exist"
        raise UsageError(f"{option} {path}: the folder {folder} {what}")
    reason = _probe(folder)
    if reason is not None:
        raise UsageError(f"{option} {path}: cannot write into the folder {folder} ({reason})")
    if path.exists() and not os.access(path, os.W_OK):
        raise UsageError(f"{option} {path}: the file exists and is not writable")


def check_output_dir(path: Path, option: str) -> None:
    """Create the folder ``path`` (with its parents) and check it takes files; UsageError otherwise."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise UsageError(f"{option} {path}: exists and is not a folder") from None
    except OSError as exc:
        raise UsageError(f"{option} {path}: cannot create the folder ({exc.strerror or exc})") from exc
    reason = _probe(path)
    if reason is not None:
        raise UsageError(f"{option} {path}: cannot write into the folder ({reason})")


def check_distinct(paths: dict[str, Path | None]) -> None:
    """UsageError when two options name the same file (the second would overwrite the first)."""
    seen: dict[Path, str] = {}
    for option, path in paths.items():
        if path is None:
            continue
        key = Path(os.path.abspath(path))
        if key in seen:
            raise UsageError(f"{option} {path}: the same file as {seen[key]}")
        seen[key] = option
