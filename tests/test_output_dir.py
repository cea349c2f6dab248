"""The output-path guard: results replace only slungload's own, marked results, are
written atomically with normal permissions, and bad paths are refused before any work."""

from __future__ import annotations

import json
import os
import stat

import pytest

from slungload.output_dir import (
    MARKER,
    OutputPathError,
    check_dir,
    check_file,
    is_marked,
    output_file,
    results_dir,
)


def _write(out, text="new", **kw):
    with results_dir(out, "run", **kw) as tmp:
        (tmp / "result.txt").write_text(text)


def test_new_directory_is_marked_with_umask_permissions(tmp_path):
    out = tmp_path / "a" / "b"
    old = os.umask(0o022)
    try:
        _write(out)
    finally:
        os.umask(old)
    marker = json.loads((out / MARKER).read_text())
    assert marker["tool"] == "slungload" and marker["kind"] == "run" and marker["version"]
    assert stat.S_IMODE(out.stat().st_mode) == 0o755  # not mkdtemp's 0700
    assert sorted(p.name for p in out.iterdir()) == sorted([MARKER, "result.txt"])
    assert [p.name for p in tmp_path.iterdir()] == ["a"]  # no temporary left beside


def test_user_directory_is_never_replaced(tmp_path):
    out = tmp_path / "proj"
    out.mkdir()
    (out / "scenario.toml").write_text("mine")
    for overwrite in (False, True):
        with pytest.raises(OutputPathError, match="did not write"):
            _write(out, overwrite=overwrite)
    assert [p.name for p in out.iterdir()] == ["scenario.toml"]
    assert (out / "scenario.toml").read_text() == "mine"


def test_own_results_need_overwrite(tmp_path):
    out = tmp_path / "res"
    _write(out, "first")
    with pytest.raises(OutputPathError, match="--overwrite"):
        _write(out, "second")
    assert (out / "result.txt").read_text() == "first"
    _write(out, "second", overwrite=True)
    assert (out / "result.txt").read_text() == "second"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_empty_directory_is_used(tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    _write(out)
    assert is_marked(out) and (out / "result.txt").read_text() == "new"


def test_error_or_interrupt_leaves_nothing(tmp_path):
    out = tmp_path / "x" / "y"
    for exc in (RuntimeError("boom"), KeyboardInterrupt()):
        with pytest.raises(type(exc)), results_dir(out, "run") as tmp:
            (tmp / "half.txt").write_text("half")
            raise exc
        assert list(tmp_path.iterdir()) == []  # not even the parent it created
    # an interrupted overwrite keeps the earlier results whole
    _write(out, "first")
    with pytest.raises(KeyboardInterrupt), results_dir(out, "run", overwrite=True) as tmp:
        (tmp / "result.txt").write_text("half")
        raise KeyboardInterrupt
    assert (out / "result.txt").read_text() == "first"
    assert sorted(p.name for p in out.parent.iterdir()) == ["y"]


@pytest.mark.parametrize("name", ["", ".", "..", "file.txt"])
def test_bad_directories_are_refused_up_front(tmp_path, monkeypatch, name):
    work = tmp_path / "work"
    work.mkdir()
    (work / "file.txt").write_text("keep")
    monkeypatch.chdir(work)
    with pytest.raises(OutputPathError):
        check_dir(name, "run", overwrite=True)
    assert (work / "file.txt").read_text() == "keep"


def test_marked_current_directory_is_refused(tmp_path, monkeypatch):
    # replacing the directory the user stands in would leave them in a deleted one
    out = tmp_path / "res"
    _write(out)
    monkeypatch.chdir(out)
    with pytest.raises(OutputPathError, match="current directory"):
        check_dir(".", "run", overwrite=True)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_unwritable_place_is_refused(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(OutputPathError, match="not writable"):
            check_dir(locked / "out", "run")
        with pytest.raises(OutputPathError, match="not writable"):
            check_file(locked / "plot.png")
    finally:
        locked.chmod(0o700)


def test_resume_accepts_own_kind_only(tmp_path):
    out = tmp_path / "c"
    _write(out)  # a run's results
    assert check_dir(out, "run", resume=True) == out
    with pytest.raises(OutputPathError, match="--overwrite"):
        check_dir(out, "campaign", resume=True)


def test_output_file_checks_and_is_atomic(tmp_path):
    with pytest.raises(OutputPathError, match="is a directory"):
        check_file(tmp_path)
    with pytest.raises(OutputPathError, match="unknown format"):
        check_file(tmp_path / "plot.xyz")
    with pytest.raises(OutputPathError, match="not an existing directory"):
        check_file(tmp_path / "missing" / "plot.png")
    target = tmp_path / "plot.png"
    target.write_text("user's")
    with pytest.raises(OutputPathError, match="--overwrite"):
        check_file(target)
    with pytest.raises(RuntimeError), output_file(target, overwrite=True) as tmp:
        tmp.write_text("half")
        raise RuntimeError
    assert target.read_text() == "user's" and sorted(tmp_path.iterdir()) == [target]
    with output_file(target, overwrite=True) as tmp:
        assert tmp.suffix == ".png"  # the format follows the suffix
        tmp.write_text("new")
    assert target.read_text() == "new" and sorted(tmp_path.iterdir()) == [target]
