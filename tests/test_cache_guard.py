"""numba's cache of a kernel is dropped when a file it depends on is newer (numba itself
checks only the kernel's own file)."""

from __future__ import annotations

import importlib.util
import os
import sys

from tactile_rl.kernels.cache_guard import drop_stale_caches

KERNEL = '''
from numba import njit

@njit(cache=True)
def twice(x):
    return 2 * x
'''


def test_cache_files_older_than_a_dependency_are_removed(tmp_path):
    module_file = tmp_path / "guarded_kernel.py"
    module_file.write_text(KERNEL)
    dependency = tmp_path / "dependency.py"
    dependency.write_text("# a kernel the guarded one calls\n")
    spec = importlib.util.spec_from_file_location("guarded_kernel", module_file)
    module = importlib.util.module_from_spec(spec)
    sys.modules["guarded_kernel"] = module
    spec.loader.exec_module(module)
    assert module.twice(3) == 6  # compiles and writes the cache
    cached = sorted(p.name for p in (tmp_path / "__pycache__").glob("guarded_kernel.*.nb*"))
    assert cached, "numba wrote no cache files"
    old = os.stat(dependency).st_mtime - 100
    for path in (tmp_path / "__pycache__").glob("guarded_kernel.*.nb*"):
        os.utime(path, (old, old))  # the cache is older than the dependency
    removed = drop_stale_caches(str(module_file), [str(dependency)], [module.twice])
    assert sorted(p.name for p in removed) == cached
    assert not list((tmp_path / "__pycache__").glob("guarded_kernel.*.nb*"))
    new = os.stat(dependency).st_mtime + 100
    module.twice.recompile()  # write the cache again, now newer than the dependency
    assert module.twice(4) == 8
    assert list((tmp_path / "__pycache__").glob("guarded_kernel.*.nb*"))
    for path in (tmp_path / "__pycache__").glob("guarded_kernel.*.nb*"):
        os.utime(path, (new, new))
    assert drop_stale_caches(str(module_file), [str(dependency)], [module.twice]) == []
    del sys.modules["guarded_kernel"]
