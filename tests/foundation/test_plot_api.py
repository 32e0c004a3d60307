"""nanopos.plot: each figure function returns a Figure with the expected axes, labels and marks,
and the CLI's --plot options draw with these functions (one implementation of each figure)."""

from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.figure import Figure

from nanopos import plot
from nanopos.cli.main import main
from nanopos.control import analysis as an
from nanopos.control.shaping import sampled_or_continuous_loop
from nanopos.errors import NanoposError
from nanopos.identify.frf import FRF
from nanopos.plant.linear import single_axis_controller, single_axis_plant

FS = 10_000.0


def _spy(monkeypatch, name):
    """Replace nanopos.plot.<name> by a wrapper that records its calls and figures."""
    real, calls = getattr(plot, name), []

    def wrapper(*args, **kw):
        fig = real(*args, **kw)
        calls.append((args, kw, fig))
        return fig

    monkeypatch.setattr(plot, name, wrapper)
    return calls


def _lines(ax, gid):
    return [ln for ln in ax.get_lines() if ln.get_gid() == gid]


# --------------------------------------------------------------------------- loop
def test_loop_of_p_and_c_marks_the_gain_crossover_of_loop_margins():
    P, C = single_axis_plant(), single_axis_controller()
    fig = plot.loop((P, C), fs_hz=FS)
    assert isinstance(fig, Figure) and len(fig.axes) == 4
    am, ap, anyq, ast = fig.axes
    m = an.loop_margins(sampled_or_continuous_loop(P, C, FS))
    (gc,) = _lines(am, "gain-crossover")
    assert gc.get_xdata()[0] == pytest.approx(m.gain_crossover_hz) and gc.get_ydata()[0] == 0.0
    (pc,) = _lines(am, "phase-crossover")
    assert pc.get_xdata()[0] == pytest.approx(m.phase_crossover_hz)
    assert pc.get_ydata()[0] == pytest.approx(-m.gain_margin_db)
    assert any(f"PM {m.phase_margin_deg:.1f} deg" in t.get_text() for t in ap.get_legend().get_texts())
    assert am.get_ylabel() == "magnitude [dB]" and ap.get_ylabel() == "phase of L [deg]"
    assert ap.get_xlabel() == "frequency [Hz]" and am.get_xscale() == "log"
    assert (anyq.get_xlabel(), anyq.get_ylabel()) == ("Re L [-]", "Im L [-]")
    assert {ln.get_label() for ln in ast.get_lines()} >= {"|S|", "|T|"}


def test_loop_of_l_and_of_a_response_array():
    L = single_axis_plant() * single_axis_controller()
    fig = plot.loop(L, title="continuous")
    m = an.loop_margins(L)
    (gc,) = _lines(fig.axes[0], "gain-crossover")
    assert gc.get_xdata()[0] == pytest.approx(m.gain_crossover_hz)
    f = np.geomspace(1, 2000, 800)
    fig = plot.loop(an.freqresp(L, f), f_hz=f, margins=False)
    assert not _lines(fig.axes[0], "gain-crossover") and len(fig.axes) == 4
    with pytest.raises(NanoposError, match="needs its frequencies"):
        plot.loop(an.freqresp(L, f))
    with pytest.raises(NanoposError, match="sample a \\(P, C\\) pair"):
        plot.loop(L, fs_hz=FS)


# --------------------------------------------------------------------------- FRF
def test_frf_draws_data_fit_and_coherence():
    from nanopos.identify.fit import fit_tf

    P = single_axis_plant()
    f = np.geomspace(5, 500, 200)
    data = FRF(f, an.freqresp(P, f), np.full(f.size, 0.98), method="periodic")
    fit = fit_tf(data, 0, 2)
    fig = plot.frf(data, fit, title="t")
    am, ap, ac = fig.axes
    assert am.get_ylabel() == "magnitude [um/V]" and ap.get_ylabel() == "phase [deg]"
    assert ac.get_ylabel() == "coherence [-]" and ac.get_xlabel() == "frequency [Hz]"
    labels = [ln.get_label() for ln in am.get_lines()]
    assert labels[0] == "data (periodic)" and labels[1].startswith("fit 0/2")
    # the data's magnitude in um/V: the DC gain of Eq. (3.1) is about 1 mm/V
    assert am.get_lines()[0].get_ydata()[0] == pytest.approx(np.abs(data.response[0]) * 1e6)
    assert len(plot.frf(FRF(f, data.response)).axes) == 2       # no coherence: two panels


