"""Warnings where the data do not support the fit (coherence, error, phase, damping resolution),
excitation below one DAC step, and --prior accepting a system file."""

import json

import control
import numpy as np
import pytest

from nanopos.cli.main import main
from nanopos.identify.excitation import bands_below, dac_step_v, dac_step_warning
from nanopos.identify.experiment import LinearRig
from nanopos.identify.fit import fit_report, fit_tf, fit_warnings, local_line_spacing_hz
from nanopos.identify.frf import FRF, periodic_estimate
from nanopos.identify.io import write_signal_csv

F0, ZETA, K = 18.4, 0.01, 2e-3          # a voice-coil stage: 18.4 Hz, zeta 0.01, 2 mm/V static
W0 = 2 * np.pi * F0
G = control.tf([K * W0 ** 2], [1.0, 2 * ZETA * W0, W0 ** 2])


def frf_on(df_hz, f_max=1000.0):
    f = np.arange(df_hz, f_max + df_hz / 2, df_hz)
    f = f[f >= 1.0]
    return FRF(f, np.asarray(G(2j * np.pi * f), dtype=complex))


def test_damping_unresolved_on_coarse_lines_names_the_period():
    frf = frf_on(0.5)                                   # a 2 s period: 0.5 Hz lines, 2 zeta f = 0.368 Hz
    fit = fit_tf(frf, 0, 2)
    warns = fit_warnings(frf, fit)
    assert len(warns) == 1
    assert "18.4 Hz" in warns[0] and "2*zeta*f = 0.368 Hz" in warns[0] and "2 x 0.5 Hz" in warns[0]
    assert "period >= 2/(2*zeta*f) = 5.43 s" in warns[0]
    assert fit_warnings(frf_on(0.125), fit_tf(frf_on(0.125), 0, 2)) == []   # 8 s period: 2 x 0.125 < 0.368


def test_local_line_spacing():
    f = np.array([1.0, 2.0, 3.0, 5.0, 9.0])
    assert local_line_spacing_hz(np.arange(1, 100, 0.5), 18.4) == 0.5
    assert local_line_spacing_hz(f, 4.0) == 4.0        # gaps 1, 2 | 4: the widest at or next to it


def test_noisy_band_warns_coherence_error_and_phase():
    rng = np.random.default_rng(1)
    frf0 = frf_on(1.0)
    H, f = frf0.response.copy(), frf0.f_hz
    hi = f >= 100
    sigma = 3 * np.abs(H)                               # noise 3x the response above 100 Hz
    H[hi] += sigma[hi] * (rng.normal(size=hi.sum()) + 1j * rng.normal(size=hi.sum())) / np.sqrt(2)
    coh = np.where(hi, 1 / (1 + 9.0), 1.0)
    frf = FRF(f, H, coh)
    fit = fit_tf(frf, 0, 2, delay_s=0.0, weights="coherence")   # the clean low band leads the fit
    rep = fit_report(frf, fit)
    warns = fit_warnings(frf, fit, rep)
    assert [w.split(":")[0] for w in warns[:1]] == ["median coherence 0.10 over 100-1000 Hz (below 0.5)"]
    err = [w for w in warns if w.startswith("the fit misses the data")]
    assert len(err) == 1 and "over 100-1000 Hz" in err[0]
    assert rep[2]["median_rel_error"] > 0.3 and rep[0]["median_rel_error"] < 0.3
    ph = [w for w in warns if w.startswith("the data phase turns")]
    assert len(ph) == 1 and "the phase is unresolved" in ph[0]
    clean = FRF(f, frf0.response, np.ones(f.size))
    clean_warns = fit_warnings(clean, fit_tf(clean, 0, 2, delay_s=0.0))
    assert len(clean_warns) == 1 and clean_warns[0].startswith("the mode at 18.4 Hz")   # 1 Hz lines: damping only


def test_dac_step_and_bands_below():
    step = dac_step_v(16, 10.0)
    assert step == pytest.approx(305.18e-6, rel=1e-4)

    def amp(f):
        return np.where((f > 17.0) & (f < 20.0), 33e-6, 1.0)

    (lo, hi, a), = bands_below(amp, 1.0, 1000.0, step)
    assert lo == pytest.approx(17.0, rel=0.01) and hi == pytest.approx(20.0, rel=0.01) and a == 33e-6
    w = dac_step_warning(amp, 1.0, 1000.0, 16, 10.0, "system 'vc'", bound_m=10e-6)
    assert "33 uV" in w and "one DAC step of 305 uV (16 bit over +-10 V, system 'vc')" in w
    assert "at least 92.5 um" in w
    assert dac_step_warning(1.0, 1.0, 1000.0, 16, 10.0) is None
    assert bands_below(1e-3, 1.0, 10.0, step) == []


