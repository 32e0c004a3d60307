"""Chapter IV: flexure mechanism dynamics (PFM model, Mechanisms I/II, XY mechanism, NMP zeros)."""

from __future__ import annotations

import numpy as np

CHAPTERS = ("ch4",)
ORDER = 40


def _hz(z):
    return np.abs(z) / (2 * np.pi)


def produce(ctx) -> None:
    from nanopos import params
    from nanopos.flexure import analysis as A
    from nanopos.flexure import library as L
    from nanopos.flexure import mechanism as Mm
    from nanopos.flexure import pfm
    from nanopos import plot as nplot
    from nanopos.flexure import plots

    ps = params.bundled("xy_mechanism")
    Lb = ps.value("beam_length")
    T = ps.value("beam_thickness")
    T_tab = ps.value("beam_thickness_table")
    d = ps.value("max_beam_deflection")
    y = d / Lb
    W_out = ps.value("beam_spacing_outer") / 2.0
    y_op = ps.value("operating_point_y")
    band = (ps.value("nmp_band_low"), ps.value("nmp_band_high"))

    # ---- PFM (Eqs. 4.1-4.4)
    ex = float(-pfm.kinematic_axial_error_m(d, Lb)) * 1e3
    ctx.set("ch4.pfm.kinematic_error_mm", ex,
            note=f"|i| Y^2/L with i = -0.6, Y = 2.5 mm, L = 47.5 mm (Eq. 4.4): {ex:.4f} mm")
    cx = float(pfm.axial_compliance(y, T / Lb))
    cx_tab = float(pfm.axial_compliance(y, T_tab / Lb))
    ctx.set("ch4.pfm.cx", cx,
            note=f"Eq. (4.2) at y = 2.5/47.5 with T = 0.63 mm; with the table's T = 0.6 mm c_x = {cx_tab:.3g}")
    ct = float(pfm.rotational_compliance(y, T / Lb, Lb / W_out))
    ct_full = float(pfm.rotational_compliance(y, T / Lb, Lb / (2 * W_out)))
    w_needed = Lb / np.sqrt(5.4e-5 / cx)
    ctx.set("ch4.pfm.ctheta", ct,
            note=(f"Eq. (4.3) c_theta = (L/W)^2 c_x with W = half of the outer beam spacing (9.22 mm, the "
                  f"thesis' definition of W) gives {ct:.3g}; the printed 5.4e-5 needs W = {w_needed * 1e3:.1f} mm, "
                  f"i.e. about the full outer spacing used as W (that gives {ct_full:.3g})"),
            reconciled={"value": ct_full, "hypothesis": "W taken as the full outer beam spacing 18.44 mm instead of its half"})
    cy = float(pfm.transverse_compliance(0.0))
    ctx.set("ch4.pfm.cy", cy,
            note=f"Eq. (4.1) at p = 0: 1/(2a) = {cy:.4f}; the printed 0.039 corresponds to a tensile p = "
                 f"{(1 / (2 * 0.039) - 12) / 0.6:.2f} (not stated)")

    # ---- Mechanism I at (0, 5) mm
    fm1 = A.model("mech1", y_op)
    r1 = A.analyse(fm1)
    f1 = r1["modes_hz"][0]
    z1 = np.sort(_hz(r1["mu"][0] ** 0.5))
    fm1t = A.model("mech1", y_op, thickness=T_tab)
    f1t = A.modes(fm1t.lin)[0][0]
    z1t = np.sort(_hz(A.zeros_mu(fm1t.lin, *fm1t.siso())[0] ** 0.5))
    m_needed = L.dpfm_stiffness(L._p()) / (2 * np.pi * 18.2) ** 2
    common = ("derived by the builder from Table 4.1 with T = 0.63 mm and frame mass m3 = M = 0.177 kg "
              "(assumed: the thesis gives no m3); the builder reproduces Eq. (4.11) exactly "
              "(tests/flexure/test_mechanisms.py)")
    ctx.set("ch4.mech1.mode1_hz", f1[0],
            note=f"X mode sqrt(k_A/(m1+m2+m3)); {common}. 18.2 Hz needs m1+m2+m3 = {m_needed:.3f} kg, i.e. "
                 f"m3 = {m_needed - 0.302:.3f} kg",
            reconciled={"value": float(f1t[0]), "hypothesis": "Table 4.1 thickness T = 0.6 mm"})
    ctx.set("ch4.mech1.mode2_hz", f1[1],
            note=f"Y mode depends only on m1, m2 and k: with m1 = 0.284 kg it is {f1[1]:.1f} Hz; 25.6 Hz needs "
                 f"m1 ~ {0.284 * (f1[1] / 25.6) ** 2:.3f} kg (or a stiffer k); {common}",
            reconciled={"value": float(f1t[1]), "hypothesis": "Table 4.1 thickness T = 0.6 mm"})
    ctx.set("ch4.mech1.mode3_hz", f1[2],
            note=f"secondary-stage mode, lowered from sqrt(2k/m2) by the coupling alpha at 5 mm; {common}",
            reconciled={"value": float(f1t[2]), "hypothesis": "Table 4.1 thickness T = 0.6 mm"})
    zz = z1[z1 > 100]
    ctx.set("ch4.mech1.zero_hz", float(zz[0]),
            note=f"minimum-phase zero of G_xx at (0,5) mm; {common}",
            reconciled={"value": float(np.sort(z1t[z1t > 100])[0]), "hypothesis": "Table 4.1 thickness T = 0.6 mm"})

    # ---- Mechanism II (nominal, symmetric) at (0, 5) mm
    fm2 = A.model("mech2", y_op)
    r2 = A.analyse(fm2)
    f2 = r2["modes_hz"][0]
    z2 = np.sort(_hz(r2["mu"][0] ** 0.5))
    fm2t = A.model("mech2", y_op, thickness=T_tab)
    f2t = A.modes(fm2t.lin)[0][0]
    z2t = np.sort(_hz(A.zeros_mu(fm2t.lin, *fm2t.siso())[0] ** 0.5))
    c2 = ("builder with the second DPFM mirrored, T = 0.63 mm, m3 = m5 = M = 0.177 kg (assumed), k_A = k_A' = a EI/L^3; "
          "Eqs. (4.15)-(4.16) were not transcribed (they carry sign/alpha typos)")
    for k, (cid, tv) in enumerate([("ch4.mech2.mode1_hz", 18.2), ("ch4.mech2.mode2_hz", 27.6),
                                   ("ch4.mech2.mode3_hz", 146.0), ("ch4.mech2.mode4_hz", 149.5)]):
        ctx.set(cid, f2[k], note=f"{c2}; frequencies scale with T^1.5 (T = 0.64 mm would give {f2[k] * (0.64 / 0.63) ** 1.5:.1f} Hz)",
                reconciled={"value": float(f2t[k]), "hypothesis": "Table 4.1 thickness T = 0.6 mm"})
    z2b = z2[(z2 > 100)]
    # the zero that does not cancel a pole (the symmetric mode 3 is cancelled exactly)
    free = [z for z in z2b if np.min(np.abs(z - f2)) > 1e-3 * z]
    ctx.set("ch4.mech2.zero_hz", float(free[0]), note=f"the non-cancelled zero near 150 Hz; {c2}",
            reconciled={"value": float([z for z in z2t[z2t > 100] if np.min(np.abs(z - f2t)) > 1e-3 * z][0]),
                        "hypothesis": "Table 4.1 thickness T = 0.6 mm"})

    # ---- Table 4.2
    cases = {"ch4.mech2.nmp_pairs.dm2_minus10": -10.0, "ch4.mech2.nmp_pairs.dm2_plus10": 10.0,
             "ch4.mech2.nmp_pairs.dm2_plus30": 30.0}
    case_models = {}
    for cid, dm in cases.items():
        fm = A.model("mech2", y_op, mass_dev={"2": dm})
        case_models[dm] = fm
        s = A.nmp_summary(A.zeros_mu(fm.lin, *fm.siso()), band)
        ctx.set(cid, int(s.nmp_pairs[0]),
                note=f"m2 {dm:+g} %, (0,5) mm: margin |Re z|/|z| = {s.nmp_margin[0]:.3g}, stiffness-proportional "
                     f"damping to minimum phase beta = {s.damping_to_min_phase[0]:.3g} s (zeta ~ {s.zeta_equivalent[0]:.3g})")
    thr = A.nmp_threshold("mech2", {"2": 10.0}, 5e-3, band_hz=band)
    ctx.set("ch4.mech2.nmp_threshold_y_mm", thr * 1e3,
            note="smallest Y-bar with an NMP pair for delta = +10 % (grid of 201 points, then bisection); "
                 "T = 0.63 mm (T only rescales frequencies, the threshold depends on alpha and the mass ratio)")

    # ---- XY mechanism
    fmx = A.model("xy", 0.0)
    fx = A.modes(fmx.lin)[0][0]
    ctx.set("ch4.xy.mode1_hz", fx[0], note="first X mode of the 10-DoF builder model at (0,0) with Table 4.1 masses "
                                          "(actuator moving mass on stages 3 and 6), T = 0.63 mm")
    mech = Mm.build(L.xy(ps=ps))
    cmx = Mm.compile_mechanism(mech)
    ys = np.linspace(-5e-3, 5e-3, 41)
    mf30 = np.repeat(Mm.mass_factors(mech, {"2": 30.0})[None], len(ys), 0)
    fm30 = A.linear_models(cmx, ys, mf30)
    s30 = A.nmp_summary(A.zeros_mu(fm30.lin, *fm30.siso()), (0.0, 1e6))
    fm0 = A.linear_models(cmx, ys)
    s0 = A.nmp_summary(A.zeros_mu(fm0.lin, *fm0.siso()), (0.0, 1e6))
    minph = int(np.all(s30.nmp_pairs_total + s30.nmp_real == 0))
    ctx.set("ch4.xy.intentional_asymmetry_min_phase", minph,
            note=(f"m2 +30 %: NMP pairs at {int(np.sum(s30.nmp_pairs_total > 0))} of 41 operating points in ±5 mm "
                  f"(any frequency); for comparison the nominal symmetric model has NMP pairs at "
                  f"{int(np.sum(s0.nmp_pairs_total > 0))} of 41 points, worst margin |Re z|/|z| = {s0.nmp_margin.max():.2g}, "
                  f"removed by beta = {s0.damping_to_min_phase.max():.2g} s (zeta ~ {s0.zeta_equivalent.max():.2g})"))

    # ---- figures
    ctx.figure("ch4", "fig4_8_mech1_modes", nplot.modes(fm1),
               "Fig. 4.8 analog: Mechanism I mode shapes at (0, 5) mm (builder, T = 0.63 mm).")
    ctx.figure("ch4", "fig4_10_mech2_modes", nplot.modes(fm2),
               "Fig. 4.10 analog: Mechanism II mode shapes at (0, 5) mm.")
    f = np.logspace(np.log10(5), np.log10(300), 3000)
    beta = 2 * 1e-3 / (2 * np.pi * 150)

    def curve(fm, label):
        H = A.frequency_response(fm.lin, *fm.siso(), f, beta=beta)[0]
        return {"y_op_m": float(np.atleast_1d(fm.y_op)[0]), "magnitude_m_per_n": np.abs(H),
                "phase_deg": np.unwrap(np.angle(H)) * 180 / np.pi, "label": label}

    cv = [curve(A.model("mech1", 0.0), "Mech I (0,0) mm"), curve(fm1, "Mech I (0,5) mm"),
          curve(A.model("mech2", 0.0), "Mech II (0,0) mm"), curve(fm2, "Mech II (0,5) mm")]
    ctx.figure("ch4", "fig4_7_gxx_mech1_mech2", plots.bode_figure(f, cv, "G_xx of Mechanisms I and II (zeta = 0.1 % at 150 Hz)"),
               "Fig. 4.7 analog: G_xx(s) [m/N] of Mechanisms I and II at (0,0) and (0,5) mm.")
    cv = [curve(case_models[dm], f"m2 {dm:+g} %") for dm in (-10.0, 10.0, 30.0)]
    ctx.figure("ch4", "fig4_11_mech2_mass_cases", plots.bode_figure(f, cv, "Mechanism II at (0,5) mm, Table 4.2 cases"),
               "Fig. 4.11 analog: G_xx of Mechanism II for m2 -10/+10/+30 % (the +10 % case has an NMP pair: extra 360 deg phase drop).")
    dv, za = A.zero_locus("mech2", "mass_dev", np.linspace(-20, 40, 121), y_op=y_op)
    yv, zb = A.zero_locus("mech2", "y_op", np.linspace(0, 5e-3, 101), mass_dev={"2": 10.0})
    ctx.figure("ch4", "fig4_12_zero_loci",
               nplot.zero_loci([("(a) m2 deviation -20..40 % at (0,5) mm (colour: %)", dv, za),
                                ("(b) Y-bar 0..5 mm, delta = +10 % (colour: m)", yv, zb)],
                               "Zero loci of G_xx, Mechanism II"),
               f"Fig. 4.12 analog: zeros of G_xx between 100 and 200 Hz; NMP threshold at delta = +10 %: {thr * 1e3:.2f} mm.")
    fp = np.linspace(100, 200, 2000)
    terms, labels = [], []
    for dm in (-10.0, 10.0, 30.0):
        fr, r = A.residues(case_models[dm].lin, *case_models[dm].siso())
        w = 2 * np.pi * fp
        each = r[0][None, :] / ((2 * np.pi * fr[0][None, :]) ** 2 - w[:, None] ** 2)
        terms.append((each[:, :2].sum(1), each[:, 2], each[:, 3]))
        labels.append(f"m2 {dm:+g} %")
    ctx.figure("ch4", "fig4_13_modal_participation", plots.participation_figure(fp, terms, labels, "Eq. (4.19) modal expansion"),
               "Fig. 4.13 analog: modal contributions to G_xx(j w) of Mechanism II at (0,5) mm; the sum's zero crossings are the zeros.")
    rng = np.random.default_rng(3)
    cv = []
    for k in range(3):
        mdev = {s: float(v) for s, v in zip(["2", "4", "5", "7", "8", "10", "11", "13"], rng.uniform(-5, 5, 8))}
        yk = float(rng.uniform(0, 5e-3))
        fmk = A.model("xy", yk, mass_dev=mdev)
        sk = A.nmp_summary(A.zeros_mu(fmk.lin, *fmk.siso()), band)
        c_ = curve(fmk, f"random +-5 % secondary masses, Y = {yk * 1e3:.1f} mm: {int(sk.nmp_pairs[0])} NMP pair(s)")
        cv.append(c_)
    ctx.figure("ch4", "fig4_15_xy_random_asymmetry", plots.bode_figure(f, cv, "XY mechanism G_xx with random asymmetry"),
               "Fig. 4.15 analog: G_xx of the 10-DoF XY model for random secondary-stage masses and operating points.")
    cv = [curve(A.model("xy", yk, mass_dev={"2": 30.0}), f"m2 +30 %, Y = {yk * 1e3:g} mm") for yk in (0.0, 1.5e-3, 3e-3, 5e-3)]
    ctx.figure("ch4", "fig4_16_xy_intentional_asymmetry", plots.bode_figure(f, cv, "XY mechanism with m2 +30 %"),
               "Fig. 4.16 analog: with m2 increased by 30 % G_xx stays minimum phase over the Y range.")

    # ---- Monte Carlo map (in-process, small; the CLI runs large ones on dask)
    from matplotlib.figure import Figure

    from nanopos.flexure import montecarlo as mc

    spec = mc.MonteCarloSpec(mechanism="xy", samples=40, grid=9, mass_tol_pct=5.0, stiffness_tol_pct=2.0,
                             seed=0, chunk=1000, band_hz=band)
    res = mc.run(spec, workers=0)
    pm = res.probability_map()
    fig = Figure(figsize=(5.5, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    g = res.grid_x * 1e3
    step = g[1] - g[0]
    im = ax.imshow(pm, origin="lower", extent=(g[0] - step / 2, g[-1] + step / 2, g[0] - step / 2, g[-1] + step / 2),
                   vmin=0, vmax=1, cmap="magma")
    fig.colorbar(im, ax=ax, label="P(NMP pair in 100-200 Hz) [-]")
    ax.set_xlabel("operating point X [mm]")
    ax.set_ylabel("operating point Y [mm]")
    ax.set_title("XY mechanism G_xx: random masses +-5 %, PFM stiffness +-2 %", fontsize=9)
    s = res.summary()
    ctx.figure("ch4", "xy_nmp_probability_map", fig,
               f"Monte Carlo ({s['models']} models, 40 per operating point): probability of NMP zeros of G_xx over the "
               f"workspace; median margin |Re z|/|z| when NMP: {s['median_margin_when_nmp']:.2g}; the residue screen "
               f"skipped the exact zero computation for {s['screened_out_fraction']:.0%} of the models.")
