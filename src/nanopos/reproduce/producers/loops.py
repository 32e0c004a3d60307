"""Linear loops of Chapters III and V: printed P, C, F and Gyy, Cyy analysed as printed."""

from __future__ import annotations

import numpy as np

from nanopos.system import load_system
from nanopos.control import analysis as an
from nanopos.plant import linear
from nanopos.plotting import bode_figure, magnitude_figure, plot_bode

CHAPTERS = ("ch3", "ch5")
ORDER = 10

SCAN_AMPLITUDE_UM = 4000.0  # §3.3: 4 mm sine
SCAN_F_HZ = 2.0
THESIS_CROSSOVER_HZ = 240.0


def _single_axis_loop(k: float = 1.0):
    P, C = linear.single_axis_plant(), linear.single_axis_controller()
    return k * P * C


def _metric(key: str, k: float = 1.0) -> float:
    """One Chapter III loop number for the printed loop scaled by gain factor ``k``."""
    L = _single_axis_loop(k)
    fs = load_system("single-axis").rate_hz
    if key in ("pm", "gm", "fc", "fp", "zoh"):
        m = an.loop_margins(L)
        return {"pm": m.phase_margin_deg, "gm": m.gain_margin_db, "fc": m.gain_crossover_hz,
                "fp": m.phase_crossover_hz, "zoh": float(an.zoh_phase_loss_deg(m.gain_crossover_hz, fs))}[key]
    if key == "sbw":
        return an.sensitivity_bandwidth_hz(L)
    if key == "s10":
        return an.gain_at_db(an.sensitivity(L), 10.0)
    T = an.complementary_sensitivity(L)
    if key == "t2":
        return abs(an.phase_at_deg(T, SCAN_F_HZ))
    if key == "e_fb":
        return an.sine_tracking_error_amplitude(T, SCAN_F_HZ, SCAN_AMPLITUDE_UM)
    if key == "e_ff":
        return an.sine_tracking_error_amplitude(T, SCAN_F_HZ, SCAN_AMPLITUDE_UM, linear.single_axis_feedforward())
    raise KeyError(key)


def single_axis_metrics(k: float = 1.0) -> dict[str, float]:
    """All Chapter III loop numbers for the printed loop scaled by gain factor ``k``."""
    return {key: _metric(key, k) for key in ("pm", "gm", "fc", "fp", "zoh", "sbw", "s10", "t2", "e_fb", "e_ff")}


def _k_for(key: str, target: float) -> float | None:
    return an.reconciling_gain(lambda k: _metric(key, k), target, n=25)


