"""Chapter II design tools: MMA (lumped + FE + magpylib + MMR), system trade-off, thermal network."""

from __future__ import annotations

import math

import numpy as np

CHAPTERS = ("ch2",)
ORDER = 10

ALPHAS = (0.25, 0.5, 1.0, 2.0, 4.0)


def _lumped_kw(g, ps):
    return dict(remanence=g.remanence, magnet_length=g.magnet_length, pole_length=g.coil_length,
                magnet_radius=g.magnet_radius, gap_thickness=g.coil_thickness,
                resistivity=ps.value("copper_resistivity"), magnet_density=g.magnet_density)


def _mma(ctx, ps, dr):
    from dataclasses import replace

    from nanopos.actuator import coil, mma as lm
    from nanopos.actuator import magnetics as fe
    from nanopos.actuator.geometry import MMAGeometry
    from nanopos.actuator.ironfree import force_constant_ironfree
    from nanopos.actuator.plots import (fig_beta_map, fig_beta_scaling, fig_coil_length, fig_force_profile,
                                        fig_wire_tradeoff)
    from nanopos.actuator.profile import mma_design

    g = MMAGeometry.from_params(ps)
    d = mma_design(g, ps=ps, driver_ps=dr)
    c = d.curves
    P_rated, V_supply = dr.value("power_rating"), dr.value("supply_voltage_limit")
    th = {k: ps.value(k) for k in ("thesis_beta", "thesis_actuator_constant", "thesis_moving_mass",
                                   "thesis_resistance", "thesis_inductance")}
    kt_thesis = th["thesis_actuator_constant"] * math.sqrt(th["thesis_resistance"])
    common = (f"FE of the §2.3.1 geometry (scikit-fem, axisymmetric P2, linear iron mu_r="
              f"{g.iron_relative_permeability:g}): K_t(0) = {d.force_constant:.2f} N/A with "
              f"{d.turns_per_coil:.0f} turns/coil (25 AWG, assumed copper fill {d.copper_fill:g}), "
              f"R = {d.resistance:.2f} ohm. ")
    why_kt = ("The thesis' numbers imply K_t = 4.5 x sqrt(44.3) = %.1f N/A (and 17 N / 0.56 A = 30.4 N/A), "
              "which the stated geometry cannot give: even with the back iron removed the FE and magpylib give "
              "%.1f N/A for these turns, and the turns are pinned by the measured R = 44.3 ohm (%.0f turns/coil) "
              "and L = 133 mH (FE: %.1f mH at %.0f turns). K_t/sqrt(R) depends only on geometry and copper fill; "
              "4.5 N/sqrt(W) would need a fill of about %.2f, contradicting R. Most likely the thesis' Maxwell "
              "model used fewer turns or a different coil placement than stated (it notes a turns discrepancy "
              "itself, §2.4.1). See docs/thesis-notes.md (Chapter II section).")
    nfe_r = float(coil.turns_from_resistance(th["thesis_resistance"], d.wire_diameter, g.coil_inner_radius,
                                             g.coil_thickness, 2, ps.value("copper_resistivity")))
    kt_if = float(force_constant_ironfree(g, d.turns_per_coil, [0.0])[0])
    fill_needed = d.copper_fill * (th["thesis_actuator_constant"] / d.actuator_constant) ** 2
    why = why_kt % (kt_thesis, kt_if, nfe_r, d.inductance * 1e3, d.turns_per_coil, fill_needed)

    # the FE model and the K_t gap are explained once, in the actuator-constant note; the other
    # claims that inherit the gap refer to it (the report repeated it three times before)
    see_kt = "The K_t gap is explained once, in the note of ch2.mma.actuator_constant_n_per_sqrt_w."
    ctx.set("ch2.mma.actuator_constant_n_per_sqrt_w", d.actuator_constant, note=common + why)
    ctx.set("ch2.mma.beta_sqrt_hz", d.beta,
            note=f"beta = K_t/sqrt(R m_a) with m_a = {d.moving_mass*1e3:.1f} g (magnet only). " + see_kt,
            reconciled={"value": th["thesis_actuator_constant"] / math.sqrt(
                th["thesis_moving_mass"]), "hypothesis": "thesis' own K_t/sqrt(R) = 4.5 N/sqrt(W) and m_a = 106 g "
                "(Eq. 2.7 applied to the Table 2.1 numbers: internally consistent)"})
    ctx.set("ch2.mma.moving_mass_g", d.moving_mass * 1e3,
            note=(f"Eq. (2.5): pi r_m^2 l_m x {g.magnet_density:g} kg/m^3 (NdFeB 7.4-7.6 g/cm^3) = "
                  f"{d.moving_mass*1e3:.1f} g. 106 g would need {th['thesis_moving_mass']/g.magnet_volume/1e3:.2f} "
                  "g/cm^3, denser than any NdFeB grade, so the thesis' figure must include the carbon-fibre shaft "
                  "and aluminium collars of the mover (§2.3.1), which are not dimensioned."))
    ctx.set("ch2.mma.resistance_ohm", d.resistance,
            note=(f"coil model: {d.turns_per_coil:.0f} turns/coil x 2 coils, mean turn 2 pi x "
                  f"{(g.coil_inner_radius + g.coil_thickness/2)*1e3:.1f} mm, 0.455 mm copper at 1.72e-8 ohm m; "
                  f"depends on the assumed copper fill {d.copper_fill:g}."))
    ctx.set("ch2.mma.max_current_a", d.max_current,
            note=(f"i_max = min(sqrt({P_rated:g} W / R), {V_supply:g} V / R) = "
                  f"min({math.sqrt(P_rated/d.resistance):.3f}, "
                  f"{V_supply/d.resistance:.3f}) A: the {V_supply:g} V supply, not the {P_rated:g} W rating, limits "
                  f"the current (at {P_rated:g} W the coil would need {d.max_voltage_at_power:.1f} V)."))
    ctx.set("ch2.mma.electrical_time_constant_ms", d.electrical_time_constant * 1e3,
            note=(f"tau = L/R with L = {d.inductance*1e3:.1f} mH from the FE field energy at 1 A (no eddy currents "
                  f"in the aluminium bobbin) and R = {d.resistance:.2f} ohm."))
    ctx.set("ch2.mma.force_at_20w_n", d.force_at_max_current,
            note=(f"K_t(0) x i_max = {d.force_constant:.2f} x {d.max_current:.3f} A (the 25 V-limited current, "
                  f"{d.max_current**2*d.resistance:.1f} W); at a full 20 W it would be "
                  f"{d.force_at_power_limit:.1f} N. The thesis' 17 N is likewise K_t x 0.56 A (= 4.5 N/sqrt(W) x "
                  f"sqrt(13.9 W)), not 4.5 x sqrt(20 W) = 20.1 N. " + see_kt),
            reconciled={"value": kt_thesis * V_supply / th["thesis_resistance"],
                        "hypothesis": "thesis K_t = 4.5 x sqrt(44.3) N/A at the 25 V-limited current 25/44.3 A"})
    ctx.set("ch2.mma.force_nonuniformity_pct", d.nonuniformity * 100,
            note=(f"(K_t(0) - min K_t over +/-5 mm)/K_t(0) from the FE reciprocity curve "
                  f"({d.force_constant:.2f} -> {d.force_constant_min:.2f} N/A)."))

    # beta scaling: lumped (Eq. 2.6 exact) and FE (scaled geometry, same wire and fill)
    kw = _lumped_kw(g, ps)
    spread = lm.beta_scaling_spread(ALPHAS, **kw)
    fe_b = []
    fe_pts = ([], [])
    for a in (0.5, 1.0, 2.0):
        ga = g.scaled(a)
        Na = float(coil.coil_turns(d.wire_diameter, ga.coil_thickness, ga.coil_length, d.copper_fill))
        Ra = float(coil.coil_resistance(Na, d.wire_diameter, ga.coil_inner_radius, ga.coil_thickness, 2,
                                        ps.value("copper_resistivity")))
        kta = float(fe.coil_solve(ga, Na, x=[0.0]).force_constant[0])
        fe_b.append(kta / math.sqrt(Ra * ga.magnet_mass))
        fe_pts[0].append(math.sqrt(ga.magnet_mass))
        fe_pts[1].append(kta / math.sqrt(Ra))
    fe_spread = (max(fe_b) - min(fe_b)) / np.mean(fe_b)
    ctx.set("ch2.mma.beta_scaling_spread", spread,
            note=(f"lumped Eqs. (2.1)-(2.5) composed step by step for alpha in {ALPHAS}; the FE solve of the "
                  f"scaled thesis geometry (alpha = 0.5, 1, 2, same wire and fill) gives a spread of "
                  f"{fe_spread:.1e}."))
    ma = [float(lm.moving_mass(g.magnet_density, g.magnet_radius, g.magnet_length, a)) for a in ALPHAS]
    bl = float(lm.beta_closed_form(**kw))
    ac = [bl * math.sqrt(m) for m in ma]
    ctx.figure("ch2", "fig2_5_beta_scaling",
               fig_beta_scaling(ALPHAS, ac, np.sqrt(ma), bl, (fe_pts[0], fe_pts[1], float(np.mean(fe_b))),
                                th["thesis_beta"]),
               "Fig. 2.5 analog: actuator constant vs sqrt(moving mass) under geometric scaling; lumped model "
               "(pi/4 fill, no leakage) and FE of the scaled thesis design (fill 0.63) both lie on straight lines "
               "through the origin: beta is scale invariant. The thesis' beta = 14 line is shown for comparison.",
               claims=["ch2.mma.beta_scaling_spread"])
    r = np.linspace(4e-3, 25e-3, 60)
    t = np.linspace(3e-3, 25e-3, 60)
    opt = lm.optimise_proportions(stroke=ps.value("stroke"), coil_separation=g.coil_separation,
                                  magnet_length=g.magnet_length)
    B = lm.beta_map(r, t, g.magnet_length, g.coil_length, g.remanence, ps.value("copper_resistivity"),
                    g.magnet_density)
    from nanopos.actuator.profile import beta_map_fe, optimise_proportions_fe

    ofe = optimise_proportions_fe(g, stroke=ps.value("stroke"), ps=ps)

    rf = np.linspace(6e-3, 20e-3, 5)
    tf = np.linspace(5e-3, 25e-3, 5)
    Bf = beta_map_fe(rf, tf, g, ps=ps)
    jf = np.unravel_index(np.argmax(Bf), Bf.shape)
    ctx.figure("ch2", "fig2_6_beta_map",
               fig_beta_map(r, t, B, (g.magnet_radius, g.coil_thickness), (opt.magnet_radius, opt.coil_thickness),
                            fe=(rf, tf, Bf)),
               f"Fig. 2.6 analog: lumped beta (Eq. 2.6, fill pi/4) over magnet radius and coil thickness for "
               f"l_m = 25.4 mm, l_c = 26 mm. Triangle: optimum under Eq. (2.11) and the 36.8 mm radial size "
               f"(r_m = {opt.magnet_radius*1e3:.1f} mm, t_c = {opt.coil_thickness*1e3:.1f} mm, l_c = "
               f"{opt.coil_length*1e3:.1f} mm, beta = {opt.beta:.1f}). The lumped model ignores leakage and "
               f"overestimates beta about 1.8x against the FE. Right: FE beta on a 5 x 5 grid (max {Bf.max():.1f} at "
               f"r_m = {rf[jf[1]]*1e3:.1f} mm, t_c = {tf[jf[0]]*1e3:.1f} mm; thesis design {d.beta:.1f}). FE optimum under Eq. (2.11) (r_m <= l_c - 2 Delta_0) and the radial "
               f"size: r_m = {ofe.magnet_radius*1e3:.1f} mm, t_c = {ofe.coil_thickness*1e3:.1f} mm, beta = "
               f"{ofe.beta:.1f} sqrt(Hz) ({(ofe.beta/ofe.beta_design - 1)*100:.0f} % above the thesis design).")
    # Fig. 2.7 analog: coil length sweep (back iron keeps its 1.5 mm overhang each end)
    lcs = np.array([16e-3, 20e-3, 23e-3, 26e-3, 29e-3, 32e-3])
    drops, acs = [], []
    for lc in lcs:
        gl = replace(g, coil_length=float(lc), back_iron_length=float(2 * lc + g.coil_separation + 3e-3))
        Nl = float(coil.coil_turns(d.wire_diameter, gl.coil_thickness, gl.coil_length, d.copper_fill))
        Rl = float(coil.coil_resistance(Nl, d.wire_diameter, gl.coil_inner_radius, gl.coil_thickness, 2,
                                        ps.value("copper_resistivity")))
        k = fe.coil_solve(gl, Nl, x=np.linspace(-5e-3, 5e-3, 21)).force_constant
        drops.append((k[10] - k.min()) / k[10] * 100)
        acs.append(k[10] / math.sqrt(Rl))
    ctx.figure("ch2", "fig2_7_coil_length", fig_coil_length(lcs, drops, acs),
               "Fig. 2.7 analog: FE drop of K_t at +/-5 mm and actuator constant vs coil length (back iron "
               "length 2 l_c + l_g + 3 mm). Longer coils are more uniform at a small cost in K_t/sqrt(R).")
    ctx.figure("ch2", "fig2_8_force_stroke",
               fig_force_profile(c["x_kt"], c["kt"], c["x_f0"], c["f0"],
                                 force_constant_ironfree(g, d.turns_per_coil, c["x_kt"])),
               f"Fig. 2.7/2.8 analog: left, K_t(x) by FE reciprocity with iron and iron-free (magpylib, must and "
               f"does match the FE at mu_r = 1); right, mover force at 0 A (magnet/back-iron force, "
               f"{d.reluctance_force_at_stroke:.2f} N at +5 mm, towards the centre) and at 1 A.")
    gauges = np.arange(20, 31)
    dia = coil.awg_diameter(gauges)
    tab = coil.wire_tradeoff(dia, g.coil_inner_radius, g.coil_thickness, g.coil_length, d.copper_fill, P_rated)
    ctx.figure("ch2", "fig2_9_wire_tradeoff",
               fig_wire_tradeoff(dia, tab["current"], tab["voltage"], V_supply, d.wire_diameter, gauges),
               "Fig. 2.9 analog: current and voltage needed for 20 W vs wire diameter (AWG labels) for the thesis "
               "winding window at fill 0.63. With 25 AWG the 25 V supply caps the current at 25 V / R.")
    return d, g


