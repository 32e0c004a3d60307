"""Reading recorded data (CSV/HDF5/MAT), one-line errors, and the model TOML round trip."""

import h5py
import numpy as np
import pytest
from scipy import io as sio

from nanopos import params
from nanopos.errors import NanoposError
from nanopos.identify.fit import fit_sk, nmp_pair
from nanopos.identify.frf import FRF
from nanopos.identify.io import read_model_toml, read_recording, real_factors, write_model_toml, write_signal_csv
from nanopos.plant.linear import single_axis_plant, xy_plant

N = 200
U = np.sin(np.arange(N) * 0.1)
Y = 1e-6 * np.cos(np.arange(N) * 0.1)


def test_csv_with_fs_comment_round_trip(tmp_path):
    p = write_signal_csv(tmp_path / "rec.csv", {"u": U, "y": Y}, 10_000.0)
    rec = read_recording(p)
    assert rec.fs == 10_000.0 and rec.n == N
    np.testing.assert_allclose(rec.u, U, rtol=1e-9)
    np.testing.assert_allclose(rec.y, Y, rtol=1e-9)


def test_csv_rate_from_time_column(tmp_path):
    p = tmp_path / "rec.csv"
    t = np.arange(N) / 2000.0
    np.savetxt(p, np.column_stack([t, U, Y]), delimiter=",", header="t,cmd,pos", comments="")
    rec = read_recording(p, input="cmd", output="pos")
    assert rec.fs == pytest.approx(2000.0)


@pytest.mark.parametrize("content, match", [
    ("", "no header"),
    ("u,y\n", "no data rows"),
    ("u,y\n1,2\n3\n", r"data row 2 has 1 fields, the header has 2 \(line 3\)"),
    ("u,y\n1,abc\n", "non-numeric"),
    ("u,u\n1,2\n", "column .u. appears twice"),
    ("# fs = fast\nu,y\n" + "1,2\n3,4\n" * 10, "bad .# fs = .... comment"),
    ("a,b\n" + "1,2\n" * 20, "no input column 'u'; available: a, b"),
    ("u,y\n" + "1,2\n" * 20, "sample rate unknown"),
    ("t,u,y\n0,1,2\n1,1,2\n3,1,2\n" + "", "only 3 samples"),
])
def test_malformed_csv_gives_one_line_errors(tmp_path, content, match):
    p = tmp_path / "bad.csv"
    p.write_text(content)
    with pytest.raises(NanoposError, match=match) as err:
        read_recording(p)
    assert "\n" not in str(err.value)


def test_nonuniform_time_and_nan_are_rejected(tmp_path):
    p = tmp_path / "t.csv"
    t = np.arange(N) / 1000.0
    t[50] += 1e-4
    np.savetxt(p, np.column_stack([t, U, Y]), delimiter=",", header="t,u,y", comments="")
    with pytest.raises(NanoposError, match="not uniformly sampled"):
        read_recording(p)
    y = Y.copy()
    y[7] = np.nan
    p2 = write_signal_csv(tmp_path / "nan.csv", {"u": U, "y": y}, 1000.0)
    with pytest.raises(NanoposError, match="NaN/inf \\(first at sample 7\\)"):
        read_recording(p2)


def test_hdf5_with_rate_attribute_and_group_paths(tmp_path):
    p = tmp_path / "rec.h5"
    with h5py.File(p, "w") as fh:
        g = fh.create_group("run1")
        g.create_dataset("u", data=U)
        g.create_dataset("y", data=Y)
        g.attrs["fs"] = 5000.0
    rec = read_recording(p, input="run1/u", output="run1/y")
    assert rec.fs == 5000.0
    np.testing.assert_array_equal(rec.u, U)


def test_mat_file_with_fs_variable(tmp_path):
    p = tmp_path / "rec.mat"
    sio.savemat(p, {"cmd": U, "pos": Y, "fs": 10_000.0})
    rec = read_recording(p, input="cmd", output="pos")
    assert rec.fs == 10_000.0
    np.testing.assert_allclose(rec.y, Y)


def test_unreadable_files(tmp_path):
    with pytest.raises(NanoposError, match="no such file"):
        read_recording(tmp_path / "missing.csv")
    (tmp_path / "x.xlsx").write_text("?")
    with pytest.raises(NanoposError, match="unknown file type"):
        read_recording(tmp_path / "x.xlsx")
    (tmp_path / "x.h5").write_text("not hdf5")
    with pytest.raises(NanoposError, match="not a readable HDF5"):
        read_recording(tmp_path / "x.h5")
    (tmp_path / "x.mat").write_bytes(b"garbage" * 10)
    with pytest.raises(NanoposError, match="MAT"):
        read_recording(tmp_path / "x.mat")


def test_real_factors():
    f = real_factors(np.array([-2.0, -1 + 3j, -1 - 3j]))
    assert len(f) == 2
    np.testing.assert_allclose(f[0], [1.0, 2.0])
    np.testing.assert_allclose(f[1], [1.0, 2.0, 10.0])


@pytest.mark.parametrize("G, orders, known", [(single_axis_plant(), (2, 5), None),
                                              (xy_plant(), (9, 11), nmp_pair(7500.0))])
def test_model_toml_round_trip(tmp_path, G, orders, known):
    f = np.geomspace(1, 1000, 400)
    fit = fit_sk(FRF(f, G(2j * np.pi * f)), *orders, known=known, delay_s=0.0)
    p = write_model_toml(tmp_path / "model.toml", fit, extra={"quality": [{"band_hz": [1, 10], "x": 1.0}]})
    tf, delay, info = read_model_toml(p)
    s = 2j * np.pi * f
    np.testing.assert_allclose(tf(s), G(s), rtol=1e-7)
    assert delay == 0.0 and info["orders"] == list(orders)
    # and it is an ordinary nanopos parameter set
    spec = params.load(p).tf("fit")
    assert spec.source.startswith("nanopos identify")
    # never overwrite without the flag
    with pytest.raises(NanoposError, match="exists"):
        write_model_toml(p, fit)
    write_model_toml(p, fit, overwrite=True)


def test_model_toml_errors(tmp_path):
    f = np.geomspace(1, 100, 50)
    fit = fit_sk(FRF(f, 1 / (1 + 1j * f / 10)), 0, 1)
    with pytest.raises(NanoposError, match=".toml"):
        write_model_toml(tmp_path / "m.json", fit)
    with pytest.raises(NanoposError, match="identifier"):
        write_model_toml(tmp_path / "m.toml", fit, name="bad name")
    bad = tmp_path / "bad.toml"
    bad.write_text("[tf.fit]\nsource = 'x'\n")  # no gain
    with pytest.raises(NanoposError, match="malformed"):
        read_model_toml(bad)
    bad.write_text("not = [toml")
    with pytest.raises(NanoposError, match="not valid TOML"):
        read_model_toml(bad)
