"""Numba's on-disk cache knows only its own source file: keep it honest across files.

A cached kernel is reloaded as long as *its* file is unchanged, even when a kernel it calls,
in another file, has changed since (numba does not track such dependencies). A module whose
kernels call kernels of other files calls :func:`drop_stale_caches` once, after defining them:
its cache files older than any of those files are removed, so they are compiled afresh.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def drop_stale_caches(module_file: str, dependencies: Sequence[str],
                      dispatchers: Sequence[Any]) -> list[Path]:
    """Remove the cache files of ``dispatchers`` (kernels defined in ``module_file``) that are
    older than any file in ``dependencies``; returns the files removed.

    Numba names its cache files ``<module stem>.<function>-<line>.<python>.nbi|nbc`` in the
    folder ``dispatcher.stats.cache_path``.
    """
    newest = max(os.stat(path).st_mtime for path in dependencies)
    stem = Path(module_file).stem
    removed = []
    folders = {Path(dispatcher.stats.cache_path) for dispatcher in dispatchers}
    for folder in folders:
        for names in (f"{stem}.*.nbi", f"{stem}.*.nbc"):
            for cached in folder.glob(names):
                try:
                    if cached.stat().st_mtime < newest:
                        cached.unlink()
                        removed.append(cached)
                except FileNotFoundError:  # another process removed it first
                    continue
    return removed
