"""Exclusive no-overwrite writes under concurrency, and OS errors (disk full) ending in one line."""

from __future__ import annotations

import errno
import multiprocessing as mp
import os
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from nanopos import fileio
from nanopos.errors import NanoposError
from nanopos.fileio import atomic_path, write_bytes_atomic, write_text_atomic

WRITERS = 6


def _slow_writer(path: str, i: int, barrier, overwrite: bool) -> str:
    """Write ``writer i`` to ``path``; the payload takes a while, so all writers overlap."""
    barrier.wait()
    try:
        with atomic_path(path, overwrite=overwrite) as tmp:
            with open(tmp, "w") as fh:
                for _ in range(200):
                    fh.write(f"writer {i}\n")
                    fh.flush()
            time.sleep(0.3)                      # every writer is inside its block at the same time
        return f"ok {i}"
    except NanoposError as exc:
        return f"refused {exc}"


def _process_writer(args):
    path, i, overwrite = args
    return _slow_writer(path, i, _BARRIER, overwrite)


_BARRIER = None


def _init(barrier):
    global _BARRIER
    _BARRIER = barrier


def _check_one_winner(path: Path, results: list[str]) -> None:
    ok = [r for r in results if r.startswith("ok")]
    assert len(ok) == 1, results
    assert all("exists" in r for r in results if r.startswith("refused")), results
    winner = ok[0].split()[1]
    assert path.read_text() == f"writer {winner}\n" * 200          # complete, and the winner's, not mixed
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]   # no temporary file left


def test_concurrent_threads_without_overwrite_exactly_one_wins(tmp_path):
    path = tmp_path / "out.csv"
    barrier = threading.Barrier(WRITERS)
    results: list[str] = [""] * WRITERS

    def run(i):
        results[i] = _slow_writer(str(path), i, barrier, False)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(WRITERS)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    _check_one_winner(path, results)


@pytest.mark.timeout(120)
def test_concurrent_processes_without_overwrite_exactly_one_wins(tmp_path):
    path = tmp_path / "model.toml"
    ctx = mp.get_context("spawn")
    barrier = ctx.Barrier(WRITERS)
    with ctx.Pool(WRITERS, initializer=_init, initargs=(barrier,)) as pool:
        results = pool.map(_process_writer, [(str(path), i, False) for i in range(WRITERS)])
    _check_one_winner(path, results)


def test_concurrent_overwrite_leaves_one_complete_version(tmp_path):
    path = tmp_path / "fig.png"
    barrier = threading.Barrier(WRITERS)
    results: list[str] = [""] * WRITERS
    threads = [threading.Thread(target=lambda i=i: results.__setitem__(i, _slow_writer(str(path), i, barrier, True)))
               for i in range(WRITERS)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert all(r.startswith("ok") for r in results), results
    text = path.read_text()
    assert len(set(text.splitlines())) == 1 and text.count("\n") == 200


def test_no_hard_links_still_exclusive(tmp_path, monkeypatch):
    def no_link(src, dst):
        raise OSError(errno.EPERM, "Operation not permitted")

    monkeypatch.setattr(os, "link", no_link)
    p = tmp_path / "a.txt"
    write_text_atomic(p, "first", overwrite=False)
    with pytest.raises(NanoposError, match="exists"):
        write_text_atomic(p, "second", overwrite=False)
    assert p.read_text() == "first"
    assert [q.name for q in tmp_path.iterdir()] == ["a.txt"]


@pytest.mark.parametrize("overwrite", [True, False])
def test_enospc_is_one_line_and_keeps_previous_file(tmp_path, monkeypatch, overwrite):
    p = tmp_path / "log.csv"
    if overwrite:
        p.write_text("previous")
    else:
        p = tmp_path / "new.csv"

    def full(self, data):                      # half of the data lands, then the device is full
        with open(self, "wb") as fh:
            fh.write(data[: len(data) // 2])
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Path, "write_bytes", full)
    with pytest.raises(NanoposError) as info:
        write_bytes_atomic(p, b"x" * 100_000, overwrite=overwrite)
    monkeypatch.undo()
    msg = str(info.value)
    assert "no space left" in msg and "\n" not in msg and str(p) in msg
    if overwrite:
        assert p.read_text() == "previous"
    else:
        assert not p.exists()
    assert [q.name for q in tmp_path.iterdir()] == (["log.csv"] if overwrite else [])


@pytest.mark.timeout(120)
def test_file_size_limit_in_a_subprocess(tmp_path):
    """RLIMIT_FSIZE (disk full by quota): one line from the CLI-style handler, old file intact."""
    target = tmp_path / "u_next.csv"
    target.write_text("old version\n")
    code = textwrap.dedent(f"""
        import resource, signal, sys
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)       # EFBIG instead of a kill
        resource.setrlimit(resource.RLIMIT_FSIZE, (50_000, 50_000))
        from nanopos.errors import NanoposError
        from nanopos.fileio import write_text_atomic
        try:
            write_text_atomic({str(target)!r}, "1.0,2.0\\n" * 100_000, overwrite=True)
        except NanoposError as exc:
            print(f"nanopos: error: {{exc}}", file=sys.stderr)
            sys.exit(1)
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=100)
    assert r.returncode == 1, r.stderr
    assert r.stderr.count("\n") == 1 and "file too large" in r.stderr, r.stderr
    assert target.read_text() == "old version\n"
    assert [q.name for q in tmp_path.iterdir()] == ["u_next.csv"]


def test_fileio_module_has_one_hdf5_reader():
    """identify and ilc update share one MAT v7.3 / HDF5 reader (fileio.read_hdf5_numeric)."""
    import inspect

    from nanopos.control.ilc import io as ilc_io
    from nanopos.identify import io as id_io

    assert "read_hdf5_numeric" in inspect.getsource(ilc_io._read_mat)
    assert "read_hdf5_numeric" in inspect.getsource(id_io._read_hdf5)
    assert callable(fileio.read_hdf5_numeric)