def produce(ctx) -> None:
    P, C, F = linear.single_axis_plant(), linear.single_axis_controller(), linear.single_axis_feedforward()
    P_um = linear.single_axis_plant(si=False)
    L = P * C
    fs = load_system("single-axis").rate_hz
    base = single_axis_metrics(1.0)
    k_fc = _k_for("fc", THESIS_CROSSOVER_HZ)
    rec = single_axis_metrics(k_fc)
    hyp = (f"loop gain scaled by k = {k_fc:.3f}, the factor that puts the crossover at the reported "
           f"{THESIS_CROSSOVER_HZ:.0f} Hz (hypothesis: an unstated gain between the identified P and the implemented C)")

    def k_note(key, target):
        k = _k_for(key, target)
        return f"k = {k:.3f}" if k is not None else "no k in [0.3, 1.5]"

    # ---- plant
    bw = an.open_loop_bandwidth_hz(P)
    ctx.set("ch3.plant.open_loop_bandwidth_hz", bw,
            note="first frequency where |P| is 3 dB below its DC gain (python-control bandwidth), printed P")
    real_poles = [p for p in P.poles() if abs(p.imag) < 1e-9]
    coil = min(abs(p.real) for p in real_poles) / (2 * np.pi)
    act = load_system("single-axis").axis("x").actuator
    R, Lc = act["resistance"], act["inductance"]
    ctx.set("ch3.plant.coil_pole_hz", coil,
            note=f"real pole of Eq. (3.1), 333.1 rad/s; R/(2πL) from Table 2.1 gives {R / Lc / (2 * np.pi):.2f} Hz")

    # ---- loop
    common = (f"Printed P (Eq. 3.1) times C (Eq. 3.2), continuous time. Reconciling gain for this number alone: ")
    ctx.set("ch3.loop.phase_margin_deg", base["pm"],
            note=f"{common}{k_note('pm', 43.0)}. The printed loop crosses 0 dB three times "
                 f"(89.4, 93.5 and {base['fc']:.0f} Hz; the first two from the 92 Hz zero notch); the margin is the "
                 "worst over all crossings. See docs/thesis-notes.md (Chapter III loop).",
            reconciled={"value": rec["pm"], "hypothesis": hyp})
    ctx.set("ch3.loop.gain_margin_db", base["gm"],
            note=f"{common}{k_note('gm', 9.0)}; phase crossover at {base['fp']:.0f} Hz.",
            reconciled={"value": rec["gm"], "hypothesis": hyp})
    ctx.set("ch3.loop.crossover_hz", base["fc"],
            note=f"{common}k = {k_fc:.3f}. Highest 0 dB crossing of the printed loop.",
            reconciled={"value": rec["fc"], "hypothesis": hyp})
    ctx.set("ch3.loop.sensitivity_bandwidth_hz", base["sbw"],
            note="literal definition: first -3 dB crossing of |S| from below; it is caused by the notch of the "
                 "lightly damped (ζ≈0.005) 92 Hz zero of P. Without that notch |S| would cross near 215 Hz.",
            reconciled={"value": rec["sbw"], "hypothesis": hyp})
    ctx.set("ch3.loop.sampling_phase_loss_deg", base["zoh"],
            note=(f"ZOH half-sample lag 360·f/(2·{fs:.0f} Hz) at the printed crossover {base['fc']:.0f} Hz; at the "
                  f"reported 240 Hz it is {float(an.zoh_phase_loss_deg(240.0, fs)):.2f}°; 3° corresponds to "
                  f"{3 * fs / 360 / 240:.2f} samples of lag at 240 Hz. With one extra sample of computation delay "
                  f"the lag at 343 Hz is {float(an.zoh_phase_loss_deg(base['fc'], fs, 1.0)):.1f}°, more than the "
                  "printed loop's phase margin."),
            reconciled={"value": rec["zoh"], "hypothesis": hyp})
    ctx.set("ch3.loop.s_at_10hz_db", base["s10"],
            note=f"{common}{k_note('s10', -25.0)}.", reconciled={"value": rec["s10"], "hypothesis": hyp})
    ctx.set("ch3.loop.t_phase_at_2hz_deg", base["t2"],
            note=f"|∠T(j2π·2 Hz)|; {common}{k_note('t2', 0.6)}.", reconciled={"value": rec["t2"], "hypothesis": hyp})
    ctx.set("ch3.track.fb_error_peak_um", base["e_fb"],
            note=f"linear steady-state error amplitude 4 mm·|1-T(j4π)|; {common}{k_note('e_fb', 46.0)}. The "
                 "measured ±46 µm also contains harmonics from the actuator/driver nonlinearity.",
            reconciled={"value": rec["e_fb"], "hypothesis": hyp})
    ctx.set("ch3.track.fbff_error_peak_um", base["e_ff"],
            note="4 mm·|1-T·F| at 2 Hz with the printed F (Eq. 3.4). F's lead was designed against the measured "
                 f"closed loop; with the printed loop it over-corrects. {common}{k_note('e_ff', 2.5)}.",
            reconciled={"value": rec["e_ff"], "hypothesis": hyp})

    # ---- XY loop
    G, Cy = linear.xy_plant(), linear.xy_controller()
    Ly = G * Cy
    my = an.loop_margins(Ly)
    fs_xy = load_system("xy").rate_hz
    md = an.loop_margins(an.sampled_loop(linear.xy_plant(form="ss"), linear.xy_controller(form="ss"), fs_xy))
    md1 = an.loop_margins(an.sampled_loop(linear.xy_plant(form="ss"), linear.xy_controller(form="ss"), fs_xy,
                                          delay_samples=1))
    k_gm = an.reconciling_gain(lambda k: an.loop_margins(k * Ly).gain_margin_db, 12.9, n=25)
    gm_list = ", ".join(f"{g:.1f} dB @ {f:.0f} Hz" for f, g in zip(my.phase_crossovers_hz, my.gain_margins_db))
    ctx.set("ch5.loop.phase_margin_deg", my.phase_margin_deg,
            note=f"printed Gyy (Eq. 5.2) times Cyy (Eq. 5.3), continuous; sampled at 10 kHz (ZOH plant, Tustin "
                 f"controller) PM = {md.phase_margin_deg:.1f}°.")
    ctx.set("ch5.loop.crossover_hz", my.gain_crossover_hz, note="printed loop, continuous time")
    ctx.set("ch5.loop.gain_margin_db", my.gain_margin_db,
            note=f"worst of the phase crossovers of the printed loop ({gm_list}). Sampled at 10 kHz (ZOH plant, "
                 f"Tustin controller): {md.gain_margin_db:.1f} dB; with one sample of computation delay "
                 f"{md1.gain_margin_db:.1f} dB; with -Gyy the loop is unstable. A gain factor k = {k_gm:.2f} gives "
                 f"12.9 dB but moves the crossover to {an.loop_margins(k_gm * Ly).gain_crossover_hz:.0f} Hz. None "
                 "reconciles it: the reported GM comes from the measured L_yy (Fig. 5.4), which the fit's lightly "
                 "damped 337-422 Hz pairs need not reproduce. See docs/thesis-notes.md.")
    Tdi = an.input_disturbance_tf(G, Cy)
    ratio = an.area_ratio(G, Tdi, 1.0, 1000.0)
    ctx.set("ch5.hold.area_ratio", ratio,
            note=f"area under |Gyy| / area under |T_di| on a linear frequency axis, 1 Hz-1 kHz. The RMS ratio for "
                 f"white input noise, sqrt(∫|G|²/∫|T_di|²), is {an.rms_gain_ratio(G, Tdi):.1f}.")

    _figures(ctx, P, P_um, C, F, L, bw, coil, G, Cy, Ly, Tdi, my, base)