def test_excite_warns_below_dac_step_and_accepts_system_prior(tmp_path, capsys):
    sysf = tmp_path / "sys.toml"
    assert main(["init", "single-axis", "--out", str(sysf)]) == 0
    capsys.readouterr()
    out = tmp_path / "c.csv"
    assert main(["identify", "excite", str(out), "--system", str(sysf), "--u-max", "0.0001",
                 "--period-s", "0.5", "--periods", "2"]) == 0
    err = capsys.readouterr().err
    assert "falls to 100 uV over 1-1000 Hz, below one DAC step of 305 uV" in err
    assert "raise the amplitude to at least 0.000305 V" in err
    # a system file as the prior: its composed plant schedules the chirp (before: "no [tf.fit]")
    assert main(["identify", "excite", str(out), "--system", str(sysf), "--bound-um", "10", "--prior", str(sysf),
                 "--u-max", "4", "--period-s", "0.5", "--periods", "2", "--force"]) == 0
    res = capsys.readouterr()
    assert "wrote" in res.out and "no transfer function" not in res.err
    # ... and it is the schedule of that plant: the template's plant is Eq. (3.1), the bundled prior
    ref = tmp_path / "ref.csv"
    assert main(["identify", "excite", str(ref), "--system", str(sysf), "--bound-um", "10", "--prior",
                 "single-axis", "--u-max", "4", "--period-s", "0.5", "--periods", "2"]) == 0
    flat = tmp_path / "flat.csv"
    assert main(["identify", "excite", str(flat), "--system", str(sysf), "--u-max", "4", "--period-s", "0.5",
                 "--periods", "2"]) == 0
    capsys.readouterr()
    from nanopos.fileio import read_csv_table

    u_sys, u_ref, u_flat = (read_csv_table(f).columns["u"] for f in (out, ref, flat))
    np.testing.assert_allclose(u_sys, u_ref, rtol=0, atol=1e-8)
    assert np.max(np.abs(u_sys - u_flat)) > 0.5             # scheduled, not the flat chirp
    bad = tmp_path / "empty.toml"
    bad.write_text('[meta]\nname = "x"\n')
    assert main(["identify", "excite", str(out), "--bound-um", "10", "--prior", str(bad), "--force"]) == 1
    err = capsys.readouterr().err
    assert "system file with [axis.*] tables" in err and "--name" not in err


def test_cli_data_json_lists_warnings(tmp_path, capsys):
    fs, n = 10_000.0, 10_000                             # 1 s period, 3 periods, unscheduled chirp
    t = np.arange(n) / fs
    u1 = 0.003 * np.sin(2 * np.pi * (1.0 * 1000.0 ** (t / 1.0) - 1.0) / np.log(1000.0))
    u = np.tile(u1, 3)
    y = LinearRig(G, fs, 20e-9, 5e-9, seed=2)(u)
    rec = write_signal_csv(tmp_path / "rec.csv", {"u": u, "y": y}, fs)
    model = tmp_path / "p.toml"
    assert main(["identify", "--data", str(rec), "--orders", "0/2", "--period-samples", str(n), "--json",
                 "--out", str(model)]) == 0
    cap = capsys.readouterr()
    res = json.loads(cap.out)
    assert any(w.startswith("median coherence") and "100-1000 Hz" in w for w in res["warnings"])
    assert any(w.startswith("the fit misses the data over 100-1000 Hz") for w in res["warnings"])
    assert all(f"nanopos: warning: {w}" in cap.err for w in res["warnings"])
    assert main(["identify", "show", str(model), "--json"]) == 0          # the model file keeps them
    assert json.loads(capsys.readouterr().out)["warnings"] == res["warnings"]


def test_chirp_design_below_dac_step():
    from nanopos.identify.experiment import ChirpDesign, chirp_dac_warning
    from nanopos.plant.linear import single_axis_plant

    def gain(P):
        return lambda f: np.abs(P(2j * np.pi * np.asarray(f)))

    d = ChirpDesign(bound_m=10e-6, u_max=4.0)            # peak |G| = K / (2 zeta) = 0.1 m/V
    w = chirp_dac_warning(d, gain(G), 16, 10.0, "system 'vc'")
    assert w is not None and "falls to 50" in w and "below one DAC step of 305 uV" in w
    assert chirp_dac_warning(d, gain(single_axis_plant()), 16, 10.0) is None     # the thesis stage: fine


def test_a_discrete_system_plant_is_a_prior_in_s():
    """A z-domain plant was evaluated at z = 2*pi*j*f: |G| flat at 1e-7 instead of 1.7e-4 .. 3e-7 m/V."""
    import control

    from nanopos.errors import NanoposError
    from nanopos.sim.identification import continuous_plant

    P = control.tf([26.49e3], [1.0, 2.007, 1.349e4])
    Pd = control.sample_system(P, 1e-4, "zoh")
    Pc = continuous_plant(Pd)
    f = np.array([1.0, 100.0, 1000.0])
    np.testing.assert_allclose(Pc(2j * np.pi * f), P(2j * np.pi * f), rtol=1e-6)
    np.testing.assert_allclose(continuous_plant(P)(2j * np.pi * f), P(2j * np.pi * f), rtol=1e-12)
    with pytest.raises(NanoposError, match="no real continuous equivalent"):
        continuous_plant(control.tf([1.0], [1.0, 0.5], 1e-4))         # a pole at z = -0.5
