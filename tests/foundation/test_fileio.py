"""Atomic writes: complete or untouched, and no silent overwrite."""

import pytest

from nanopos.errors import NanoposError
from nanopos.fileio import atomic_path, check_writable, write_text_atomic


def test_interrupted_write_keeps_previous_version(tmp_path):
    p = tmp_path / "log.csv"
    write_text_atomic(p, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(p) as tmp:
            tmp.write_text("half of the new")
            raise RuntimeError("power cut")
    assert p.read_text() == "old"
    assert [q.name for q in tmp_path.iterdir()] == ["log.csv"]


def test_refuses_overwrite_without_flag(tmp_path):
    p = tmp_path / "u_next.csv"
    write_text_atomic(p, "precious")
    with pytest.raises(NanoposError, match="--force"):
        write_text_atomic(p, "new", overwrite=False)
    assert p.read_text() == "precious"
    with pytest.raises(NanoposError, match="folder"):
        check_writable(tmp_path, overwrite=True)


def test_written_files_get_normal_permissions(tmp_path):
    import os
    import stat

    umask = os.umask(0o022)
    try:
        p = write_text_atomic(tmp_path / "model.toml", "x = 1\n")
        assert stat.S_IMODE(p.stat().st_mode) == 0o644
    finally:
        os.umask(umask)


def test_unwritable_folder_names_the_target_not_a_temp_file(tmp_path):
    target = tmp_path / "file.txt"
    target.write_text("x")
    with pytest.raises(NanoposError) as exc:
        write_text_atomic(target / "sub" / "log.h5", "data")   # parent is a file
    assert "log.h5" in str(exc.value) and ".tmp" not in str(exc.value)
