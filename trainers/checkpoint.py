"""Checkpoints: one dict of tensors and plain values, written atomically, loaded safely.

A checkpoint is written to a temporary file in the same folder, flushed to disk and moved into
place with ``os.replace``, so a killed run never leaves a half-written file under the real
name. It is loaded with ``torch.load(weights_only=True)``: a file holding a pickled object
that would run code is refused before anything runs.
"""

from __future__ import annotations

import os
import pickle
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import torch

FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that cannot be used: missing, truncated, corrupted, unsafe or foreign."""


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` (plus ``format_version``) to ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"format_version": FORMAT_VERSION, **payload}
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            torch.save(data, handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load a checkpoint written by :func:`save_checkpoint`; clear errors for bad files."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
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
        raise CheckpointError(
            f"{path} is truncated or corrupted and cannot be read: {detail}") from None
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError, UnicodeDecodeError,
            IndexError, KeyError, ValueError, TypeError) as error:
        # Random bytes can fail anywhere inside the (restricted) unpickler.
        raise CheckpointError(f"{path} is truncated or corrupted and cannot be read: "
                              f"{str(error).splitlines()[0]}") from None
    if not isinstance(data, dict) or "format_version" not in data:
        raise CheckpointError(f"{path} is not a tactile-rl checkpoint")
    if data["format_version"] != FORMAT_VERSION:
        raise CheckpointError(f"{path} has format version {data['format_version']}, this "
                              f"tactile-rl reads version {FORMAT_VERSION}")
    return data
