"""Checkpoints: one dict of tensors and plain values, written atomically, loaded safely.

A checkpoint is written atomically (:mod:`tactile_rl.atomic`), so a killed run never leaves a
half-written file under the real name. It is loaded with ``torch.load(weights_only=True)``: a
file holding a pickled object that would run code is refused before anything runs.

``torch.save`` output is byte-deterministic (same payload, same bytes). ``compress=True``
(the released skill sets) rewrites its zip records deflated, with fixed metadata: the model's
tensors are ~99% zeros, so a finger skill set shrinks about tenfold, and ``torch.load`` reads
it as it is. :func:`records` gives the uncompressed records, i.e. ``torch.save``'s own bytes,
to compare two checkpoints whatever zlib compressed them.
"""

from __future__ import annotations

import hashlib
import io
import pickle
import re
import zipfile
from pathlib import Path
from typing import Any

import torch

from tactile_rl.atomic import write_bytes_atomically

FORMAT_VERSION = 4
"""4: the Markov model stores only its entries (``model.shape``, ``model.entry``,
``model.entry_values``: docs/design.md#sparse-model), not dense ``[S, A, S]`` arrays; 3: one
batch-first agent (every agent tensor has a leading agent dimension, the decision streams are
the agent's extra state); 2: the Markov model keeps its per-module tensors transition-major
(``model.r_by_entry`` ``[S, A, S, M]`` and so on); 1 kept them module-first (``model.r``
``[M, S, A, S]``)."""


class CheckpointError(ValueError):
    """A checkpoint that cannot be used: missing, truncated, corrupted, unsafe or foreign. Its
    message is one line naming the file (the command line prints it as it is)."""


ZIP_MAGIC = b"PK\x03\x04"
"""How every checkpoint begins: ``torch.save`` writes a zip archive."""
PERIODIC_PATTERN = re.compile(r"checkpoint-(\d+)\.pt")
"""A run folder's periodic checkpoints, ``checkpoint-<episode>.pt``."""


ZIP_TIME = (1980, 1, 1, 0, 0, 0)
"""The time stamp of every record of a compressed checkpoint (``torch.save`` writes 1980 too)."""
COMPRESS_LEVEL = 9


def deflated(archive: bytes) -> bytes:
    """``torch.save``'s zip archive with every record deflated, in the same order, with fixed
    time stamps (the same input gives the same bytes with the same zlib)."""
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(archive)) as source, \
            zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as target:
        for item in source.infolist():
            info = zipfile.ZipInfo(item.filename, date_time=ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            target.writestr(info, source.read(item.filename), compresslevel=COMPRESS_LEVEL)
    return out.getvalue()


def records(path: str | Path) -> list[tuple[str, bytes]]:
    """A checkpoint's zip records, uncompressed, in order: ``torch.save``'s bytes, equal for
    two files with the same content however each was compressed."""
    with zipfile.ZipFile(path) as archive:
        return [(item.filename, archive.read(item.filename)) for item in archive.infolist()]


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file's bytes, in hex: a checkpoint's identity by content (a moved
    copy is the same file, a regenerated one is not)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def save_checkpoint(path: str | Path, payload: dict[str, Any], *,
                    compress: bool = False) -> Path:
    """Write ``payload`` (plus ``format_version``) to ``path`` atomically (``compress``:
    deflate the records, see :func:`deflated`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"format_version": FORMAT_VERSION, **payload}
    buffer = io.BytesIO()
    torch.save(data, buffer)
    archive = deflated(buffer.getvalue()) if compress else buffer.getvalue()
    write_bytes_atomically(path, archive)
    return path



def is_intact(path: Path) -> bool:
    """Whether ``path`` is a whole zip archive whose every record matches its checksum (a
    checkpoint that was not cut short or damaged; not whether tactile-rl wrote it)."""
    try:
        with zipfile.ZipFile(path) as archive:
            return archive.testzip() is None
    except (OSError, zipfile.BadZipFile, EOFError, ValueError):
        return False


def newest_intact_periodic(folder: Path, besides: Path | None = None) -> Path | None:
    """The newest intact ``checkpoint-<episode>.pt`` in ``folder`` (other than
    ``besides``), or None."""
    found = []
    for candidate in folder.glob("checkpoint-*.pt"):
        match = PERIODIC_PATTERN.fullmatch(candidate.name)
        if match and candidate != besides:
            found.append((int(match.group(1)), candidate))
    return next((c for _, c in sorted(found, reverse=True) if is_intact(c)), None)


def damaged(path: Path, detail: str) -> CheckpointError:
    """The error for a truncated or corrupted checkpoint, naming the newest intact periodic
    checkpoint beside it to go back to."""
    fallback = newest_intact_periodic(path.parent, besides=path)
    if fallback is None:
        advice = "and no intact periodic checkpoint (checkpoint-<episode>.pt) is beside it"
    else:
        advice = (f"the newest intact periodic checkpoint beside it is {fallback} "
                  f"(copy it to {path} to resume from episode "
                  f"{PERIODIC_PATTERN.fullmatch(fallback.name).group(1)})")  # type: ignore[union-attr]
    return CheckpointError(f"{path} is truncated or corrupted and cannot be read ({detail}); "
                           f"{advice}")


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load a checkpoint written by :func:`save_checkpoint`.

    Raises:
        CheckpointError: one line naming the file: no such file; not a tactile-rl checkpoint
            (another kind of file, e.g. ``notes.txt``); truncated or corrupted (naming the
            newest intact ``checkpoint-<episode>.pt`` beside it to resume from); holding
            objects that loading would execute; another format version.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    with path.open("rb") as handle:
        head = handle.read(len(ZIP_MAGIC))
    if not head:
        raise damaged(path, "it is empty")
    if not ZIP_MAGIC.startswith(head):
        raise CheckpointError(f"{path} is not a tactile-rl checkpoint (not a file that "
                              f"torch.save wrote)")
    if not is_intact(path):
        raise damaged(path, "its zip archive is incomplete or fails its checksums")
    with zipfile.ZipFile(path) as archive:
        if not any(name.rpartition("/")[2] == "data.pkl" for name in archive.namelist()):
            raise CheckpointError(f"{path} is not a tactile-rl checkpoint (a zip archive, "
                                  f"but not one that torch.save wrote)")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        message = str(error)
        detail = next((line.strip() for line in message.splitlines()
                       if "GLOBAL" in line or "Unsupported" in line), message.splitlines()[0])
        if "GLOBAL" in message:
            raise CheckpointError(
                f"{path} was refused: it holds objects that loading would have to execute "
                f"(only tensors and plain values are allowed): {detail}") from None
        raise damaged(path, detail) from None
    except Exception as error:
        first_line = (str(error).splitlines() or [type(error).__name__])[0]
        raise damaged(path, f"{type(error).__name__}: {first_line}") from None
    if not isinstance(data, dict) or "format_version" not in data:
        raise CheckpointError(f"{path} is not a tactile-rl checkpoint")
    if data["format_version"] != FORMAT_VERSION:
        raise CheckpointError(f"{path} has format version {data['format_version']}, this "
                              f"tactile-rl reads version {FORMAT_VERSION}")
    return data