# --------------------------------------------------------------------------- ILC
def test_ilc_run_panels():
    fs, n = 10_000.0, 2000
    t = np.arange(n) / fs
    first = 1e-6 * np.sin(2 * np.pi * 5 * t)
    run = SimpleNamespace(rms_error=np.geomspace(7e-7, 1e-9, 11), first_error=first, last_error=first * 1e-3)
    fig = plot.ilc_run(run, fs)
    a1, a2, a3 = fig.axes
    assert a1.get_xlabel() == "iteration [-]" and a1.get_ylabel() == "RMS tracking error [nm]"
    assert a1.get_yscale() == "log" and a1.get_lines()[0].get_ydata()[0] == pytest.approx(700.0)
    assert a2.get_xlabel() == "time [s]" and a2.get_ylabel() == "tracking error [nm]"
    assert [ln.get_label() for ln in a2.get_lines()] == ["feedback only", "iteration 10"]
    assert a3.get_xlabel() == "frequency [Hz]" and a3.get_ylabel() == "error PSD [nm²/Hz]"
    xy = SimpleNamespace(rms_error=run.rms_error, first_error=np.c_[first, first], last_error=np.c_[first, first])
    assert len(plot.ilc_run(xy, fs).axes[1].get_lines()) == 4
    assert plot.ilc_run(xy, fs, axis=1).axes[1].get_ylabel() == "Y tracking error [nm]"


def test_ilc_criterion_draws_the_curve_the_bound_and_the_maximum():
    from nanopos.control.ilc import analysis as A
    from nanopos.control.ilc import filters as F

    from nanopos.control.ilc.rig import system_loop

    T = system_loop("single-axis")[0]                    # the printed loop: max 1.44, above 1 from ~352 Hz
    c = A.convergence_criterion(T, F.phase_lead(0.5, 6, FS), F.butterworth_q(7, 400.0, FS), n=2000)
    fig = plot.ilc_criterion(c, title="t")
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    am, anyq = fig.axes
    (curve,) = _lines(am, "criterion")
    assert np.allclose(curve.get_xdata(), c.f_hz) and np.allclose(curve.get_ydata(), np.abs(c.values))
    (bound,) = _lines(am, "bound")
    assert list(bound.get_ydata()) == [1.0, 1.0]
    (peak,) = _lines(am, "max")
    assert peak.get_xdata()[0] == pytest.approx(c.f_at_max_hz) and peak.get_ydata()[0] == pytest.approx(c.max_value)
    (exit_line,) = _lines(am, "exit")                   # where |Q(1-LT)| first exceeds 1
    assert c.exit_hz is not None and exit_line.get_xdata()[0] == pytest.approx(c.exit_hz)
    assert (am.get_xlabel(), am.get_ylabel(), am.get_xscale()) == ("frequency [Hz]", "|Q(1-LT)| [-]", "log")
    assert (anyq.get_xlabel(), anyq.get_ylabel()) == ("Re Q(1-LT) [-]", "Im Q(1-LT) [-]")
    (nyq,) = _lines(anyq, "criterion")
    assert np.allclose(nyq.get_xdata(), c.values.real) and _lines(anyq, "unit-circle")
    # several criteria on one figure, no Nyquist panel
    two = plot.ilc_criterion({"a": c, "b": SimpleNamespace(f_hz=c.f_hz, values=0.5 * c.values)}, nyquist=False)
    assert len(two.axes) == 1 and len(_lines(two.axes[0], "criterion")) == 2 and len(_lines(two.axes[0], "max")) == 2
    with pytest.raises(NanoposError, match="differ in shape"):
        plot.ilc_criterion(SimpleNamespace(f_hz=c.f_hz[:3], values=c.values))


# --------------------------------------------------------------------------- twin record
@pytest.fixture(scope="module")
def sine():
    from nanopos.sim import SingleAxisTwin
    from nanopos.sim import experiments as ex

    return ex.Sine(amplitude=1e-3, frequency=2.0, periods=2).run(SingleAxisTwin(seed=0, fidelity="linear"))


def test_record_draws_signals_and_limit_lines(sine):
    fig = plot.record(sine)
    axes = fig.axes
    assert [a.get_ylabel() for a in axes] == ["position [um]", "r - y [um]", "command [V]", "current [A]",
                                             "drive voltage [V]", "coil power [W]"]
    assert axes[-1].get_xlabel() == "time [s]"
    assert {"reference", "measured"} <= {ln.get_label() for ln in axes[0].get_lines()}
    lim = sine.record.limits
    dac = _lines(axes[2], "limit:dac_range_v")
    assert sorted(ln.get_ydata()[0] for ln in dac) == pytest.approx([-lim["dac_range_v"], lim["dac_range_v"]])
    if lim.get("current_limit_a") is not None:
        cur = _lines(axes[3], "limit:current_limit_a")
        assert sorted(ln.get_ydata()[0] for ln in cur) == pytest.approx([-lim["current_limit_a"],
                                                                         lim["current_limit_a"]])
    assert not any(ln.get_gid() for a in plot.record(sine, limits=False).axes for ln in a.get_lines())
    assert len(plot.record(sine.record, actuator=False).axes) == 2


