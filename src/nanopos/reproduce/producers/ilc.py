"""Chapters III and V: iterative learning control (convergence analysis and experiments on the twin)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

CHAPTERS = ("ch3", "ch5")
ORDER = 60

RUN_SA = 80           # run longer than the thesis' 40 iterations to know the converged level
CIRCLES_FB = [(2e-3, 1.0), (3e-3, 1.0), (2e-3, 2.0), (5e-3, 1.0), (5e-3, 0.1), (5e-3, 0.01)]
CIRCLES_ILC = [(2e-3, 1.0), (3e-3, 1.0), (2e-3, 2.0)]


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def _fmt_f(f: float) -> str:
    return f"{f:g}"


def _settle(rms: np.ndarray, factor: float = 1.5, tail: int = 20) -> tuple[int | None, float]:
    """(first iteration with RMS <= factor x converged level, converged level = median of the last ``tail``)."""
    from nanopos.control.ilc.analysis import iterations_to_reach

    level = float(np.median(rms[-tail:]))
    return iterations_to_reach(rms, factor * level), level


def _psd(x: np.ndarray, fs: float):
    from scipy.signal import welch

    f, p = welch(x, fs=fs, nperseg=min(len(x), 4096))
    return f, p


def y_axis_figure(rms_error, first_error, last_error, fs: float, n_iter: int) -> Figure:
    """Fig. 5.12 analogue: RMS per iteration [nm], Y error before/after [nm] and its PSD [nm^2/Hz].

    A thin wrapper of :func:`nanopos.plot.ilc_run` (the one implementation of this figure).

    Parameters
    ----------
    rms_error : array_like
        RMS tracking error per iteration [m].
    first_error, last_error : array_like
        Y error over one period, feedback only and after ``n_iter`` iterations [m].
    fs : float
        Sample rate [Hz].
    n_iter : int
        Iterations run [-].

    Returns
    -------
    matplotlib.figure.Figure
        Three panels side by side (see :func:`nanopos.plot.ilc_run`).
    """
    from types import SimpleNamespace

    from nanopos import plot as nplot

    run = SimpleNamespace(rms_error=np.asarray(rms_error), first_error=np.asarray(first_error),
                          last_error=np.asarray(last_error))
    fig = nplot.ilc_run(run, fs, iterations=n_iter)
    a1, a2, a3 = fig.axes
    a1.set_ylabel("RMS error (X and Y) [nm]")
    a2.set_ylabel("Y tracking error [nm]")
    a3.set_ylabel("Y error PSD [nm²/Hz]")
    return fig


def produce(ctx) -> None:
    from nanopos.control.ilc import analysis as A
    from nanopos.control.ilc import experiments as X
    from nanopos.control.ilc import filters as F
    from nanopos.control.ilc import rig as R
    from nanopos.control.ilc import waveforms as W
    from nanopos.sim import ilc_experiments as SX

    fs = X.FS
    from nanopos import params
    from nanopos.errors import NanoposError

    dp = X.design_parameters()
    pp = params.bundled("ilc")
    ITER_SA, ITER_XY = int(pp.value("sa_iterations")), int(pp.value("xy_iterations"))
    backend = "twin"          # the experiments run on the digital twin; exL is the linear-rig comparison
    kfc = X.reconciling_loop_gain_factor("crossover", 240.0)
    hyp = (f"single-axis loop gain scaled by k = {kfc:.3f} (the factor that puts the crossover of Eqs. (3.1)-(3.2) "
           f"at the thesis' 240 Hz, as the loop-analysis claims do)")

    # ------------------------------------------------------------------ ch3 analysis
    T1, _, _ = R.single_axis_loop(fs)
    Tk, _, _ = R.single_axis_loop(fs, kfc)
    sa = dp["single_axis"]
    L6 = F.phase_lead(sa["gain"], sa["lead_samples"], fs)
    L0 = F.phase_lead(sa["gain"], 0, fs)
    QA = F.butterworth_q(sa["q_order"], sa["q_cutoff_hz"], fs)   # Appendix A (printed coefficients = butter(7, 400 Hz))
    QT = F.butterworth_q(dp["text_q"]["q_order"], dp["text_q"]["q_cutoff_hz"], fs)      # the text: 5th order, 500 Hz
    c1A, c1T = A.convergence_criterion(T1, L6, QA), A.convergence_criterion(T1, L6, QT)
    ckA, ckT = A.convergence_criterion(Tk, L6, QA), A.convergence_criterion(Tk, L6, QT)
    qa_printed = F.appendix_a_q_printed(fs)
    order, fc_match, err = F.matching_butterworth(F.APPENDIX_A_Q_NUM, F.APPENDIX_A_Q_DEN, fs)
    ctx.set("ch3.ilc.convergence_max", c1A.max_value,
            note=(f"max|Q(1-LT)| with L = 0.5 z^6, Q = zero-phase Butterworth {order}th order {fc_match:.0f} Hz "
                  f"(Appendix A's printed Qnum/Qden match butter({order}, {fc_match:.0f} Hz) to {err:.1e}; printed "
                  f"as rounded they are unstable, pole radius {F.max_pole_radius(qa_printed):.2f}), T(z) of the "
                  f"printed P (ZOH) and C (Tustin) at 10 kHz: {c1A.max_value:.3f} at {c1A.f_at_max_hz:.0f} Hz (> 1: "
                  f"the thesis settings do not converge monotonically on the printed loop, whose discrete phase "
                  f"margin is only ~15 deg). The text's Q (5th, 500 Hz): {c1T.max_value:.3f}. With {hyp}: "
                  f"{ckA.max_value:.3f} (Appendix A Q) and {ckT.max_value:.3f} (text Q, > 1 at "
                  f"{ckT.f_at_max_hz:.0f} Hz)"),
            reconciled={"value": ckA.max_value, "hypothesis": hyp})
    g1 = A.convergence_criterion(T1, L0, None)
    gk = A.convergence_criterion(Tk, L0, None)
    ctx.set("ch3.ilc.gamma0_exit_hz", g1.exit_hz,
            note=(f"lowest frequency where |1 - 0.5 T| > 1 (γ = 0, Q = 1) on the printed sampled loop: "
                  f"{g1.exit_hz:.1f} Hz; with {hyp}: {gk.exit_hz:.1f} Hz"),
            reconciled={"value": gk.exit_hz, "hypothesis": hyp})
    loop_k = R.sampled_loop_gain("single-axis", 0, kfc, fs)
    rob = A.gain_robustness(loop_k, L6, QA)
    try:       # the printed loop: 0 % when its nominal design already fails Eq. (3.10) (checked, not assumed)
        rob1_pct = A.gain_robustness(R.sampled_loop_gain("single-axis", 0, 1.0, fs), L6, QA).symmetric_pct
    except NanoposError:
        rob1_pct = 0.0
    ctx.set("ch3.ilc.gain_robustness_pct", rob1_pct,
            note=(f"on the printed loop the nominal design already violates Eq. (3.10) (max {c1A.max_value:.2f}), so no "
                  f"gain variation keeps the criterion ({rob1_pct:.0f} %: gain_robustness refuses the nominal k = 1). With {hyp}: plant gain factors "
                  f"{rob.lower_factor:.2f}..{rob.upper_factor:.2f} keep the loop stable and max|Q(1-LT)| < 1, i.e. "
                  f"±{rob.symmetric_pct:.0f} % symmetric (gain may drop by {100 * (1 - rob.lower_factor):.0f} % and "
                  f"rise by {100 * (rob.upper_factor - 1):.0f} %); the thesis' 45 % is 'overall system stable', "
                  f"not necessarily monotone convergence"),
            reconciled={"value": rob.symmetric_pct, "hypothesis": hyp + "; L = 0.5 z^6, Q Appendix A; symmetric ±%"})

    # Nyquist, Fig. 3.11
    fig = Figure(figsize=(10, 4.6))
    for ax, (T, title) in zip(fig.subplots(1, 2), ((T1, "printed loop (k = 1)"), (Tk, f"loop gain k = {kfc:.3f}"))):
        th = np.linspace(0, 2 * np.pi, 400)
        ax.plot(np.cos(th), np.sin(th), "k:", lw=1, label="unit circle")
        for L, Q, lab in ((L0, None, "λ=0.5, γ=0, Q=1"), (L6, QA, "λ=0.5, γ=6, Q 7th 400 Hz (App. A)"),
                          (L6, QT, "λ=0.5, γ=6, Q 5th 500 Hz (text)")):
            c = A.convergence_criterion(T, L, Q, n=8000)
            ax.plot(c.values.real, c.values.imag, lw=1.2, label=f"{lab}: max {c.max_value:.2f}")
        ax.set_aspect("equal")
        ax.set_xlim(-2.5, 2.5)
        ax.set_ylim(-2.5, 2.5)
        ax.set_xlabel("Re Q(1-LT) [-]")
        ax.set_ylabel("Im Q(1-LT) [-]")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7, loc="lower left")
    ctx.figure("ch3", "ilc_nyquist_fig3_11", fig,
               "Fig. 3.11 analogue: Nyquist plot of Q(1-LT) on the sampled single-axis loop (10 kHz, P ZOH, C Tustin), "
               "printed loop and loop gain reconciled to the 240 Hz crossover.")

    # ------------------------------------------------------------------ ch3 experiments
    r = X.sine_reference(pp.value("sa_sine_amplitude"), pp.value("sa_sine_frequency"), fs)
    law = X.single_axis_law("classical", **sa)
    ex1 = X.run_experiment(SX.make_rig("single-axis", backend, 0, 1.0), law, r, RUN_SA)
    exk = X.run_experiment(SX.make_rig("single-axis", backend, 0, kfc), law, r, RUN_SA)
    ex3 = X.run_experiment(SX.make_rig("single-axis", backend, 0, kfc), X.single_axis_law("three-buffer"), r, RUN_SA)
    exT = X.run_experiment(SX.make_rig("single-axis", backend, 0, kfc), X.single_axis_law("classical", **dp["text_q"]), r, RUN_SA)
    exL = X.run_experiment(SX.make_rig("single-axis", "linear", 0, kfc), law, r, RUN_SA)
    where = "the digital twin (SingleAxisTwin, full fidelity, F(s) on, seed 0)"
    j1min = int(np.argmin(ex1.rms_error[: ITER_SA + 1]))
    e40_1, e40_k = ex1.rms_error[ITER_SA], exk.rms_error[ITER_SA]
    sk, level_k = _settle(exk.rms_error)
    s3, level_3 = _settle(ex3.rms_error)
    from nanopos.control.analysis import sine_tracking_error_amplitude
    from nanopos.plant.linear import single_axis_controller, single_axis_feedforward, single_axis_plant

    Tc1 = (single_axis_plant() * single_axis_controller()).feedback(1)
    lin1 = sine_tracking_error_amplitude(Tc1, 2.0, 4e-3, single_axis_feedforward()) / np.sqrt(2)
    Tck = (kfc * single_axis_plant() * single_axis_controller()).feedback(1)
    link = sine_tracking_error_amplitude(Tck, 2.0, 4e-3, single_axis_feedforward()) / np.sqrt(2)
    ctx.set("ch3.ilc.sine_initial_rms_nm", ex1.rms_error[0] * 1e9,
            note=(f"iteration 0 (feedback + F, u = 0, after one warm-up period) on {where}: "
                  f"{ex1.rms_error[0] * 1e9:.0f} nm; the linear loop alone predicts {lin1 * 1e9:.0f} nm RMS at 2 Hz "
                  f"(|1-TF|·A/√2), the rest is the twin's nonlinearity and noise. With {hyp}: "
                  f"{exk.rms_error[0] * 1e9:.0f} nm (linear part {link * 1e9:.0f} nm: F(s) was tuned for the printed "
                  f"loop)"),
            reconciled={"value": exk.rms_error[0] * 1e9, "hypothesis": hyp})
    # baseline: model-based K_t(x) feedforward (§3.6)
    rig = SX.make_rig("single-axis", "twin", 0, kfc)
    du = X.kt_feedforward(r, SX.twin_kt_ratio(rig), single_axis_plant(), kfc * single_axis_controller(), fs)
    frozen = X.single_axis_law("classical", gain=1e-12, lead_samples=0)
    eb = X.run_experiment(rig, frozen, r, 2, u0=du)
    h_fb = _harmonic_rms(exk.first_error, fs, 2.0)
    h_ff = _harmonic_rms(eb.first_error, fs, 2.0)
    h_ilc = _harmonic_rms(exk.last_error, fs, 2.0)
    exff = X.run_experiment(SX.make_rig("single-axis", "twin", 0, kfc), law, r, ITER_SA + 1, u0=du)
    base_note = (f"K_t(x) feedforward (exact twin K_t model) with k = {kfc:.3f}: RMS {eb.rms_error[0] * 1e9:.0f} nm vs "
                 f"{exk.rms_error[0] * 1e9:.0f} nm feedback + F; RMS of harmonics >= 2: {h_ff * 1e9:.0f} nm vs "
                 f"{h_fb * 1e9:.0f} nm; ILC after {RUN_SA - 1} iterations: {h_ilc * 1e9:.1f} nm. ILC started from "
                 f"the feedforward: {exff.rms_error[ITER_SA] * 1e9:.1f} nm at {ITER_SA}")
    ctx.extra["ilc_kt_feedforward"] = base_note
    fig = Figure(figsize=(7.5, 4.2))
    ax = fig.subplots()
    for e, lab in ((exk.first_error, "feedback + F"), (eb.first_error, "+ K_t(x) model feedforward"),
                   (exk.last_error, f"ILC, iteration {RUN_SA - 1}")):
        f_, p_ = _psd(np.tile(e, 4), fs)
        ax.loglog(f_[1:], p_[1:] * 1e18, lw=0.8, label=lab)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("error PSD [nm²/Hz]")
    ax.legend(fontsize=7)
    ctx.figure("ch3", "ilc_kt_feedforward_baseline", fig,
               f"§3.6 baseline: error spectra of the 4 mm 2 Hz sine with feedback + F, with a feedforward "
               f"inverting the twin's exact K_t(x), and with ILC (k = {kfc:.3f}, twin).")

    ctx.set("ch3.ilc.sine_final_rms_nm", e40_1 * 1e9,
            note=(f"RMS error at iteration {ITER_SA} with λ = 0.5, γ = 6, Q Appendix A (7th, 400 Hz), Eq. (3.9), on "
                  f"{where}: {e40_1 * 1e9:.0f} nm - the learning diverges on the printed loop (criterion "
                  f"{c1A.max_value:.2f}); lowest {ex1.rms_error[j1min] * 1e9:.0f} nm at iteration {j1min}. With {hyp}: "
                  f"{e40_k * 1e9:.1f} nm at iteration {ITER_SA}, {level_k * 1e9:.1f} nm converged (median of "
                  f"iterations {RUN_SA - 20}-{RUN_SA - 1}); the three-buffer law Eq. (3.13) gives "
                  f"{ex3.rms_error[ITER_SA] * 1e9:.1f} nm at {ITER_SA}; the text's Q (5th, 500 Hz) "
                  f"{exT.rms_error[ITER_SA] * 1e9:.1f} nm at {ITER_SA} and {exT.rms_error[-1] * 1e9:.1f} nm at "
                  f"{RUN_SA - 1} (criterion {ckT.max_value:.2f} > 1: slow growth at ~{ckT.f_at_max_hz:.0f} Hz); "
                  f"the linear rig (no nonlinearity) {exL.rms_error[ITER_SA] * 1e9:.1f} nm"
                  f". Baseline (§3.6): {base_note}"),
            reconciled={"value": e40_k * 1e9, "hypothesis": hyp})
    # other laws on the same experiment (k = kfc): averaging (§3.6), shaped gain (§3.6), norm-optimal
    from nanopos.control.ilc import update as U

    QAk = F.butterworth_q(sa["q_order"], sa["q_cutoff_hz"], fs)
    others = {
        "input averaging (M = 4)": U.AveragingIlc(U.ClassicalIlc(L6, QAk), 4),
        "shaped gain 1 -> 0.5 at 50 Hz, z^6": U.ClassicalIlc(F.shaped_gain(1.0, 0.5, 50.0, sa["lead_samples"], fs), QAk),
        "norm-optimal (model T, rate weight 1)": U.NormOptimalIlc(Tk, fs, 0.0, 1.0),
    }
    runs = {"Eq. (3.9), λ = 0.5, γ = 6": exk, "Eq. (3.13) three-buffer": ex3}
    for name, lw in others.items():
        runs[name] = X.run_experiment(SX.make_rig("single-axis", backend, 0, kfc), lw, r, RUN_SA)
    cmp_txt = "; ".join(f"{n}: 20 nm at iteration {A.iterations_to_reach(e.rms_error, 20e-9)}, converged "
                        f"{np.median(e.rms_error[-20:]) * 1e9:.1f} nm" for n, e in runs.items())
    fig = Figure(figsize=(7.5, 4.4))
    ax = fig.subplots()
    for n, e in runs.items():
        ax.semilogy(np.arange(RUN_SA), e.rms_error * 1e9, lw=1.1, label=n)
    ax.set_xlabel("iteration [-]")
    ax.set_ylabel("RMS tracking error [nm]")
    ax.legend(fontsize=7)
    ctx.figure("ch3", "ilc_law_comparison", fig,
               f"Update laws on the same 4 mm 2 Hz experiment ({backend}, k = {kfc:.3f}): classical, three-buffer, "
               f"input averaging, frequency-shaped gain and norm-optimal ILC.")
    ctx.set("ch3.ilc.sine_iterations_to_final", j1min,
            note=(f"printed loop: no convergence; the RMS is lowest at iteration {j1min} and grows after (value given "
                  f"is that iteration). With {hyp}: first iteration within 1.5x of the converged "
                  f"{level_k * 1e9:.1f} nm is {sk}; Eq. (3.13) literally (three interleaved sequences, "
                  f"Appendix A buffering): {s3} iterations to within 1.5x of {level_3 * 1e9:.1f} nm. Laws compared "
                  f"(k = {kfc:.3f}): {cmp_txt}"),
            reconciled=None if sk is None else {"value": float(sk), "hypothesis": hyp})
    dr1 = ex1.command_rms / e40_1
    drk = exk.command_rms / e40_k
    ctx.set("ch3.ilc.sine_dynamic_range", dr1,
            note=(f"RMS command {ex1.command_rms * 1e3:.3f} mm / RMS error at iteration {ITER_SA}; printed loop "
                  f"(diverging ILC): {dr1:.3g}; with {hyp}: {drk:.3g} (converged level: "
                  f"{ex1.command_rms / level_k:.3g})"),
            reconciled={"value": drk, "hypothesis": hyp})

    # triangle (§3.5.2)
    tri = W.band_limited_triangle(pp.value("sa_sine_frequency"), pp.value("triangle_linear_range"), speed=None,
                                  amplitude=pp.value("triangle_amplitude"), fs=fs,
                                  keep_harmonics=int(pp.value("triangle_kept_harmonics")))
    tri32 = W.band_limited_triangle(2.0, 2e-3, speed=32e-3, amplitude=None, fs=fs)
    tri32A = W.band_limited_triangle(2.0, 2e-3, speed=32e-3, amplitude=4e-3, fs=fs)
    v = W.linear_region_speed(tri.x, fs, 2e-3)
    ctx.set("ch3.triangle.linear_speed_mm_per_s", v * 1e3,
            note=(f"designed waveform (peak 4 mm, 2 Hz, exactly linear for |x| <= 2 mm, power beyond the 3rd "
                  f"harmonic minimised over the slope and the free samples): {v * 1e3:.2f} mm/s with "
                  f"{tri.high_harmonic_fraction:.1e} of its power beyond the 3rd harmonic. Forcing 32 mm/s: "
                  f"{tri32.high_harmonic_fraction:.1e} with a peak of only {tri32.peak * 1e3:.2f} mm, or "
                  f"{tri32A.high_harmonic_fraction:.1e} (~{tri32A.high_harmonic_fraction / tri.high_harmonic_fraction:.0f}x "
                  f"more) if the peak is held at 4 mm. 32 mm/s = 4·A·f is the slope of the ideal (sharp) 4 mm, 2 Hz "
                  f"triangle"))
    et1 = X.run_experiment(SX.make_rig("single-axis", backend, 0, 1.0), law, tri.x, ITER_SA + 1)
    etk = X.run_experiment(SX.make_rig("single-axis", backend, 0, kfc), law, tri.x, ITER_SA + 1)
    ctx.set("ch3.ilc.triangle_final_rms_nm", et1.rms_error[ITER_SA] * 1e9,
            note=(f"designed band-limited triangle (peak 4 mm, {v * 1e3:.1f} mm/s), same ILC, iteration {ITER_SA}, "
                  f"{where}: printed loop {et1.rms_error[ITER_SA] * 1e9:.0f} nm (diverging; from "
                  f"{et1.rms_error[0] * 1e9:.0f} nm); with {hyp}: {etk.rms_error[0] * 1e9:.0f} -> "
                  f"{etk.rms_error[ITER_SA] * 1e9:.1f} nm"),
            reconciled={"value": etk.rms_error[ITER_SA] * 1e9, "hypothesis": hyp})

    # convergence figure, Fig. 3.13A
    fig = Figure(figsize=(7.5, 4.4))
    ax = fig.subplots()
    it = np.arange(RUN_SA)
    for ex, lab in ((ex1, "printed loop, Eq. (3.9), Q App. A"), (exk, f"k={kfc:.3f}, Eq. (3.9), Q App. A"),
                    (ex3, f"k={kfc:.3f}, Eq. (3.13) three-buffer"), (exT, f"k={kfc:.3f}, Eq. (3.9), Q text 5th 500 Hz"),
                    (exL, f"linear rig k={kfc:.3f}, Eq. (3.9)")):
        ax.semilogy(it, ex.rms_error * 1e9, lw=1.2, label=lab)
    ax.axhline(10, color="k", ls=":", lw=1, label="thesis: 10 nm")
    ax.set_xlabel("iteration [-]")
    ax.set_ylabel("RMS tracking error [nm]")
    ax.legend(fontsize=7)
    ax.set_title(f"4 mm, 2 Hz sine on {backend}", fontsize=9)
    ctx.figure("ch3", "ilc_convergence_fig3_13a", fig,
               "Fig. 3.13(A) analogue: RMS error vs iteration, λ=0.5, γ=6; printed loop (diverges) and loop gain "
               "reconciled to the 240 Hz crossover; classical Eq. (3.9) vs the three-buffer Eq. (3.13).")
    # error traces and spectra, Fig. 3.13 B/D and Fig. 3.14
    for ex, name, cap in ((exk, "ilc_sine_error_fig3_13", "Fig. 3.13(B, D) analogue: 4 mm, 2 Hz sine"),
                          (etk, "ilc_triangle_fig3_14", "Fig. 3.14 analogue: band-limited triangle")):
        fig = Figure(figsize=(10, 4.2))
        a1, a2 = fig.subplots(1, 2)
        t = np.arange(ex.reference.size) / fs
        a1.plot(t, ex.first_error * 1e9, lw=0.8, label="iteration 0 (feedback + F)")
        a1.plot(t, ex.last_error * 1e9, lw=0.8, label=f"iteration {len(ex.rms_error) - 1}")
        a1b = a1.twinx()
        a1b.plot(t, ex.reference * 1e3, "k:", lw=0.8)
        a1b.set_ylabel("command [mm]")
        a1.set_xlabel("time [s]")
        a1.set_ylabel("tracking error [nm]")
        a1.set_yscale("symlog", linthresh=50)
        a1.legend(fontsize=7)
        for e, lab in ((ex.first_error, "iteration 0"), (ex.last_error, "last iteration")):
            f, p = _psd(np.tile(e, 4), fs)
            a2.loglog(f[1:], p[1:] * 1e18, lw=0.8, label=lab)
        a2.set_xlabel("frequency [Hz]")
        a2.set_ylabel("error PSD [nm²/Hz]")
        a2.legend(fontsize=7)
        ctx.figure("ch3", name, fig, f"{cap}: tracking error before ILC and after learning, and its power spectrum "
                                     f"(k = {kfc:.3f}, {backend}).")

    # Fig. 1.4-style: range vs motion quality
    _fig_range_quality(ctx, ex1.command_rms, level_k, etk.rms_error[ITER_SA])

    # ------------------------------------------------------------------ ch5
    Ty, _ = R.xy_axis_loop(fs)
    xy = dp["xy"]
    Lz = F.zpetc(Ty, xy["gain"])
    Q200 = F.butterworth_q(xy["q_order"], xy["q_cutoff_hz"], fs)
    c5 = A.convergence_criterion(Ty, Lz, Q200)
    c5inf = A.convergence_criterion(Ty, Lz, None)
    ctx.set("ch5.ilc.convergence_max", c5.max_value,
            note=(f"L = 0.5·ZPETC of the sampled T_yy (G_yy ZOH, C_yy Tustin, 10 kHz; built factor by factor - the "
                  f"expanded 14th-order TF is numerically unstable); as a ratio in z: {Lz.zeros.size} zeros over "
                  f"{Lz.poles.size + Lz.zeros.size - Lz.poles.size - Lz.lead} poles (incl. z^{Lz.zeros.size - Lz.poles.size - Lz.lead}), "
                  f"{Lz.lead} excess zeros (Eq. (5.6): 10 zeros over 7 poles incl. z², 3 excess); NMP zero at "
                  f"{np.max(np.abs(F.discrete_zpk(Ty)[0])):.3f} and the sampling zero at -1 not cancelled. "
                  f"max|Q(1-LT)| = {c5.max_value:.3f} (at {c5.f_at_max_hz:.1f} Hz, i.e. 1-λ); Q = 1: "
                  f"{c5inf.max_value:.2f} at {c5inf.f_at_max_hz:.0f} Hz"))
    fig = Figure(figsize=(5.2, 5))
    ax = fig.subplots()
    th = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(th), np.sin(th), "k:", lw=1)
    for c, lab in ((c5inf, "ω_n = ∞"), (c5, "ω_n = 200 Hz")):
        ax.plot(c.values.real, c.values.imag, lw=1.2, label=f"{lab}: max {c.max_value:.2f}")
    ax.set_aspect("equal")
    ax.set_xlim(-1.6, 1.6)
    ax.set_ylim(-1.6, 1.6)
    ax.set_xlabel("Re [-]")
    ax.set_ylabel("Im [-]")
    ax.legend(fontsize=8)
    ctx.figure("ch5", "ilc_nyquist_fig5_11", fig,
               "Fig. 5.11 analogue: Nyquist plot of Q(1 - λ L_ZPETC T_yy), λ = 0.5, Q = 1 and Q 7th-order 200 Hz.")

    ry = X.xy_sine_reference(pp.value("xy_sine_amplitude"), pp.value("xy_sine_frequency"), fs)
    exy = X.run_experiment(SX.make_rig("xy", backend, 0, 1.0), X.xy_law(), ry, ITER_XY + 1)
    ey0, eyN = _rms(exy.first_error[:, 1]), _rms(exy.last_error[:, 1])
    # per-iteration Y RMS is not kept separately: recompute from the kept history
    sy, levy = _settle(exy.rms_error, 1.5, 20)
    where5 = "the XY twin (XYTwin, full fidelity, seed 0)"
    ctx.set("ch5.ilc.y_sine_initial_rms_nm", ey0 * 1e9,
            note=f"Y axis, 1 mm 1 Hz sine, feedback only (iteration 0 after one warm-up period) on {where5}")
    ctx.set("ch5.ilc.y_sine_final_rms_nm", eyN * 1e9,
            note=(f"Y axis after {ITER_XY} iterations of per-axis ZPETC ILC (λ = 0.5, Q 7th 200 Hz, X axis learning "
                  f"its own error too) on {where5}; reduction x{ey0 / eyN:.0f}"))
    ctx.set("ch5.ilc.y_sine_iterations_to_final", sy,
            note=f"first iteration whose RMS (both axes) is within 1.5x of the converged {levy * 1e9:.1f} nm")
    fig = y_axis_figure(exy.rms_error, exy.first_error[:, 1], exy.last_error[:, 1], fs, ITER_XY)
    ctx.figure("ch5", "ilc_y_axis_fig5_12", fig,
               f"Fig. 5.12 analogue: Y axis, 1 mm 1 Hz sine, ZPETC ILC on {backend}: convergence, error, spectrum.")

    # circles
    fb = {}
    for d, f in CIRCLES_FB:
        rms, ref, y, _ = X.circle_rms_radial_error(SX.make_rig("xy", backend, 0, 1.0), d, f)
        fb[(d, f)] = (rms, ref, y)
        ctx.set(f"ch5.circle.fb_rms_nm.d{d * 1e3:g}mm_f{_fmt_f(f)}hz", rms * 1e9,
                note=f"RMS of |p| - R over one period (after 2 s, or one period if shorter, of warm-up), feedback only, on {where5}")
    ilc = {}
    for d, f in CIRCLES_ILC:
        ref = W.circle(d, f, fs)
        rms, ref, y, hist = X.circle_rms_radial_error(SX.make_rig("xy", backend, 0, 1.0), d, f, X.xy_law(), ITER_XY + 1)
        rms_cc, _, y_cc, _ = X.circle_rms_radial_error(SX.make_rig("xy", backend, 0, 1.0), d, f,
                                                       X.xy_law(contour_gain=1.0, reference=ref), ITER_XY + 1)
        ilc[(d, f)] = (rms, ref, y, rms_cc)
        ctx.set(f"ch5.circle.ilc_rms_nm.d{d * 1e3:g}mm_f{_fmt_f(f)}hz", rms * 1e9,
                note=(f"per-axis ZPETC ILC (λ = 0.5, Q 7th 200 Hz), RMS radial error at iteration {ITER_XY} on "
                      f"{where5}; feedback only {fb[(d, f)][0] * 1e9:.0f} nm; cross-coupled ILC (contour gain 1) "
                      f"{rms_cc * 1e9:.1f} nm"))
    fig = Figure(figsize=(12, 8.0))
    axes = fig.subplots(2, 3)
    for col, (d, f) in enumerate(CIRCLES_ILC):
        rms_fb, ref, yfb = fb[(d, f)]
        rms_i, _, yil, _ = ilc[(d, f)]
        R0 = d / 2
        th = np.arctan2(ref[:, 1], ref[:, 0])
        for row, (y_, rms_, what) in enumerate(((yfb, rms_fb, "feedback only"), (yil, rms_i, f"+ ILC, iteration {ITER_XY}"))):
            ax = axes[row, col]
            rad = U_radial(y_, R0)
            mag = 0.25 * R0 / max(np.max(np.abs(rad)), 1e-15)
            ax.plot((R0 + mag * rad) * np.cos(th) * 1e3, (R0 + mag * rad) * np.sin(th) * 1e3, lw=0.7,
                    color="C0" if row == 0 else "C1", label="measured path")
            ax.plot(R0 * np.cos(th) * 1e3, R0 * np.sin(th) * 1e3, "k--", lw=0.8, label="command")
            ax.set_aspect("equal")
            ax.set_xlabel("X [mm]")
            ax.set_ylabel("Y [mm]")
            ax.set_title(f"{d * 1e3:g} mm, {f:g} Hz, {what}\nradial error x{mag:.3g}: {rms_ * 1e9:.1f} nm RMS",
                         fontsize=9)
            ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    ctx.figure("ch5", "ilc_circles_fig5_13", fig,
               "Fig. 5.13 analogue: circles with the radial (contour) error magnified (factor in each title), "
               f"feedback only and after {ITER_XY} ILC iterations, {backend}.")


def U_radial(y: np.ndarray, R0: float) -> np.ndarray:
    """Radial error of an XY record: distance from the origin minus ``R0``.

    Parameters
    ----------
    y : ndarray, shape (N, 2)
        Positions (x, y) in m.
    R0 : float
        Nominal radius in m.

    Returns
    -------
    ndarray, shape (N,)
        |y| - R0 in m.
    """
    return np.linalg.norm(y, axis=1) - R0


def _harmonic_rms(e: np.ndarray, fs: float, f0: float, first: int = 2) -> float:
    """RMS [m] of the components of one period ``e`` at harmonics >= ``first`` of f0."""
    E = np.fft.rfft(e) / e.size
    n_per = int(round(e.size * f0 / fs))
    idx = np.arange(first * n_per, E.size, n_per)
    return float(np.sqrt(2 * np.sum(np.abs(E[idx]) ** 2)))


#: Table 1.1 (range per axis [um], resolution, precision, accuracy [nm]; None = NA)
TABLE_1_1 = [
    ("PI P-542.2", 200, 0.7, 5, 60), ("Queensgate NPS-XY-100A", 100, 0.5, 5, 10),
    ("Mad City Labs NanoBio200", 200, 0.4, None, None), ("Piezosystem Jena PXY200", 200, 4, 45, 180),
    ("nPoint NPXY400A", 400, 1.5, 120, 200), ("PI P-629.2", 1800, 3.5, 28, 540),
    ("Discovery Tech. NTS10", 10000, 50, 500, 3000), ("Aerotech ANT95-25-XY-PLUS", 25000, 1, 150, 500),
]


def _fig_range_quality(ctx, cmd_rms: float, sine_level: float, tri_rms: float) -> None:
    fig = Figure(figsize=(7.5, 5))
    ax = fig.subplots()
    for name, rng, res, prec, acc in TABLE_1_1:
        q = prec if prec is not None else res
        ax.loglog(rng * 1e-3, q, "o", ms=5)
        ax.annotate(name, (rng * 1e-3, q), fontsize=6, xytext=(3, 2), textcoords="offset points")
    rng_mm = 8.0
    ax.loglog(rng_mm, tri_rms * 1e9, "r*", ms=12, label=f"nanopos twin, triangle, ILC: {tri_rms * 1e9:.1f} nm RMS")
    ax.loglog(rng_mm, sine_level * 1e9, "m*", ms=10, label=f"nanopos twin, sine, ILC converged: {sine_level * 1e9:.1f} nm")
    x = np.logspace(-2, 2, 10)
    for dr in (1e4, 1e5, 1e6):
        ax.loglog(x, x * 1e6 / dr, "k:", lw=0.7)
        ax.annotate(f"range/quality = 1e{int(np.log10(dr))}", (x[-3], x[-3] * 1e6 / dr), fontsize=6)
    ax.set_xlabel("motion range per axis [mm]")
    ax.set_ylabel("motion quality: precision (resolution if NA) [nm]")
    ax.set_xlim(0.05, 50)
    ax.set_ylim(0.1, 1e4)
    ax.legend(fontsize=7, loc="upper left")
    ctx.figure("ch3", "ilc_range_vs_quality_fig1_4", fig,
               "Fig. 1.4 analogue: commercial stages of Table 1.1 (precision, or resolution where NA) against range, "
               f"and the 8 mm peak-to-peak tracking reached by ILC on the twin (reconciled loop gain); dynamic range "
               f"(range/RMS error) {rng_mm * 1e-3 / tri_rms:.2g}.")