def _radial(ctx, g, d):
    from nanopos.actuator.magnetics import radial_stiffness_fe

    k = radial_stiffness_fe(g, "coarse")
    k_med = radial_stiffness_fe(g, "medium")
    ctx.set("ch2.mma.negative_stiffness_n_per_mm", abs(k) / 1e3,
            note=(f"k_r = {k/1e3:.3f} N/mm (destabilising) at i = 0 from the second-order energy perturbation "
                  f"with a Fourier-mode m = 1 scalar-potential FE (scikit-fem; medium mesh {k_med/1e3:.3f}). "
                  f"Independent 3-D check with magpylib-material-response (back iron in 24x2x10 cylinder-segment "
                  f"cells, magpylib-force): -1.70 N/mm (tests/design/test_radial.py, slow; "
                  f"`nanopos design mma --radial --radial-engine mmr`). The thesis' 1.3 N/mm (Maxwell) is "
                  f"{(1 - 1.3e3/abs(k))*100:.0f} % lower, the same direction and similar size as its K_t being "
                  f"{(1 - 4.5*math.sqrt(44.3)/d.force_constant)*100:.0f} % below ours: its FEA model evidently "
                  f"differed from the stated geometry (docs/thesis-notes.md (Chapter II section))."))


def _system(ctx, d, ps, dr):
    from nanopos.actuator import tradeoff as tr
    from nanopos.actuator.plots import fig_tradeoff

    m, s, f = ps.value("stage_mass"), ps.value("stroke"), ps.value("scan_frequency")
    P_rated = dr.value("power_rating")
    beta_th, ma_th = ps.value("thesis_beta"), ps.value("thesis_moving_mass")
    fn = float(tr.max_natural_frequency(d.beta, d.moving_mass, m, P_rated, s, f, P_rated))
    fn_th = float(tr.max_natural_frequency(beta_th, ma_th, m, P_rated, s, f, P_rated))
    ctx.set("ch2.system.max_natural_frequency_hz", fn,
            note=(f"Eq. (2.9) with the computed beta = {d.beta:.2f} sqrt(Hz) and m_a = {d.moving_mass*1e3:.1f} g, "
                  f"m = 42 g, 20 W, +/-5 mm, 10 Hz. With the thesis' beta = 14 and 106 g it gives {fn_th:.2f} Hz "
                  f"(thesis: 27 Hz; at the 25 V-limited 13.9 W it would be "
                  f"{float(tr.max_natural_frequency(beta_th, ma_th, m, 13.9, s, f, P_rated)):.1f} Hz)."),
            reconciled={"value": fn_th, "hypothesis": "thesis beta = 14 sqrt(Hz) and m_a = 106 g"})
    P = np.linspace(1.0, P_rated, 60)
    bs = [beta_th, d.beta]
    curves = [tr.max_natural_frequency(bs[0], ma_th, m, P, s, f, P_rated),
              tr.max_natural_frequency(bs[1], d.moving_mass, m, P, s, f, P_rated)]
    ctx.figure("ch2", "eq2_9_tradeoff", fig_tradeoff(bs, P, curves, (P_rated, fn_th)),
               "Eq. (2.9) trade-off: the highest natural frequency an MMA stage (42 g stage, +/-5 mm at 10 Hz) "
               "can have vs actuator power, for the thesis' beta (106 g) and the computed beta (96.5 g).")


