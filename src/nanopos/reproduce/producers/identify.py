"""System identification on the twin (§3.2.1 Fig. 3.1, §5.2 Fig. 5.3)

Runs the thesis' workflow on the digital twin: a periodic 1-1000 Hz chirp whose amplitude
keeps the stage within 10 um, the periodic FRF estimator, and the invfreqs-equivalent
Levy/Sanathanan-Koerner fit with the thesis' model structure (Eq. 3.1: orders 2/5;
Eq. 5.2: 9/11 with the fixed (s - 7500)/(s + 7500) pair) and an estimated pure delay.
The claims are read off the identified model, never off the thesis TFs; the thesis TFs
are shown for comparison only.
"""

from __future__ import annotations

import numpy as np

CHAPTERS = ("ch3", "ch5")
ORDER = 30


def _truth(G) -> dict:
    from nanopos.identify.fit import modal_table

    poles = modal_table(G.poles())
    cplx = [m for m in poles if m["kind"] == "complex"]
    real = [m for m in poles if m["kind"] == "real"]
    return {"first_resonance_hz": cplx[0]["f_hz"], "first_zeta": cplx[0]["zeta"],
            "real_poles_hz": [m["f_hz"] for m in real]}


def _peak_hz(response, f_lo: float, f_hi: float) -> float:
    f = np.geomspace(f_lo, f_hi, 4000)
    return float(f[np.argmax(np.abs(response(f)))])


def _twin_truth(system: str) -> dict:
    """Modal data of the twin's own plant model."""
    from nanopos.sim.identification import twin_plant_tf

    return _truth(twin_plant_tf(system))


SOURCE = "the digital twin (nanopos.sim)"


def _modes(roots) -> list[dict]:
    """Kind, natural frequency [Hz] and damping ratio of each root (pair), for ctx.extra."""
    from nanopos.identify.fit import modal_table

    return [dict(kind=m["kind"], f_hz=m["f_hz"], zeta=m["zeta"]) for m in modal_table(roots)]


