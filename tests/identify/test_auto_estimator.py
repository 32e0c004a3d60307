"""Issue 15: `identify --data` checks its input before its outputs, and picks the periodic
estimator by itself for a periodic excitation (recorded period, or autocorrelation)."""

import json

import numpy as np
import pytest
from scipy import signal

from nanopos.cli.main import main
from nanopos.identify import excitation as exc
from nanopos.identify.frf import detect_period
from nanopos.errors import NanoposError
from nanopos.identify.io import read_recording, write_signal_csv

FS = 5000.0
F0, ZETA = 80.0, 0.01          # the lightly damped mode of the test plant


def _record(tmp_path, name="rec.csv", period_samples=None, n_periods=4, noise=0.02):
    """A periodic chirp through a second-order plant [m/V] with output noise, written as CSV."""
    n = int(FS)                                                     # 1 s periods
    _, u1 = exc.chirp_signal(2.0, 1000.0, n / FS, FS, 1.0, "logarithmic", taper_s=0.02)
    u = exc.repeat_periods(u1, n_periods)
    wn = 2 * np.pi * F0
    b, a = signal.cont2discrete(([1e-3 * wn ** 2], [1, 2 * ZETA * wn, wn ** 2]), 1 / FS, "zoh")[:2]
    y = signal.lfilter(np.ravel(b), a, u)
    y = y + np.random.default_rng(0).normal(0, noise * np.std(y), y.size)
    return write_signal_csv(tmp_path / name, {"t": np.arange(u.size) / FS, "u": u, "y": y}, FS,
                            period_samples=period_samples)


def _first_mode(out):
    mode = min((p for p in out["poles"] if p["kind"] == "complex"), key=lambda p: abs(p["f_hz"] - F0))
    return mode["f_hz"], mode["zeta"]


def test_missing_input_is_reported_before_an_existing_output(tmp_path, capsys):
    (tmp_path / "plant.toml").write_text("")
    rc = main(["identify", "--data", str(tmp_path / "recorded.csv"), "--orders", "0/2",
               "--out", str(tmp_path / "plant.toml")])
    err = capsys.readouterr().err
    assert rc == 1 and err.startswith("nanopos: error:") and err.count("\n") == 1
    assert "no such file" in err and "exists" not in err


def test_periodic_excitation_detected_without_period_samples(tmp_path, capsys):
    p = _record(tmp_path)
    assert read_recording(p).period_samples is None
    rc = main(["identify", "--data", str(p), "--orders", "0/2", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert "periodic" in out["summary"] and "autocorrelation" in out["summary"]
    f, z = _first_mode(out)
    assert f == pytest.approx(F0, rel=1e-3) and z == pytest.approx(ZETA, rel=0.03)


def test_period_recorded_by_excite_is_used(tmp_path, capsys):
    p = _record(tmp_path, period_samples=int(FS))
    assert read_recording(p).period_samples == int(FS)
    assert main(["identify", "--data", str(p), "--orders", "0/2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert "recorded in the file" in out["summary"]
    assert _first_mode(out)[1] == pytest.approx(ZETA, rel=0.03)
    # `identify excite` records the period it wrote
    c = tmp_path / "chirp.csv"
    assert main(["identify", "excite", str(c), "--period-s", "0.2", "--periods", "3", "--fs", "5000"]) == 0
    assert "# period_samples = 1000" in c.read_text().splitlines()[1]


def test_detect_period_cases():
    _, u1 = exc.chirp_signal(1.0, 500.0, 0.5, FS, 1.0, "logarithmic", taper_s=0.01)
    assert detect_period(exc.repeat_periods(u1, 3)) == u1.size
    assert detect_period(u1) is None                                         # one chirp
    assert detect_period(np.random.default_rng(1).normal(size=20_000)) is None    # noise
    lines = exc.multisine_lines(1.0, 1000.0, FS, 2000)
    assert detect_period(exc.repeat_periods(exc.schroeder_multisine(lines, 2000, rms=1.0), 4)) == 2000


def test_csv_reader_is_numpy_loadtxt_with_one_line_errors(tmp_path):
    p = tmp_path / "r.csv"
    p.write_text("# fs = 1000\n# period_samples = 8\n\nu,y\n" + "".join(f"{k},{2 * k}\n" for k in range(32))
                 + "# a comment between rows\n\n")
    rec = read_recording(p)
    assert rec.fs == 1000.0 and rec.period_samples == 8 and rec.n == 32
    assert np.array_equal(rec.y, 2 * np.arange(32.0))
    p.write_text("# fs = 1000\nu,y\n" + "1,2\n" * 20 + "3\n")
    with pytest.raises(NanoposError, match=r"data row 21 has 1 fields, the header has 2 \(line 23\)"):
        read_recording(p)


def test_periodic_estimator_without_any_period_is_one_line(tmp_path, capsys):
    u = np.random.default_rng(2).normal(size=4000)                  # not periodic
    p = write_signal_csv(tmp_path / "noise.csv", {"u": u, "y": 1e-3 * u}, FS)
    rc = main(["identify", "--data", str(p), "--orders", "0/2", "--estimator", "periodic"])
    err = capsys.readouterr().err
    assert rc == 1 and err.startswith("nanopos: error:") and err.count("\n") == 1
    assert "needs --period-samples" in err
    # auto on the same record says it found no periodic excitation and uses H1
    assert main(["identify", "--data", str(p), "--orders", "0/2", "--json"]) == 0
    assert "no periodic excitation found" in json.loads(capsys.readouterr().out)["summary"]
