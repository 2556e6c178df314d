"""Atomic file writes: a reader finds the old file or the whole new one, never half of one.

The new content goes to a temporary file beside the target (the same folder, so the same file
system), is flushed to disk, and is then moved over the target with ``os.replace``, which is
atomic. If anything fails before the move (an error, Ctrl-C, a full disk), the temporary file
is removed and the target is left as it was; an ``OSError`` names the target (``figures/
fig4.json: No space left on device``), not the temporary file.

:func:`atomic_path` serves writers that want a file name or handle (``numpy``, ``savefig``);
:func:`write_bytes_atomically` and :func:`write_text_atomically` write what is in memory.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write the new file to; when the ``with`` block
    ends without an error, what was written there replaces ``path``.

    The temporary name is hidden and ends in ``.tmp`` (``.<name>.<pid>-<random>.tmp``), so a
    reader that lists the folder's ``*.json`` or ``*.pt`` never sees a file being written; a
    writer that chooses its format by the name's suffix must be told the format.
    """
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{os.urandom(4).hex()}.tmp")
    try:
        yield tmp
        with tmp.open("rb") as handle:  # the bytes reach the disk before the name does
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except OSError as error:  # a full disk: name the file meant, not the temporary one
        if error.filename not in (None, str(tmp)):
            raise
        raise OSError(error.errno, error.strerror or str(error), str(path)) from error
    finally:
        tmp.unlink(missing_ok=True)  # a failed write leaves nothing behind


def write_bytes_atomically(path: Path, data: bytes) -> None:
    """Replace ``path`` with ``data`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text_atomically(path: Path, text: str) -> None:
    """Replace ``path`` with ``text`` (UTF-8) atomically."""
    write_bytes_atomically(path, text.encode("utf-8"))
