"""Chapter II §2.3.3: the symmetric double-parallelogram flexure bearing of the single-axis stage."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

CHAPTERS = ("ch2",)
ORDER = 20


def produce(ctx) -> None:
    from nanopos import params
    from nanopos.flexure import bearing as brg

    p = params.bundled("bearing")
    m = params.bundled("mma")  # the one home of the stroke, stage mass and actuator moving mass
    r = brg.thesis_bearing(p, m)
    T, W, L = p.value("beam_thickness"), p.value("beam_width"), p.value("beam_length")
    E = p.value("youngs_modulus")
    k = r.motion_stiffness
    t_need = T * (3.43e3 / k) ** (1 / 3)
    l_need = L * (k / 3.43e3) ** (1 / 3)
    ctx.set("ch2.bearing.stiffness_n_per_mm", k / 1e3,
            note=(f"2 DPFMs x 12EI/L^3 (beam constraint model, p = 0) with T = 0.75 mm, W = 25.4 mm, L = 80 mm, "
                  f"E = 68.9 GPa: {k / 1e3:.3f} N/mm. 3.43 N/mm would need T = {t_need * 1e3:.3f} mm or "
                  f"L = {l_need * 1e3:.1f} mm, or {3.43 - k / 1e3:.2f} N/mm from elsewhere; the MMA's axial "
                  "centring stiffness (issue 7: ~0.8 N at 5 mm, ~0.16 N/mm) does not close the gap"))
    fn_thesis_k = float(brg.dp_natural_frequency(3.43e3, m.value("stage_mass"), m.value("thesis_moving_mass")))
    ctx.set("ch2.bearing.natural_frequency_hz", r.natural_frequency,
            note=(f"sqrt(k/(m + m_a))/2pi with m = 42 g, m_a = 106 g and the computed k; secondary-stage masses "
                  f"are not given (0 assumed; they would lower it). With the thesis' 3.43 N/mm it is "
                  f"{fn_thesis_k:.1f} Hz, so the 25 Hz follows from the printed stiffness, not from the geometry"),
            reconciled={"value": fn_thesis_k, "hypothesis": "thesis motion stiffness 3.43 N/mm"})
    sf240 = float(brg.safety_factor(240e6, E, T, L, m.value("stroke")))
    ctx.set("ch2.bearing.safety_factor_at_5mm", r.safety_factor,
            note=(f"sigma = 3 E T (stroke/2) / L^2 = {r.max_beam_stress / 1e6:.1f} MPa at 5 mm; yield 276 MPa "
                  f"(6061-T6 typical) -> {r.safety_factor:.2f}; with the 240 MPa minimum yield of 6061-T651 plate "
                  f"(ASTM B209) it is {sf240:.2f}"),
            reconciled={"value": sf240, "hypothesis": "yield strength 240 MPa (ASTM B209 minimum, 6061-T651 plate)"})
    ctx.set("ch2.bearing.offaxis_x_n_per_mm_at_5mm", r.offaxis_x_stiffness / 1e3,
            note=(f"in-plane bearing stiffness from the beam constraint model at 5 mm: per DPFM "
                  f"{r.offaxis_x_stiffness / 2e3:.0f} N/mm (kinematic compliance of the free secondary stage in series "
                  f"with Eq. (4.2)'s axial compliance), two DPFMs in parallel {r.offaxis_x_stiffness / 1e3:.0f} N/mm "
                  f"(at 0 mm: {r.offaxis_x_stiffness_centre / 1e3:.0f} N/mm). The printed 149.6 N/mm does not "
                  "follow from the stated geometry; it may come from a different model in ref. [96]"))
    ctx.set("ch2.bearing.offaxis_z_n_per_mm_at_5mm", r.offaxis_z_stiffness / 1e3,
            note=(f"out-of-plane: guided-beam bending about the strong axis plus torsion through the S-shaped "
                  f"in-plane deflection (energy estimate, not part of the planar BCM): {r.offaxis_z_stiffness / 1e3:.0f} "
                  f"N/mm at 5 mm ({r.offaxis_z_stiffness_centre / 1e3:.0f} N/mm at 0). Secondary-stage tilt is not "
                  "modelled; the printed 70.6 N/mm is 20x lower and not reproduced"))

    # figures
    d = np.linspace(0, 6e-3, 121)
    kx, kz = brg.offaxis_stiffness_curve(d, T, W, L, E, p.value("shear_modulus"))
    fig = Figure(figsize=(6.5, 4.2))
    ax = fig.add_subplot(1, 1, 1)
    ax.semilogy(d * 1e3, kx / 1e3, label="in-plane bearing direction X (BCM)")
    ax.semilogy(d * 1e3, kz / 1e3, label="out-of-plane Z (bending + torsion estimate)")
    ax.axhline(p.value("mma_negative_stiffness") / 1e3, color="C3", ls="--", label="MMA negative stiffness 1.3 N/mm")
    ax.plot([5], [149.6], "C0x", ms=9, label="thesis X at 5 mm")
    ax.plot([5], [70.6], "C1x", ms=9, label="thesis Z at 5 mm")
    ax.set_xlabel("stage displacement [mm]")
    ax.set_ylabel("off-axis stiffness [N/mm]")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title("DP flexure bearing (T 0.75, W 25.4, L 80 mm): off-axis stiffness vs displacement")
    ctx.figure("ch2", "bearing_offaxis_stiffness", fig,
               f"DP bearing off-axis stiffness versus displacement against the MMA's negative stiffness "
               f"(snap-in margin {r.snap_in_margin:.0f}x at 5 mm).",
               claims=["ch2.bearing.offaxis_x_n_per_mm_at_5mm", "ch2.bearing.offaxis_z_n_per_mm_at_5mm"])
    strokes = np.linspace(0.5e-3, 8e-3, 100)
    fig2 = Figure(figsize=(6.5, 4.0))
    a2 = fig2.add_subplot(1, 1, 1)
    for t in (0.6e-3, 0.75e-3, 0.9e-3):
        a2.plot(strokes * 1e3, brg.safety_factor(p.value("yield_strength"), E, t, L, strokes), label=f"T = {t * 1e3:.2f} mm")
    a2.axhline(4.0, color="k", ls=":", label="design safety factor 4")
    a2.axvline(5.0, color="0.5", ls="--")
    a2.set_ylim(0, 15)
    a2.set_xlabel("stroke (one side) [mm]")
    a2.set_ylabel("safety factor against yield [-]")
    a2.legend(fontsize=8)
    a2.grid(True, alpha=0.3)
    a2.set_title("DP bearing, L = 80 mm, Al 6061-T6 (yield 276 MPa)")
    ctx.figure("ch2", "bearing_safety_factor", fig2, "Yield safety factor of the DP bearing versus stroke and beam thickness.",
               claims=["ch2.bearing.safety_factor_at_5mm"])
