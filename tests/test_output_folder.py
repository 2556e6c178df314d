"""``check_output_folder`` and ``check_output_file``: a folder that is a file, under a file,
or not writable is refused in one line naming the option; nothing is left behind."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tactile_rl.trainers.options.output_folder import (
    OutputFolderError,
    check_output_file,
    check_output_folder,
)


def listing(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def test_a_folder_to_be_made_is_checked_and_not_made(tmp_path: Path) -> None:
    target = tmp_path / "a" / "b" / "c"
    assert check_output_folder(target, "--out") == target
    assert check_output_folder(tmp_path, "--out") == tmp_path
    assert listing(tmp_path) == []  # the probe file is gone, nothing was made


def test_a_file_is_not_a_folder(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputFolderError, match=f"^--out {tmp_path / 'f'} is a file, not a "
                                                f"folder$"):
        check_output_folder(tmp_path / "f", "--out")
    with pytest.raises(OutputFolderError, match=f"^--sweep-dir {tmp_path / 'f' / 'x'}: "
                                                f"{tmp_path / 'f'} is a file, not a folder$"):
        check_output_folder(tmp_path / "f" / "x", "--sweep-dir")
    with pytest.raises(OutputFolderError, match="is a folder, not a file"):
        check_output_file(tmp_path, "--output")
    with pytest.raises(OutputFolderError, match="is a file, not a folder"):
        check_output_file(tmp_path / "f" / "c.json", "--output")
    assert check_output_file(tmp_path / "new" / "c.json", "--output").name == "c.json"
    assert listing(tmp_path) == ["f"]
    assert isinstance(OutputFolderError("x"), ValueError)  # the command line's one line, exit 2


def test_a_read_only_mount_is_refused_even_for_root(tmp_path: Path) -> None:
    """Root ignores permission bits, not a read-only mount: the check tries a write."""
    folder = tmp_path / "ro"
    folder.mkdir()
    script = ("import sys; from tactile_rl.trainers.options.output_folder import "
              "check_output_folder as c\n"
              "try: c(sys.argv[1] + '/sub', '--out')\n"
              "except ValueError as e: print(e)")
    done = subprocess.run(["unshare", "-m", "sh", "-c", 'mount --bind "$0" "$0" && mount -o '
                           'remount,bind,ro "$0" "$0" && exec "$@"', str(folder),
                           sys.executable, "-c", script, str(folder)], capture_output=True,
                          text=True, check=False)
    if done.stderr.startswith(("mount:", "unshare:")):
        pytest.skip(f"a read-only bind mount is not permitted here: {done.stderr[:120]}")
    assert done.stdout.strip() == (f"--out {folder}/sub: cannot write there (its folder "
                                   f"{folder} is not writable): read-only file system")
