"""The one atomic writer: temp file in the folder, fsyncs, rename, parents, cleanup."""

import os
import stat
import time

import pytest
from gait_examples import minimal_gait

from gaitsim import atomic
from gaitsim.atomic import (
    STALE_AFTER_S,
    atomic_path,
    remove_stale_temporaries,
    write_bytes_atomic,
    write_text_atomic,
)
from gaitsim.trajectory import GaitTrajectory


def _record_fsyncs(monkeypatch):
    """Observes os.fsync (the real call still runs): records (is_dir, device, inode) per call."""
    synced = []
    real = os.fsync

    def fsync(fd):
        st = os.fstat(fd)
        synced.append((stat.S_ISDIR(st.st_mode), st.st_dev, st.st_ino))
        return real(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    return synced


def _key(path):
    st = os.stat(path)
    return (stat.S_ISDIR(st.st_mode), st.st_dev, st.st_ino)


def test_writes_and_syncs_file_and_folder(tmp_path, monkeypatch):
    synced = _record_fsyncs(monkeypatch)
    target = tmp_path / "report.json"
    assert write_text_atomic(target, "{}\n") == target
    assert target.read_text() == "{}\n"
    assert oct(target.stat().st_mode & 0o777) == "0o644"
    assert [p.name for p in tmp_path.iterdir()] == ["report.json"]
    # the file (now renamed onto the target: same inode) before the rename, then the folder
    assert synced == [_key(target), _key(tmp_path)]


def test_trajectory_save_syncs_file_and_folder(tmp_path, monkeypatch):
    traj = minimal_gait()
    synced = _record_fsyncs(monkeypatch)
    path = traj.save(tmp_path / "gait.npz")
    assert synced == [_key(path), _key(tmp_path)]
    assert GaitTrajectory.load(path) == traj


def test_creates_parents(tmp_path):
    target = tmp_path / "a" / "b" / "run.bin"
    write_bytes_atomic(target, b"\x00\x01")
    assert target.read_bytes() == b"\x00\x01"


def test_parents_false_refuses_a_missing_folder(tmp_path):
    with pytest.raises(FileNotFoundError):
        write_bytes_atomic(tmp_path / "nope" / "x.bin", b"", parents=False)
    assert not (tmp_path / "nope").exists()


def test_temporary_keeps_the_suffix_and_hides(tmp_path):
    with atomic_path(tmp_path / "run.mp4") as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".mp4" and tmp.name.startswith(".run.")
        assert tmp.exists()
        tmp.write_bytes(b"video")
    assert (tmp_path / "run.mp4").read_bytes() == b"video"


def test_failure_keeps_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    target = tmp_path / "gait.npz"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("crash")
    assert target.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["gait.npz"]

    def no_rename(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", no_rename)
    with pytest.raises(OSError, match="No space"):
        write_bytes_atomic(target, b"new")
    assert target.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["gait.npz"]


def _aged(path, seconds):
    path.write_bytes(b"left over")
    then = time.time() - seconds
    os.utime(path, (then, then))
    return path


def test_stale_temporaries_of_the_target_are_removed(tmp_path):
    old = _aged(tmp_path / ".gait.ab12cd_9.npz", STALE_AFTER_S + 60)
    legacy = _aged(tmp_path / ".gait.npz.zz9_0a1b.tmp", STALE_AFTER_S + 60)
    young = _aged(tmp_path / ".gait.qq12cd_9.npz", 10)  # may be a concurrent writer
    other = _aged(tmp_path / ".gait.v2.ab12cd_9.npz", STALE_AFTER_S + 60)  # of gait.v2.npz
    unrelated = _aged(tmp_path / ".gait.notrandomname.npz", STALE_AFTER_S + 60)
    write_bytes_atomic(tmp_path / "gait.npz", b"new")
    assert not old.exists() and not legacy.exists()
    assert young.exists() and other.exists() and unrelated.exists()
    assert (tmp_path / "gait.npz").read_bytes() == b"new"
    assert remove_stale_temporaries(tmp_path / "gait.npz", max_age=0) == 1  # the young one
    assert remove_stale_temporaries(tmp_path / "missing" / "gait.npz") == 0


def test_module_exports():
    assert set(atomic.__all__) == {
        "STALE_AFTER_S",
        "atomic_path",
        "remove_stale_temporaries",
        "write_bytes_atomic",
        "write_csv_atomic",
        "write_text_atomic",
    }


def test_write_csv_atomic_writes_a_header_and_rows_and_keeps_the_old_file_on_error(tmp_path):
    import csv

    path = tmp_path / "rows.csv"
    atomic.write_csv_atomic(path, ["a", "b"], [{"a": 1, "b": 2.5}, {"a": 3, "b": ""}])
    assert list(csv.DictReader(path.open(newline=""))) == [
        {"a": "1", "b": "2.5"},
        {"a": "3", "b": ""},
    ]
    before = path.read_bytes()
    with pytest.raises(ValueError, match="c"):  # a row with a field the header lacks
        atomic.write_csv_atomic(path, ["a", "b"], [{"a": 1, "c": 2}])
    assert path.read_bytes() == before
