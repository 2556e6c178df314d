"""What ``load_checkpoint`` says about a file that is not a usable checkpoint: a foreign file
is named as such, a truncated or damaged one names the newest intact periodic checkpoint
beside it to resume from; each in one line."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest
import torch

from tactile_rl.trainers.checkpoint import (
    CheckpointError,
    is_intact,
    load_checkpoint,
    newest_intact_periodic,
    save_checkpoint,
)


def run_folder(root: Path) -> Path:
    """A folder with last.pt and periodic checkpoints at episodes 10, 20 and 30."""
    for episode in (10, 20, 30):
        save_checkpoint(root / f"checkpoint-{episode}.pt", {"episode": episode,
                                                           "x": torch.arange(500)})
    save_checkpoint(root / "last.pt", {"episode": 30, "x": torch.arange(500)})
    return root


def test_a_foreign_file_is_not_a_checkpoint(tmp_path: Path) -> None:
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes on the run\n")
    with pytest.raises(CheckpointError) as refused:
        load_checkpoint(notes)
    assert str(refused.value).startswith(f"{notes} is not a tactile-rl checkpoint")
    assert "\n" not in str(refused.value)
    archive = tmp_path / "other.zip"  # a whole zip archive of something else
    with zipfile.ZipFile(archive, "w") as handle:
        handle.writestr("readme.txt", "hello")
    with pytest.raises(CheckpointError, match=r"is not a tactile-rl checkpoint \(a zip archive"):
        load_checkpoint(archive)
    plain = tmp_path / "plain.pt"  # torch.save's own file, without the format version
    torch.save({"x": torch.zeros(2)}, plain)
    with pytest.raises(CheckpointError, match=f"^{plain} is not a tactile-rl checkpoint$"):
        load_checkpoint(plain)


def test_a_truncated_last_checkpoint_names_the_newest_intact_periodic_one(
        tmp_path: Path) -> None:
    folder = run_folder(tmp_path)
    last = folder / "last.pt"
    last.write_bytes(last.read_bytes()[:700])  # cut short (the disk filled, a copy stopped)
    newest = folder / "checkpoint-30.pt"
    newest.write_bytes(newest.read_bytes()[:-40])  # the newest periodic one is damaged too
    assert not is_intact(last) and not is_intact(newest)
    assert newest_intact_periodic(folder, besides=last) == folder / "checkpoint-20.pt"
    with pytest.raises(CheckpointError) as refused:
        load_checkpoint(last)
    message = str(refused.value)
    assert message.startswith(f"{last} is truncated or corrupted")
    assert f"{folder / 'checkpoint-20.pt'} (copy it to {last} to resume from episode 20)" \
        in message
    assert "\n" not in message
    (folder / "checkpoint-20.pt").rename(folder / "moved.pt")  # the intact one it names loads
    assert load_checkpoint(folder / "moved.pt")["episode"] == 20


def test_a_flipped_byte_is_caught_by_the_checksums(tmp_path: Path) -> None:
    folder = run_folder(tmp_path)
    last = folder / "last.pt"
    data = bytearray(last.read_bytes())
    with zipfile.ZipFile(last) as archive:  # a byte inside the tensor's record
        info = next(i for i in archive.infolist() if i.filename.endswith("/data/0"))
    data[info.header_offset + 200] ^= 0xFF
    last.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match=r"truncated or corrupted .*/checkpoint-30\.pt"):
        load_checkpoint(last)
    for path in folder.glob("checkpoint-*.pt"):
        path.unlink()
    with pytest.raises(CheckpointError, match="no intact periodic checkpoint"):
        load_checkpoint(last)
    last.write_bytes(b"")
    with pytest.raises(CheckpointError, match="empty"):
        load_checkpoint(last)