def test_record_current_limit_line_drawn_when_rated(sine):
    rec = sine.record
    from dataclasses import replace

    rated = replace(rec, limits={**rec.limits, "current_limit_a": 10.0})
    cur = _lines(plot.record(rated).axes[3], "limit:current_limit_a")
    assert sorted(ln.get_ydata()[0] for ln in cur) == [-10.0, 10.0]


# --------------------------------------------------------------------------- flexure
def test_modes_and_zero_loci():
    fig = plot.modes("mech1", 5e-3, max_modes=2)
    assert len(fig.axes) == 2 and all(a.get_title().startswith(f"mode {k + 1}:") and a.get_title().endswith("Hz")
                                      for k, a in enumerate(fig.axes))
    vals = np.linspace(0, 1, 5)
    z = 2 * np.pi * (np.array([[-1 + 150j, -1 - 150j]]) + vals[:, None])
    fig = plot.zero_loci(("locus", vals, z), "t")
    ax = fig.axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("Re(z)/2pi [Hz]", "Im(z)/2pi [Hz]")
    assert ax.collections[0].get_offsets().shape == (5, 2)          # upper half plane only
    assert plot.zero_loci(("locus", vals, z), band_hz=(200, 300)).axes[0].collections[0].get_offsets().shape[0] == 0


# --------------------------------------------------------------------------- the CLI draws with nanopos.plot
def test_simulate_plot_uses_plot_record(monkeypatch, tmp_path):
    calls = _spy(monkeypatch, "record")
    png = tmp_path / "s.png"
    assert main(["simulate", "single-axis", "sine", "--amplitude", "1e-3", "--periods", "1", "--fidelity", "linear",
                 "--no-log", "--plot", str(png)]) == 0
    assert len(calls) == 1 and png.stat().st_size > 10_000
    assert len(calls[0][2].axes) == 6


def test_control_analyze_plot_uses_plot_loop(monkeypatch, tmp_path):
    calls = _spy(monkeypatch, "loop")
    png = tmp_path / "l.png"
    assert main(["control", "analyze", "--system", "single-axis", "--plot", str(png)]) == 0
    assert len(calls) == 1 and png.stat().st_size > 10_000
    assert _lines(calls[0][2].axes[0], "gain-crossover")


def test_ilc_run_plot_uses_plot_ilc_run(monkeypatch, tmp_path, capsys):
    calls = _spy(monkeypatch, "ilc_run")
    png, log = tmp_path / "i.png", tmp_path / "i.h5"
    assert main(["ilc", "run", "--backend", "linear", "--iterations", "3", "--loop-gain-factor", "0.631",
                 "--log", str(log), "--plot", str(png), "--json"]) == 0
    assert len(calls) == 1 and png.stat().st_size > 10_000
    a2 = calls[0][2].axes[1]
    assert [ln.get_label() for ln in a2.get_lines()] == ["feedback only", "iteration 2"]


def test_ilc_analyze_plot_uses_plot_ilc_criterion(monkeypatch, tmp_path, capsys):
    calls = _spy(monkeypatch, "ilc_criterion")
    png = tmp_path / "c.png"
    assert main(["ilc", "analyze", "--plot", str(png)]) == 0
    assert len(calls) == 1 and png.stat().st_size > 10_000
    fig = calls[0][2]
    assert isinstance(fig, Figure) and _lines(fig.axes[0], "criterion") and _lines(fig.axes[0], "bound")


def test_flexure_modes_plot_uses_plot_modes(monkeypatch, tmp_path, capsys):
    calls = _spy(monkeypatch, "modes")
    png = tmp_path / "m.png"
    assert main(["flexure", "modes", "mech1", "--plot", str(png)]) == 0
    assert len(calls) == 1 and png.exists()


def test_identify_plot_uses_plot_frf(monkeypatch, tmp_path, capsys):
    from nanopos.identify.io import write_signal_csv

    calls = _spy(monkeypatch, "frf")
    fs, n = 10_000.0, 4000
    rng = np.random.default_rng(0)
    u = np.tile(rng.standard_normal(n), 3)
    from scipy.signal import lfilter

    b, a = np.array([0.02]), np.array([1.0, -0.98])
    y = lfilter(b, a, u)
    rec = write_signal_csv(tmp_path / "rec.csv", {"u": u, "y": y}, fs)
    png = tmp_path / "f.png"
    assert main(["identify", "--data", str(rec), "--output", "y", "--orders", "0/1", "--period-samples", str(n),
                 "--plot", str(png), "--json"]) == 0, capsys.readouterr().err
    assert len(calls) == 1 and png.exists()
