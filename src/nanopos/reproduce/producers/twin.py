"""Digital twin: hold noise, tracking with/without F(s), XY noise and coupling, servo amplifier.

Every number here comes from running the twin (nanopos.sim) the way the rig was run:
position holds read at the 1 kHz measurement bandwidth of §3.2, a 4 mm 2 Hz sine measured
over its last period after a fade-in, an open-loop broadband excitation of the XY twin
for the cross-axis FRFs, and the Appendix B test signal on the amplifier model.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from nanopos.electronics import ServoAmplifier, snr_db, thd_db
from nanopos.identify.frf import h1_estimate
from nanopos.plant import physical
from nanopos.sim import SingleAxisTwin, XYTwin
from nanopos.sim import experiments as ex

CHAPTERS = ("ch2", "ch3", "ch5", "appb")
ORDER = 40
SEED = 20260101


def _window_pp(y: np.ndarray, fs: float, rate: float = 1000.0, window_s: float = 1.0) -> float:
    """Mean peak-to-peak [m] of 1 s windows of ``y`` read at ``rate`` [Hz] (§3.2: 1 kHz)."""
    step = max(1, int(round(fs / rate)))
    z = y[::step]
    n = int(round(window_s * rate))
    k = z.size // n
    return float(np.mean([np.ptp(z[j * n:(j + 1) * n]) for j in range(k)]))


def _ch3(ctx) -> None:
    fs = 10_000.0
    # ---------------------------------------------------------------- hold (Fig. 3.6, 3.7)
    twin = SingleAxisTwin(seed=SEED, fidelity="full")
    hold = ex.Hold(duration=5.5, settle=0.5).run(twin)
    y = hold.record.y[hold.window]
    y = y - y.mean()
    rms = float(np.std(y))
    pp = _window_pp(y, fs)
    # attribution: jitter only (amplifier noise off)
    q = SingleAxisTwin(seed=SEED, fidelity="full", noise=False)
    yq = ex.Hold(duration=2.5, settle=0.5).run(q).record.y[5000:]
    from nanopos.control import analysis as an
    from nanopos.plant.linear import single_axis_controller, single_axis_plant

    Ls = an.sampled_loop(single_axis_plant(), single_axis_controller(), fs)
    fgrid = np.linspace(0.05, fs / 2 - 0.05, 100_000)
    s_mag = np.abs(an.freqresp(an.sensitivity(Ls), fgrid))
    s_rms = float(np.sqrt(np.mean(s_mag ** 2)))
    from scipy import signal as _sig

    sos = _sig.butter(2, 1000.0, fs=fs, output="sos")
    y_bw = _sig.sosfilt(sos, y)[1000:]
    hyp = ("the thesis' hold records pass a 1 kHz measurement bandwidth (§3.2: 'all the measurements shown "
           "in this chapter are taken at a bandwidth of 1 kHz'), modelled as a 2nd-order Butterworth low-pass "
           "on the twin's encoder record, with the 4 nm reading noise defined at the 10 kHz loop rate")
    ctx.set("ch3.hold.noise_rms_nm", rms * 1e9,
            reconciled={"value": float(np.std(y_bw)) * 1e9, "hypothesis": hyp},
            note=(f"full twin, 5 s hold after 0.5 s settling, measured (encoder) position RMS. Sources: 4 nm RMS "
                  f"encoder jitter + 5 nm quantization + amplifier noise (SNR 110 dB, 1/f below 10 Hz) + 16-bit DAC "
                  f"steps + floor vibration ({twin.floor_rms * 1e9:.1f} nm RMS open loop, single-axis.toml), all "
                  f"inside the loop; the true stage motion is {hold.metrics['true_noise_rms_m'] * 1e9:.2f} nm RMS. "
                  f"Without amplifier noise and jitter (DAC + encoder quantization only) {np.std(yq) * 1e9:.2f} nm. "
                  f"The measured noise is the 4 nm reading noise shaped by the sampled loop's sensitivity: "
                  f"sqrt(mean |S|^2) = {s_rms:.3f} (|S| peaks at {s_mag.max():.1f} near "
                  f"{fgrid[np.argmax(s_mag)]:.0f} Hz) -> {4 * s_rms:.2f} nm; the thesis' 'reduced to the sensor "
                  "noise' implies a smaller sensitivity peak than the printed P, C give."))
    ctx.set("ch3.hold.noise_pp_nm", pp * 1e9,
            reconciled={"value": _window_pp(y_bw, fs) * 1e9, "hypothesis": hyp},
            note=("mean peak-to-peak of 1 s windows read at 1 kHz (§3.2: measurements at 1 kHz bandwidth); "
                  f"at the full 10 kHz rate the 1 s peak-to-peak is {_window_pp(y, fs, rate=fs) * 1e9:.1f} nm "
                  "(Gaussian jitter: the peak-to-peak grows with the number of samples)."))
    # ---------------------------------------------------------------- tracking (Fig. 3.8)
    sine = ex.Sine(amplitude=4e-3, frequency=2.0, periods=4, measure_periods=1, fade_s=0.5)
    fb = sine.run(SingleAxisTwin(seed=SEED, fidelity="full"))
    ff = sine.run(SingleAxisTwin(seed=SEED, fidelity="full", feedforward=True))
    lin = sine.run(SingleAxisTwin(seed=SEED, fidelity="linear", noise=False))
    e_fb = fb.metrics["peak_error_m"] * 1e6
    e_ff = ff.metrics["peak_error_m"] * 1e6
    e_lin = lin.metrics["peak_error_m"] * 1e6
    # reconciled: the same twin with the loop gain scaled so that the crossover is the reported 240 Hz
    k = an.reconciling_gain(lambda g: an.loop_margins(g * single_axis_plant() * single_axis_controller())
                            .gain_crossover_hz, 240.0)
    rec_fb = rec_ff = None
    if k is not None:
        Ck = k * single_axis_controller()
        rec_fb = sine.run(SingleAxisTwin(seed=SEED, fidelity="full", controller=Ck)).metrics["peak_error_m"] * 1e6
        rec_ff = sine.run(SingleAxisTwin(seed=SEED, fidelity="full", feedforward=True,
                                         controller=Ck)).metrics["peak_error_m"] * 1e6
    hyp_k = (f"twin with C(s) scaled by k = {k:.3f}, the factor that puts the printed loop's crossover at the "
             "reported 240 Hz (the lead's loop hypothesis: an unstated gain between the identified P and the "
             "implemented C)") if k is not None else ""

    def _rec(v):
        return None if v is None else {"value": v, "hypothesis": hyp_k}
    common = ("full twin (identified physical plant, K_t(x) -9 %/-5.4 % at the stroke ends, reluctance force, "
              "amplifier THD -87 dB at 19 V pp, noise, 16-bit DAC, encoder), 4 mm 2 Hz sine, last of 4 periods")
    ctx.set("ch3.track.sim_fb_error_peak_um", e_fb,
            note=(f"{common}. The linear twin gives {e_lin:.1f} um, the same as 4 mm |S(j 4 pi)| of the printed loop "
                  "(ch3.track.fb_error_peak_um): the twin adds almost nothing at 2 Hz. The thesis' 46 um is the "
                  "measured error; the printed P and C predict a smaller 2 Hz phase error than the rig had "
                  "(see ch3.track.fb_error_peak_um for the reconciling loop-gain factor)."),
            reconciled=_rec(rec_fb))
    ctx.set("ch3.track.sim_fbff_error_peak_um", e_ff,
            note=(f"{common}, with F(s) of Eq. (3.4) (Tustin) on the reference. With the printed loop F over-corrects "
                  "the 2 Hz phase (the residual is the 2 Hz component itself, not harmonics); the thesis designed F "
                  "against the measured closed loop."),
            reconciled=_rec(rec_ff))
    ctx.set("ch3.track.ff_improvement_factor", e_fb / e_ff,
            note=f"ratio of the two twin peak errors ({e_fb:.1f} um / {e_ff:.2f} um); follows from the two deviations above.",
            reconciled=None if rec_fb is None else {"value": rec_fb / rec_ff, "hypothesis": hyp_k})
    # ---------------------------------------------------------------- figures
    fig = Figure(figsize=(7, 3.2), layout="constrained")
    a1, a2 = fig.subplots(1, 2)
    t = np.arange(y.size) / fs
    a1.plot(t[:10000], y[:10000] * 1e9, lw=0.4)
    a1.set_xlabel("time [s]")
    a1.set_ylabel("hold error (measured) [nm]")
    a2.hist(y * 1e9, bins=np.arange(-30, 31, 5) - 2.5, density=True)
    a2.set_xlabel("measured position [nm]")
    a2.set_ylabel("probability density [1/nm]")
    fig.suptitle(f"Twin position hold: {rms * 1e9:.1f} nm RMS, {pp * 1e9:.0f} nm pp (1 kHz)")
    ctx.figure("ch3", "twin_hold_noise", fig, "Fig. 3.6/3.7 analog: closed-loop position hold of the full twin "
               "(measured = encoder reading, 5 nm steps).")
    fig = Figure(figsize=(7, 5), layout="constrained")
    axs = fig.subplots(2, 1)
    w = fb.window
    tt = np.arange(w.stop - w.start) / fs
    axs[0].plot(tt, fb.record.error[w] * 1e6, label="feedback only")
    axs[0].plot(tt, ff.record.error[w] * 1e6, label="feedback + F(s)")
    axs[0].set_xlabel("time [s]")
    axs[0].set_ylabel("tracking error [um]")
    axs[0].legend()
    from scipy import signal

    for rec, lab in ((fb, "feedback only"), (ff, "feedback + F(s)")):
        f, p = signal.welch(rec.record.error[1 * 5000:], fs=fs, nperseg=10000)
        axs[1].semilogx(f[1:], 10 * np.log10(p[1:] / 1e-12), label=lab)
    axs[1].set_xlabel("frequency [Hz]")
    axs[1].set_ylabel("error PSD [dB re 1 um^2/Hz]")
    axs[1].set_xlim(1, 1000)
    axs[1].legend()
    ctx.figure("ch3", "twin_sine_tracking", fig, "Fig. 3.8 analog: 4 mm 2 Hz sine on the full twin, error with "
               "and without F(s), and its power spectrum (harmonics from K_t(x), reluctance force and driver).")
    # twin plant vs Eq. (3.1), aluminium and plastic bobbin
    fz = np.logspace(0, 3, 400)
    from nanopos.plant.linear import single_axis_plant

    Pr = np.asarray(single_axis_plant()(2j * np.pi * fz)).ravel()
    fig = Figure(figsize=(6.4, 5))
    am, ap = fig.subplots(2, 1, sharex=True)
    am.semilogx(fz, 20 * np.log10(np.abs(Pr) * 1e6), "k--", label="Eq. (3.1)")
    ap.semilogx(fz, np.degrees(np.unwrap(np.angle(Pr))), "k--")
    for eddy in (False, True):
        m = physical.single_axis_physical(eddy)
        h = np.asarray(m.position_tf()(2j * np.pi * fz)).ravel()
        am.semilogx(fz, 20 * np.log10(np.abs(h) * 1e6),
                    label="twin (identified)" if not eddy else "twin + aluminium shell")
        ap.semilogx(fz, np.degrees(np.unwrap(np.angle(h))))
    am.set_ylabel("|P| [dB re 1 um/V]")
    ap.set_ylabel("phase [deg]")
    ap.set_xlabel("frequency [Hz]")
    am.legend()
    ctx.figure("ch3", "twin_plant_vs_eq31", fig, "Fig. 3.1/2.20 analog: the twin's physical plant in its linear limit "
               "against Eq. (3.1), and with the explicit aluminium-bobbin shorted turn added (Fig. 2.20 analog).")


def _ch5(ctx) -> None:
    fs = 10_000.0
    xy = XYTwin(seed=SEED, fidelity="full")
    n = int(6 * fs)
    rec = xy.run_closed_loop(np.zeros((n, 2)))
    yc = rec.y[int(fs):, 1]
    yc = yc - yc.mean()
    xy_o = XYTwin(seed=SEED + 1, fidelity="full")
    yo = xy_o.run_open_loop(np.zeros((n, 2)))[int(fs):, 1]
    yo = yo - yo.mean()
    closed, opened = float(np.std(yc)), float(np.std(yo))
    # the same holds without the floor vibration (attribution)
    jc = XYTwin(seed=SEED, fidelity="full", floor_vibration_rms=0.0).run_closed_loop(np.zeros((n, 2))).y[int(fs):, 1]
    jo = XYTwin(seed=SEED + 1, fidelity="full", floor_vibration_rms=0.0).run_open_loop(np.zeros((n, 2)))[int(fs):, 1]
    jit_c, jit_o = float(np.std(jc - jc.mean())), float(np.std(jo - jo.mean()))
    true_c = float(np.std(rec.y_true[int(fs):, 1]))
    ctx.set("ch5.hold.noise_rms_nm", closed * 1e9,
            note=(f"XY twin, Y axis, 5 s hold, measured (encoder + capacitance probe) RMS; the true motion is "
                  f"{true_c * 1e9:.2f} nm RMS. Sources: the 4 nm encoder jitter shaped by the loop's sensitivity "
                  f"(alone {jit_c * 1e9:.2f} nm) and the floor vibration calibrated from the open/closed ratio "
                  f"({xy.floor_rms * 1e9:.0f} nm RMS, flat to the 17 Hz first mode, f^-4 above), of which the loop "
                  "leaves about a fifth: the assumed vibration spectrum reaches up to where |S| is no longer small. "
                  "The thesis' 4 nm closed loop with a 3.6x larger open loop needs a disturbance the loop rejects "
                  "almost entirely (below a few Hz) or a smaller sensor noise than Fig. 3.7's 4 nm."))
    ctx.set("ch5.hold.open_to_closed_ratio", opened / closed,
            note=(f"CALIBRATION: the XY twin's floor-vibration level ({xy.floor_rms * 1e9:.0f} nm RMS, xy.toml) was set "
                  f"so that this ratio is 3.6. Open-loop measured noise {opened * 1e9:.2f} nm RMS (zero command, same "
                  f"sensors) over closed-loop {closed * 1e9:.2f} nm. Without the floor vibration the ratio is "
                  f"{jit_o / jit_c:.2f}: the amplifier noise (white from SNR 110 dB, 1/f below 10 Hz) moves the "
                  "open-loop stage far less than the 4 nm sensor jitter."))
    # cross-axis coupling from a broadband open-loop identification of the twin
    idt = XYTwin(seed=SEED + 2, fidelity="full", on_limit="warn")
    rng = np.random.default_rng(SEED)
    m = int(20 * fs)
    u = np.zeros((m, 2))
    u[:, 0] = 0.05 * rng.standard_normal(m)
    recid = idt.run_open_loop(u, record=True)
    hxx = h1_estimate(u[:, 0], recid.y[:, 0], fs, nperseg=8192)
    hyx = h1_estimate(u[:, 0], recid.y[:, 1], fs, nperseg=8192)
    band = (hxx.f_hz >= 5) & (hxx.f_hz <= 100)
    ratio = np.abs(hxx.response[band]) / np.abs(hyx.response[band])
    e = physical.xy_plant().info["coupling"]
    ctx.set("ch5.plant.cross_axis_ratio", float(np.min(ratio)),
            note=(f"minimum |G_xx|/|G_yx| over 5-100 Hz, estimated (H1, Welch) from a 20 s open-loop white-noise "
                  f"run of the XY twin. The twin's coupling is an assumed 0.01 rad misalignment (ratio {1 / e:.0f}); "
                  "the thesis only bounds it (> 50x), so this checks the identification path, not the physics."))
    fig = Figure(figsize=(6.4, 3.6))
    ax = fig.subplots()
    bins = np.linspace(-25, 25, 41)
    ax.hist(yo * 1e9, bins=bins, density=True, histtype="step", label=f"open loop {opened * 1e9:.1f} nm RMS")
    ax.hist(yc * 1e9, bins=bins, density=True, histtype="step", label=f"closed loop {closed * 1e9:.1f} nm RMS")
    ax.set_xlabel("measured Y position [nm]")
    ax.set_ylabel("probability density [1/nm]")
    ax.legend()
    ctx.figure("ch5", "twin_xy_hold_pdf", fig, "Fig. 5.7 analog: amplitude distribution of the XY twin's open- "
               "and closed-loop positioning noise (Y axis).")
    fig = Figure(figsize=(6.4, 3.6))
    ax = fig.subplots()
    ax.loglog(hxx.f_hz, np.abs(hxx.response) * 1e6, label="|G_xx| (twin, H1)")
    ax.loglog(hyx.f_hz, np.abs(hyx.response) * 1e6, label="|G_yx| (twin, H1)")
    ax.set_xlim(1, 1000)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("magnitude [um/V]")
    ax.legend()
    ctx.figure("ch5", "twin_xy_cross_axis", fig, "Fig. 5.2 analog: direct and cross-axis FRFs identified from the XY twin.")


def _appb(ctx) -> None:
    fs = 10_000.0
    t = np.arange(int(20 * fs)) / fs
    out = {}
    specs = []
    for mode in ("voltage", "current"):
        amp = ServoAmplifier.from_params(mode)
        z = abs(complex(2.2, 2 * math.pi * 1.0 * 2.05e-3))
        amp_out = 9.5 if mode == "voltage" else 9.5 / z
        y = amp.output(amp_out / amp.gain * np.sin(2 * np.pi * t), fs, rng=SEED)
        v = y if mode == "voltage" else y * 2.2  # voltage across the 2.2 ohm test coil (resistive part)
        out[mode] = (snr_db(v, fs, 1.0), thd_db(v, fs, 1.0, 50.0))
        specs.append((mode, v))
    note = ("measured with nanopos.electronics.snr_db/thd_db (Appendix B definitions, THD up to 50 Hz) from a 20 s "
            "record of the amplifier model at the Appendix B test signal (1 Hz, 19 V pp across 2.2 ohm). The model's "
            "noise and distortion are *set* from these specifications, so this is a consistency check of the model "
            "and the measurement functions, not an independent prediction.")
    ctx.set("appb.driver.snr_db", out["voltage"][0], note=note + f" Current mode gives {out['current'][0]:.2f} dB.")
    ctx.set("appb.driver.thd_voltage_mode_db", out["voltage"][1], note=note)
    ctx.set("appb.driver.thd_current_mode_db", out["current"][1], note=note)
    from scipy import signal

    fig = Figure(figsize=(6.4, 3.6))
    ax = fig.subplots()
    for mode, v in specs:
        f, p = signal.welch(v, fs=fs, nperseg=int(10 * fs), window="blackmanharris")
        ax.semilogx(f[1:], 10 * np.log10(p[1:]), lw=0.6, label=f"{mode} mode")
    ax.set_xlim(0.5, 5000)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("PSD [dB re 1 V^2/Hz]")
    ax.legend()
    ctx.figure("appb", "twin_amplifier_psd", fig, "Fig. B.3 analog: power spectrum of the modelled servo-amplifier "
               "output voltage at the Appendix B test signal.")


def _wants(ctx, chapter: str) -> bool:
    wants = getattr(ctx, "wants", None)
    return True if wants is None else bool(wants(chapter))


def _ch2(ctx) -> None:
    ed = physical.eddy_effect(240.0)
    al, pl = ed["aluminium"], ed["plastic"]
    ctx.set("ch2.eddy.extra_phase_lag_at_240hz_deg", ed["extra_lag_deg"],
            note=("shorted-turn model of the 1 mm aluminium bobbin added to the identified single-axis plant "
                  "(nanopos.plant.physical.eddy_effect): phase at 240 Hz with the plastic bobbin "
                  f"{-pl['phase_deg']:.1f}° lag, with aluminium {-al['phase_deg']:.1f}°. The estimated shell "
                  "(R_b, coupling from the stated geometry) gives a quarter of the thesis' ≈ 20°; see "
                  "docs/thesis-notes.md (The digital twin section, eddy currents)."))
    ctx.set("ch2.eddy.first_mode_damping_increase", al["zeta_first"] - pl["zeta_first"],
            note=f"first-mode damping ratio {pl['zeta_first']:.3f} (plastic) -> {al['zeta_first']:.3f} (aluminium)")


def produce(ctx) -> None:
    for chapter, fn in (("ch2", _ch2), ("ch3", _ch3), ("ch5", _ch5), ("appb", _appb)):
        if _wants(ctx, chapter):
            fn(ctx)
