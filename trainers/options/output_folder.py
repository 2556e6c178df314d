"""Where a command writes, checked before any work (standard library only).

A command that writes its results into a folder (``cluster --out``, ``reproduce FIGURE
--out``, ``sweep --sweep-dir``, ``explore --run-dir``) or into one file (``calibrate
--output``) checks, before it loads a library or runs anything, that it will be able to: the
folder exists or can be made, it is a folder (not a file), and a file can be created in it.
The last is tried, not read off the permission bits (root ignores those; a read-only mount
does not): a temporary file is created in the folder, or in its nearest existing parent when
the folder is still to be made, and removed at once. Nothing is created that outlives the
check, so a command refused later for another reason leaves every folder as it was.

A failure is an :class:`OutputFolderError` (a ``ValueError``: the command line prints it as
one line, ``tactile-rl COMMAND: error: ...``, and exits 2) naming the option and the folder.
"""

from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path

PROBE_PREFIX = ".tactile-rl-write-check-"
"""The name of the temporary file a check creates and removes."""


class OutputFolderError(ValueError):
    """An output folder (or file) that cannot be written: the message names the option and
    the path."""


def nearest_existing(path: Path) -> Path:
    """``path`` itself if it exists, else its nearest existing parent (``.`` at worst)."""
    for candidate in (path, *path.parents):
        if candidate.exists() or candidate.is_symlink():
            return candidate
    return Path(".")


def check_writable(folder: Path, option: str, path: Path) -> None:
    """Create and remove a temporary file in ``folder`` (an existing folder); refuse
    ``option path`` in one line if that fails."""
    try:
        handle, probe = tempfile.mkstemp(prefix=PROBE_PREFIX, dir=folder)
    except OSError as error:
        reasons = {errno.EACCES: "permission denied", errno.EPERM: "permission denied",
                   errno.EROFS: "read-only file system",
                   errno.ENOSPC: "no space left on the device"}
        reason = reasons.get(error.errno or 0, error.strerror or str(error))
        where = "" if folder == path else f" (its folder {folder} is not writable)"
        raise OutputFolderError(f"{option} {path}: cannot write there{where}: "
                                f"{reason}") from None
    os.close(handle)
    os.unlink(probe)


def check_output_folder(path: str | Path, option: str) -> Path:
    """Check that ``path`` (the value of ``option``, e.g. ``"--out"``) can be the folder a
    command writes into: it is a folder, or does not exist yet and can be made (its nearest
    existing parent is a writable folder), and a file can be created in it. Nothing is left
    behind.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        OutputFolderError: one line naming ``option`` and ``path`` (a file, not a folder;
            under a file; not writable).
    """
    path = Path(path)
    existing = nearest_existing(path)
    if existing == path:
        if not path.is_dir():
            raise OutputFolderError(f"{option} {path} is a file, not a folder")
    elif not existing.is_dir():
        raise OutputFolderError(f"{option} {path}: {existing} is a file, not a folder")
    check_writable(existing, option, path)
    return path


def check_output_file(path: str | Path, option: str) -> Path:
    """Check that ``path`` (the value of ``option``, e.g. ``"--output"``) can be a file a
    command writes: it is not a folder, and its folder can be written
    (:func:`check_output_folder`). Whether an existing file may be replaced is the
    command's own rule.

    Raises:
        OutputFolderError: one line naming ``option`` and ``path``.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputFolderError(f"{option} {path} is a folder, not a file")
    existing = nearest_existing(path.parent)
    if not existing.is_dir():
        raise OutputFolderError(f"{option} {path}: {existing} is a file, not a folder")
    check_writable(existing, option, path)
    return path