def produce(ctx) -> None:
    from nanopos.identify.experiment import ChirpDesign, LinearRig, chirp_identification
    from nanopos.identify.fit import first_resonance_hz, modal_table, real_poles_hz
    from nanopos import plot as nplot
    from nanopos.plant.linear import single_axis_plant, xy_plant
    from nanopos.sim.identification import identify_on_twin

    # ---------------------------------------------------------------- Chapter III
    if ctx.wants("ch3"):
        res = identify_on_twin("single-axis", seed=0)
        fit = res.fit
        P = single_axis_plant()
        tr = _truth(P)
        wn = first_resonance_hz(fit)
        zeta = next(m["zeta"] for m in modal_table(fit.poles()) if m["kind"] == "complex")
        peak = _peak_hz(lambda f: fit.response(f), 2.0, 60.0)
        wd = wn * np.sqrt(1 - zeta**2)
        real = real_poles_hz(fit)
        tt = _twin_truth("single-axis")
        twin_txt = (f" The twin's own plant (what was measured) has the pair at {tt['first_resonance_hz']:.2f} Hz "
                    f"and the coil pole at {tt['real_poles_hz'][0]:.2f} Hz.")
        coil = float(real[np.argmin(np.abs(real - 53.0))]) if real.size else float("nan")
        src = SOURCE
        # the same experiment on a ZOH-sampled Eq. (3.1) with 4 nm noise and 5 nm quantisation
        sur = chirp_identification(
            LinearRig(P, 10_000.0, 4e-9, 5e-9, seed=0), 10_000.0, 2, 5, ChirpDesign(u_max=4.0),
            lambda f: np.abs(P(2j * np.pi * np.asarray(f))))
        sur_wn = first_resonance_hz(sur.fit)
        common = (f"Identified on {src}: periodic log chirp 1-1000 Hz, peak displacement "
                  f"{res.peak_displacement_m * 1e6:.2f} um (bound 10 um), fit 2/5 ({fit.method}) with estimated "
                  f"delay {fit.delay_s * 1e6:.1f} us.")
        ctx.set("ch3.ident.first_resonance_hz", wn,
                note=(f"{common} Natural frequency of the lowest identified pole pair: {wn:.2f} Hz (zeta {zeta:.3f}); "
                      f"Eq. (3.1) itself has this pair at {tr['first_resonance_hz']:.2f} Hz (s^2 + 150.50 s + 3.31e4, "
                      f"zeta {tr['first_zeta']:.3f}).{twin_txt} The thesis' '25 Hz' is the experimental first mode "
                      "of Fig. 3.2, not the natural frequency of the heavily damped pair in its own Eq. (3.1) "
                      f"(the same experiment on a ZOH-sampled Eq. (3.1) with encoder noise returns {sur_wn:.2f} Hz): "
                      "for the "
                      f"identified model the undamped frequency is {wn:.1f} Hz, the damped frequency {wd:.1f} Hz and "
                      f"the magnitude peak {peak:.1f} Hz; 25 Hz lies between these readings."),
                reconciled={"value": peak, "hypothesis": "the thesis' 25 Hz is read as the frequency of the "
                            "resonant magnitude peak of the identified response rather than the pole pair's "
                            "natural frequency"})
        ctx.set("ch3.ident.coil_pole_hz", coil,
                note=(f"{common} Real pole of the identified model nearest 53 Hz: {coil:.2f} Hz "
                      f"(Eq. 3.1: {tr['real_poles_hz'][0]:.2f} Hz = R/L = 44.3/0.133 ohm/H / 2 pi = 53.0 Hz).{twin_txt}"))
        ctx.extra["identify_ch3"] = {"poles": _modes(fit.poles()),
                                     "zeros": _modes(fit.zeros()),
                                     "quality": res.report, "delay_s": fit.delay_s, "source": src}
        fig = nplot.frf(res.frf, fit, title="Single-axis open loop: amplifier command to position",
                        reference=P, reference_label="thesis Eq. (3.1)")
        ctx.figure("ch3", "fig3_1_identification", fig,
                   f"Fig. 3.1 analog: open-loop frequency response identified on {src} (dots), the fitted "
                   f"5th-order model (line, poles at {wn:.1f} Hz and {coil:.1f} Hz) and the thesis' Eq. (3.1) (dashed).")

    # ---------------------------------------------------------------- Chapter V
    if ctx.wants("ch5"):
        res = identify_on_twin("xy", seed=0)
        fit = res.fit
        G = xy_plant()
        tr = _truth(G)
        wn = first_resonance_hz(fit)
        src = SOURCE
        tt = _twin_truth("xy")
        twin_txt = f" The twin's own plant has it at {tt['first_resonance_hz']:.2f} Hz."
        ctx.set("ch5.ident.first_resonance_hz", wn,
                note=(f"Identified on {src} (Y axis, X input held at 0): periodic log chirp 1-1000 Hz, peak "
                      f"displacement {res.peak_displacement_m * 1e6:.2f} um, fit 9/11 ({fit.method}) with the fixed "
                      f"(s-7500)/(s+7500) pair of Eq. (5.2) and estimated delay {fit.delay_s * 1e6:.1f} us. Lowest "
                      f"pole pair {wn:.2f} Hz; Eq. (5.2) has it at {tr['first_resonance_hz']:.2f} Hz "
                      f"(s^2 + 5.77 s + 1.164e4); the thesis text says 'about 18 Hz' (Fig. 4.2).{twin_txt}"))
        ctx.extra["identify_ch5"] = {"poles": _modes(fit.poles()),
                                     "quality": res.report, "delay_s": fit.delay_s, "source": src}
        fig = nplot.frf(res.frf, fit, title="XY stage, Y axis at (0,0) mm: driver command to Y position",
                        reference=G, reference_label="thesis Eq. (5.2)")
        ctx.figure("ch5", "fig5_3_identification", fig,
                   f"Fig. 5.3 analog: Y-axis open-loop response identified on {src} (dots), the fitted 11th-order "
                   f"model with the fixed NMP pair (line) and the thesis' Eq. (5.2) (dashed).")
