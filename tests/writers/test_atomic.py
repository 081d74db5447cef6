"""atomic_write: the target holds the old content or the complete new one, never a part."""

import os

import pytest

from runout.writers.atomic import atomic_path, atomic_write, atomic_write_bytes


class Boom(Exception):
    pass


def _half_write_then_fail(temp):
    temp.write_bytes(b"half of a fi")
    raise Boom


def test_success_replaces_target_and_leaves_no_temp(tmp_path):
    target = tmp_path / "sub" / "result.bin"  # parent is created
    seen = []

    def writer(temp):
        seen.append(temp)
        temp.write_bytes(b"complete")

    assert atomic_write(target, writer) == target
    assert target.read_bytes() == b"complete"
    assert seen[0].parent == target.parent  # same directory: the rename is atomic
    assert seen[0].suffix == ".bin"  # the extension is kept for format inference
    assert os.listdir(target.parent) == ["result.bin"]


def test_failure_leaves_no_file_and_no_temp(tmp_path):
    target = tmp_path / "result.h5"
    with pytest.raises(Boom):
        atomic_write(target, _half_write_then_fail)
    assert os.listdir(tmp_path) == []


def test_failure_keeps_previous_content(tmp_path):
    target = tmp_path / "result.json"
    atomic_write_bytes(target, b"old")
    with pytest.raises(Boom):
        atomic_write(target, _half_write_then_fail)
    assert target.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["result.json"]


def test_interrupt_is_cleaned_up_too(tmp_path):
    target = tmp_path / "plot.png"
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as temp:
            temp.write_bytes(b"x")
            raise KeyboardInterrupt
    assert os.listdir(tmp_path) == []


def test_writer_that_deletes_its_temp_fails_cleanly(tmp_path):
    target = tmp_path / "gone.txt"
    with pytest.raises(FileNotFoundError):
        atomic_write(target, lambda temp: temp.unlink())
    assert os.listdir(tmp_path) == []
