"""Files are read safely: regular files only, size caps, unique columns, MAT v7.3, sane model TOMLs."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from nanopos import validate
from nanopos.control.ilc import io as IO
from nanopos.errors import NanoposError
from nanopos.identify.io import read_model_toml, read_recording, write_signal_csv

from .conftest import one_line_error, write_mat73

N = 200
FS = 10_000.0
CONFIG = ('fs_hz = 10000.0\nn_samples = 200\nlaw = "classical"\n[learning]\nkind = "phase-lead"\n'
          'gain = 0.5\nlead_samples = 6\n[robustness]\nkind = "none"\n')


@pytest.fixture
def config(tmp_path):
    p = tmp_path / "ilc.toml"
    p.write_text(CONFIG)
    return p


def _signals():
    rng = np.random.default_rng(1)
    return np.arange(N) / FS, rng.normal(size=N) * 1e-6, rng.normal(size=N) * 1e-7


def _fifo(path):
    os.mkfifo(path)
    return path


# ------------------------------------------------------------------ FIFO / device / folder
@pytest.mark.parametrize("what", ["ilc-log", "ilc-config", "identify-data", "model"])
def test_fifo_is_refused_at_once(tmp_path, config, what):
    """A FIFO where a file is expected used to block forever (`ilc update --log`, `identify --data`).

    Run as a subprocess with a time limit, so that a regression fails instead of hanging the suite.
    """
    if what == "ilc-log":
        args = ["ilc", "update", "--log", _fifo(tmp_path / "x.csv"), "--config", config, "--out", tmp_path / "u.csv"]
    elif what == "ilc-config":
        args = ["ilc", "update", "--log", tmp_path / "x.csv", "--config", _fifo(tmp_path / "c.toml"),
                "--out", tmp_path / "u.csv"]
    elif what == "identify-data":
        args = ["identify", "--data", _fifo(tmp_path / "x.csv"), "--orders", "2/5"]
    else:
        args = ["identify", "show", _fifo(tmp_path / "m.toml")]
    try:
        r = subprocess.run([sys.executable, "-m", "nanopos.cli.main", *map(str, args)], capture_output=True,
                           text=True, timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{what}: still blocked on the FIFO after 60 s")
    assert one_line_error(r.returncode, r.stderr) and "FIFO" in r.stderr, r.stderr


@pytest.mark.timeout(30)
def test_device_and_folder_are_refused(tmp_path, config):
    (tmp_path / "null.csv").symlink_to("/dev/null")      # /dev/null, not /dev/zero: a regression must not eat memory
    with pytest.raises(NanoposError, match="device"):
        IO.read_recorded_iteration(tmp_path / "null.csv", IO.load_config(config))
    with pytest.raises(NanoposError, match="device"):
        read_recording(tmp_path / "null.csv")
    (tmp_path / "dir.mat").mkdir()
    with pytest.raises(NanoposError, match="folder"):
        IO.read_recorded_iteration(tmp_path / "dir.mat", IO.load_config(config))
    (tmp_path / "d.toml").mkdir()
    with pytest.raises(NanoposError, match="folder"):
        read_model_toml(tmp_path / "d.toml")


def test_size_cap_per_format(tmp_path, config, monkeypatch):
    t, e, u = _signals()
    p = tmp_path / "trial.csv"
    np.savetxt(p, np.column_stack([t, e, u]), delimiter=",", header="t,e,u", comments="")
    monkeypatch.setitem(validate.MAX_FILE_BYTES, "csv", 1000)
    with pytest.raises(NanoposError, match="larger than"):
        IO.read_recorded_iteration(p, IO.load_config(config))
    with pytest.raises(NanoposError, match="larger than"):
        read_recording(p, output="e")
    monkeypatch.setitem(validate.MAX_FILE_BYTES, "toml", 10)
    with pytest.raises(NanoposError, match="larger than"):
        IO.load_config(config)


# ------------------------------------------------------------------ duplicate columns
@pytest.mark.parametrize("header,dup", [("t,e,e", "e"), ("t,e,u,u", "u"), ("t,e,E", "E")])
def test_ilc_csv_refuses_duplicate_columns(tmp_path, config, cli, header, dup):
    """`t,e,e` used to learn from the third column with u = 0; `t,e,u,u` took the last u."""
    t, e, u = _signals()
    cols = [t] + [e if h.lower() == "e" else u for h in header.split(",")[1:]]
    p = tmp_path / "trial.csv"
    np.savetxt(p, np.column_stack(cols), delimiter=",", header=header, comments="")
    code, _, err = cli("ilc", "update", "--log", p, "--config", config, "--out", tmp_path / "u.csv")
    assert one_line_error(code, err) and f"column '{dup}' appears twice" in err, err
    assert not (tmp_path / "u.csv").exists()


def test_ilc_csv_ragged_row_names_the_row(tmp_path, config):
    t, e, u = _signals()
    p = tmp_path / "trial.csv"
    lines = ["t,e,u"] + [f"{a},{b},{c}" for a, b, c in zip(t, e, u)]
    lines[7] = lines[7] + ",1"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(NanoposError, match="data row 7 has 4 fields"):
        IO.read_recorded_iteration(p, IO.load_config(config))


# ------------------------------------------------------------------ MAT v7.3
def test_ilc_update_reads_mat_v73_like_identify(tmp_path, config, cli):
    t, e, u = _signals()
    mat = tmp_path / "trial.mat"
    write_mat73(mat, t=t, e=e, u=u)
    csv = tmp_path / "trial.csv"
    np.savetxt(csv, np.column_stack([t, e, u]), delimiter=",", header="t,e,u", comments="", fmt="%.17g")
    cfg = IO.load_config(config)
    a, b = IO.read_recorded_iteration(mat, cfg), IO.read_recorded_iteration(csv, cfg)
    np.testing.assert_array_equal(a.error, b.error)
    np.testing.assert_array_equal(a.ilc_input, b.ilc_input)
    assert a.fs_hz == pytest.approx(FS)
    rec = read_recording(mat, input="u", output="e")     # the identification reader: same file, same values
    np.testing.assert_array_equal(rec.y, e)
    code, _, err = cli("ilc", "update", "--log", mat, "--config", config, "--out", tmp_path / "u.csv")
    assert code == 0, err
    assert (tmp_path / "u.csv").is_file()


def test_hdf5_reader_is_time_bounded(tmp_path, monkeypatch):
    """A damaged HDF5 file can spin inside one h5py call: the reader runs in a child with a time
    bound and refuses the file in one line when the bound passes (forced here with a bound of 0 s)."""
    t, e, u = _signals()
    mat = tmp_path / "trial.mat"
    write_mat73(mat, t=t, e=e, u=u)
    from nanopos.fileio import read_hdf5_numeric

    cols, _ = read_hdf5_numeric(mat)
    np.testing.assert_array_equal(cols["e"].ravel(), e)  # through the child: the same values
    monkeypatch.setenv("NANOPOS_HDF5_TIMEOUT", "0")
    with pytest.raises(NanoposError, match=r"damaged HDF5 file \(HDF5 did not finish reading it in 0 s\)"):
        read_recording(mat, input="u", output="e")


# ------------------------------------------------------------------ model TOML
GOOD = ('[tf.fit]\nsource = "x"\ngain = 2.0\nnum = []\nden = [[1.0, 10.0]]\nto_si = 1.0\n'
        '[identify]\ndelay_s = 0.0\n')


@pytest.mark.parametrize("text,needle", [
    ('tf = [1, 2]\n', "[tf] must be a table"),
    ('[[tf.fit]]\nsource = "x"\ngain = 1.0\n', "[tf.fit] must be a table"),
    (GOOD.replace("gain = 2.0", "gain = 0.0"), "gain must be a finite, non-zero"),
    (GOOD.replace("to_si = 1.0", "to_si = 0.0"), "to_si must be a finite, non-zero"),
    (GOOD.replace("num = []", "num = [[1.0, 1.0], [1.0, 2.0]]"), "1 poles"),
    (GOOD.replace("num = []", "num = 3"), "num must be a list of factors"),
    ('meta = 3\n' + GOOD, "[meta] must be a table"),
])
@pytest.mark.parametrize("as_json", [False, True])
def test_show_refuses_bad_models_in_both_modes(tmp_path, cli, text, needle, as_json):
    p = tmp_path / "m.toml"
    p.write_text(text)
    code, out, err = cli("identify", "show", p, *(["--json"] if as_json else []))
    assert one_line_error(code, err) and needle in err, err
    assert out == ""


def test_show_json_refuses_what_text_refuses(tmp_path, cli):
    p = tmp_path / "m.toml"
    p.write_text(GOOD + '[[identify.quality]]\nband_hz = [1.0, 10.0]\n')
    for extra in ([], ["--json"]):
        code, _, err = cli("identify", "show", p, *extra)
        assert one_line_error(code, err) and "quality band lacks" in err


def test_good_model_still_reads(tmp_path, cli):
    p = tmp_path / "m.toml"
    p.write_text(GOOD)
    code, out, err = cli("identify", "show", p, "--json")
    assert code == 0, err


def test_recording_with_huge_values_is_refused(tmp_path):
    p = write_signal_csv(tmp_path / "r.csv", {"u": np.ones(64), "y": np.full(64, 1e200)}, 1000.0)
    with pytest.raises(NanoposError, match="at most 1e\\+100"):
        read_recording(p)
