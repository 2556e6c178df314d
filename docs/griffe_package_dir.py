"""A griffe extension that finds the packages pyproject.toml maps from other folders.

`envs/` installs as `tactile_rl.envs` and `trainers/` as `tactile_rl.trainers` through
setuptools' `[tool.setuptools.package-dir]`. Python finds them through the editable install's
import hook, but griffe (the loader behind mkdocstrings) reads folders: it finds
`tactile_rl/` and nothing named `envs` inside it. So when griffe has loaded a package, this
extension loads each folder the mapping puts under it and attaches it by its installed name,
and the API reference can say `::: tactile_rl.envs.chain_walk`.

The folders' own imports are absolute (`from tactile_rl.envs.finger import ...`), so the
names griffe records inside them are already the installed ones.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import griffe

if sys.version_info >= (3, 11):
    import tomllib
else:  # the docs extra installs tomli on Python 3.10
    import tomli as tomllib

PYPROJECT = Path(__file__).resolve().parent.parent / "pyproject.toml"


def mapped_packages(pyproject: Path = PYPROJECT) -> dict[str, Path]:
    """The installed name -> source folder pairs of pyproject's package-dir, folders with an
    `__init__.py` only (a data folder such as the released skill sets has no API)."""
    with pyproject.open("rb") as file:
        table = tomllib.load(file)
    package_dir = table.get("tool", {}).get("setuptools", {}).get("package-dir", {})
    root = pyproject.parent
    return {
        name: root / folder
        for name, folder in package_dir.items()
        if "." in name and (root / folder / "__init__.py").is_file()
    }


class PackageDir(griffe.Extension):
    """Attach each mapped folder to the package it installs under, once that is loaded."""

    def __init__(self) -> None:
        super().__init__()
        self.mapping = mapped_packages()

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader, **kwargs: Any) -> None:
        for name, folder in self.mapping.items():
            parent_path, _, child = name.rpartition(".")
            if parent_path != pkg.path or child in pkg.members:
                continue
            if folder.name != child:
                raise ValueError(f"{folder} installs as {name}: griffe names a folder by itself")
            module = loader.load(folder, try_relative_path=True)
            # griffe registered the folder as a top-level package of its own name: move it.
            loader.modules_collection.del_member(child)
            pkg.set_member(child, module)