def _thermal(ctx, ps, dr):
    from nanopos.actuator.plots import fig_thermal
    from nanopos.thermal import encoder_expansion, tms_run

    a = tms_run(True, ps=ps, driver_ps=dr)
    b = tms_run(False, ps=ps, driver_ps=dr)
    names = a["names"]
    ks, kb = names.index("stage"), names.index("bobbin")
    stage_tms = float(np.max(np.abs(a["rise"][ks])))
    stage_free = float(b["rise"][ks, -1])
    bob_free = float(b["rise"][kb, -1])
    basis = ("lumped 7-node network (coil, bobbin, housing+back iron, magnet, frame, stage, ice packs with latent "
             "heat), every conductance/capacity estimated from geometry and textbook values in "
             "params/thermal.toml (none fitted). ")
    h = tms_run(True, design_target="housing", ps=ps, driver_ps=dr)
    stage_h = float(np.max(np.abs(h["rise"][ks])))
    kh = names.index("housing")
    ctx.set("ch2.thermal.stage_rise_with_tms_c", stage_tms,
            note=basis + (f"Largest |stage rise| over 4 h at 20 W; the heat pipes are sized by the thesis' rule "
                          f"(steady-state bobbin at room temperature, §2.3.2), which needs the housing "
                          f"{float(a['rise'][kh, -1]):.1f} degC below room, and the frame coupling drags the stage "
                          f"below room too (final {float(a['rise'][ks, -1]):.2f} degC). Sizing the pipes for the "
                          f"housing at room temperature instead gives {stage_h:.2f} degC (reconciled); the thesis' "
                          f"'near room temperature' bobbin is evidently a few degC above it. Ice melted after 4 h: "
                          f"{float(a['melt'][-1])*100:.0f} %."),
            reconciled={"value": stage_h, "hypothesis": "heat pipes sized for the housing (not the bobbin) at "
                                                        "room temperature in steady state"})
    see_basis = "Thermal model as in the note of ch2.thermal.stage_rise_with_tms_c. "
    ctx.set("ch2.thermal.stage_rise_without_tms_c", stage_free,
            note=see_basis + ("Stage rise after 4 h. Lower than the thesis' ~10 degC: the estimated stage coupling "
                          "(flexure beams 0.08 W/K from a frame that convects to the room) is weak; the thesis "
                          "quotes FEA + measurement without giving its heat paths."))
    ctx.set("ch2.thermal.bobbin_rise_without_tms_c", bob_free,
            note=see_basis + ("Bobbin rise after 4 h (thesis: 'more than 50'). The estimate rests mainly on the assumed "
                          "combined convection+radiation coefficient 8 W/(m^2 K) over ~0.17 m^2 of housing and "
                          "frame; 50 degC would need about half that heat loss."))
    dl = float(encoder_expansion(10.0, ps.value("encoder_length"), ps.value("encoder_cte")))
    ctx.set("ch2.thermal.encoder_expansion_nm", dl * 1e9,
            note=(f"dL = alpha L dT with the RELM scale's nominal alpha = {ps.value('encoder_cte')*1e6:g} um/(m K), "
                  f"L = 10 mm, dT = 10 degC. The thesis' 60 nm implies 0.6 um/(m K), inside the datasheet band "
                  f"0.75 +/- 0.35."),
            reconciled={"value": 0.6e-6 * 10e-3 * 10 * 1e9, "hypothesis": "alpha = 0.6 um/(m K) (within the "
                                                                          "datasheet tolerance)"})
    ctx.figure("ch2", "fig2_18_thermal", fig_thermal(a["t"], a["rise"], b["rise"], names),
               "Fig. 2.18 analog: bobbin and stage temperature rise for 20 W over 4 h with and without the TMS "
               "(lumped network, parameters in thermal.toml).")


def produce(ctx) -> None:
    from nanopos import params

    ps = params.bundled("mma")
    dr = params.bundled("driver")
    d, g = _mma(ctx, ps, dr)
    _system(ctx, d, ps, dr)
    _thermal(ctx, params.bundled("thermal"), dr)
    _radial(ctx, g, d)