def _figures(ctx, P, P_um, C, F, L, bw, coil, G, Cy, Ly, Tdi, my, base) -> None:
    f = np.logspace(0, np.log10(2000), 3000)
    # Fig. 3.1 analog
    fig, am, ap = bode_figure("P(s), Eq. (3.1): amplifier command to position")
    plot_bode(am, ap, an.freqresp(P_um, f), f, label="P(s) [µm/V]")
    dc = 20 * np.log10(abs(an.freqresp(P_um, 0.01)))
    am.axhline(dc - 3, color="gray", ls=":", lw=1)
    am.axvline(bw, color="C3", ls="--", lw=1, label=f"-3 dB: {bw:.1f} Hz")
    am.axvline(coil, color="C2", ls="--", lw=1, label=f"coil pole: {coil:.1f} Hz")
    am.legend(fontsize=8)
    ctx.figure("ch3", "fig3_1_plant_bode", fig, "Fig. 3.1 analog: Bode plot of the identified plant P(s) with its -3 dB point.")

    # Fig. 3.5 analog
    T = an.complementary_sensitivity(L)
    fig, am, ap = bode_figure("Loop L = PC and closed loop T (Eqs. 3.1-3.3)")
    plot_bode(am, ap, an.freqresp(L, f), f, label="L(s)")
    plot_bode(am, ap, an.freqresp(T, f), f, label="T(s)")
    am.axvline(base["fc"], color="gray", ls=":", lw=1)
    am.set_ylim(-60, 60)
    am.set_title(f"L and T: PM {base['pm']:.1f}°, GM {base['gm']:.1f} dB, crossover {base['fc']:.0f} Hz")
    ctx.figure("ch3", "fig3_5_loop_closed_loop", fig, "Fig. 3.5 analog: loop and closed-loop frequency responses of the printed models.")

    # Fig. 3.8B analog
    S = an.sensitivity(L)
    fig, ax = magnitude_figure("Sensitivity S = 1/(1+PC), Eq. (3.5)", "|S| [dB]")
    ax.plot(f, 20 * np.log10(np.abs(an.freqresp(S, f))))
    ax.axhline(-3, color="gray", ls=":", lw=1)
    ax.plot([10], [base["s10"]], "o", color="C3", label=f"|S(10 Hz)| = {base['s10']:.1f} dB")
    ax.axvline(base["sbw"], color="C2", ls="--", lw=1, label=f"first -3 dB crossing: {base['sbw']:.1f} Hz")
    ax.legend(fontsize=8)
    ctx.figure("ch3", "fig3_8b_sensitivity", fig, "Fig. 3.8(B) analog: sensitivity function of the single-axis loop.")

    # Fig. 3.9 analog: the waterbed
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9.5, 3.8))
    a1, a2 = fig.subplots(1, 2)
    for k in (0.5, 0.7, 1.0, 1.2):
        a1.semilogx(f, 20 * np.log10(np.abs(an.freqresp(an.sensitivity(k * L), f))), label=f"k = {k}")
    a1.set_xlabel("frequency [Hz]")
    a1.set_ylabel("|S| [dB]")
    a1.set_title("more low-frequency gain, higher |S| peak")
    a1.grid(True, which="both", alpha=0.3)
    a1.legend(fontsize=8)
    att = np.linspace(-60, -1, 200)
    for f1 in (5.0, 10.0, 20.0, 50.0):
        b = [20 / np.log(10) * an.waterbed_lower_bound(10 ** (a / 20), f1, 800.0, 0.2, 1.0) for a in att]
        a2.plot(att, b, label=f"ω1 = 2π·{f1:g} Hz")
    a2.axhline(0, color="gray", lw=0.8)
    a2.set_xlabel("low-frequency bound α on |S| [dB]")
    a2.set_ylabel("lower bound on peak |S| [dB]")
    a2.set_title("Eq. (3.8), ωc = 2π·800 Hz, ε = 0.2, k = 1")
    a2.grid(True, alpha=0.3)
    a2.legend(fontsize=8)
    ctx.figure("ch3", "fig3_9_waterbed", fig, "Fig. 3.9 analog: the Bode waterbed, for the printed loop scaled by k and as the bound of Eq. (3.8).")

    # Figs. 5.4-5.6
    fy = np.logspace(0, np.log10(3000), 3000)
    fig, am, ap = bode_figure(f"L_yy = Gyy·Cyy: PM {my.phase_margin_deg:.1f}°, GM {my.gain_margin_db:.1f} dB, "
                              f"crossover {my.gain_crossover_hz:.0f} Hz")
    plot_bode(am, ap, an.freqresp(Ly, fy), fy, label="L_yy(s)")
    am.axhline(0, color="gray", lw=0.8)
    ctx.figure("ch5", "fig5_4_xy_loop", fig, "Fig. 5.4 analog: loop transfer function along Y (printed Eqs. 5.2, 5.3).")
    Ty = an.complementary_sensitivity(Ly)
    fig, am, ap = bode_figure("T_yy: closed loop along Y")
    plot_bode(am, ap, an.freqresp(Ty, fy), fy, label="T_yy(s)")
    ctx.figure("ch5", "fig5_5_xy_closed_loop", fig, "Fig. 5.5 analog: closed-loop transfer function along Y.")
    fig, ax = magnitude_figure("Input-disturbance rejection, Eq. (5.4)", "magnitude [dB re 1 µm/V]")
    ax.plot(fy, 20 * np.log10(np.abs(an.freqresp(G, fy)) * 1e6), label="open loop Gyy")
    ax.plot(fy, 20 * np.log10(np.abs(an.freqresp(Tdi, fy)) * 1e6), label="closed loop T_di")
    ax.legend(fontsize=8)
    ctx.figure("ch5", "fig5_6_input_disturbance", fig, "Fig. 5.6 analog: open-loop vs closed-loop transfer from input disturbance to Y position.")
