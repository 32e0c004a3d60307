"""Physics-composed XY plant beside Eq. (5.2): G_yy at (0, 0) and (0, 5 mm), and the numbers that differ.

The plant of ``XYTwin(fidelity="physics")`` (:mod:`nanopos.plant.xy_physical`: the 13-stage XY
mechanism of nanopos.flexure with the Chapter IV parameters, two voice coils, the 1 A/V 1 kHz
current-mode amplifier, D = beta K with the system's beta) is put beside the identified plant of
the same system, Eq. (5.2) as printed, and the printed C_yy (Eq. 5.3) is closed around each.

The thesis prints no number for this comparison, so nothing here is a catalogued claim (the
catalogue's statuses compare a computed value with a thesis value and it has no computed-only
status): the numbers go into the figure caption and ``ctx.extra["xy_physics"]``, and are
explained in docs/thesis-notes.md ("Physics-composed XY plant vs Eq. (5.2)").  Everything is
computed from the system description; nothing is fitted or tuned.
"""

from __future__ import annotations

import math

import numpy as np

from nanopos.control import analysis as an
from nanopos.plant import compose
from nanopos.plant import xy_physical as XP
from nanopos.sim import xy_physics as XS
from nanopos.plotting import plot_bode
from nanopos.system import load_system

CHAPTERS = ("ch5",)
ORDER = 13
FIGURE = "xy_physics_gyy_vs_eq5_2"
F_MIN_HZ, F_MAX_HZ = 1.0, 1000.0
RATIO_AT_HZ = (5.0, 10.0, 50.0, 100.0, 250.0, 500.0)
POINTS = {"(0, 0)": (0.0, 0.0), "(0, 5 mm)": (0.0, 5e-3)}
BAND_HZ = (100.0, 200.0)


def _mode(r: complex) -> dict:
    w = abs(r)
    return {"f_hz": w / (2 * math.pi), "zeta": -r.real / w if w > 0 else 1.0}


def eq52_numbers(system=None) -> dict | None:
    """Eq. (5.2) (the system's identified Y plant) factor by factor: DC gain [m/V], its pole and zero
    pairs, real roots [Hz], the DC gain without the lowest zero/pole pair and lim w^2 |G| [m/V]."""
    spec = XP.eq52_spec(system)
    if spec is None:
        return None
    poles, zeros, real_p, real_z = [], [], [], []
    for facs, pairs, real in ((spec.den, poles, real_p), (spec.num, zeros, real_z)):
        for f in facs:
            for r in np.roots(np.asarray(f, float)):
                if r.imag > 1e-9:
                    pairs.append(_mode(complex(r)))
                elif abs(r.imag) <= 1e-9:
                    real.append(float(r.real / (2 * math.pi)))
    poles.sort(key=lambda d: d["f_hz"])
    zeros.sort(key=lambda d: d["f_hz"])
    P = compose.lti(load_system(system if system is not None else "xy").axis(1).plant, 1e-4, "ss")
    dc = float(np.real(an.freqresp(P, 0.0)))
    # the lowest zero pair and the pole pair above it (24.0 / 28.2 Hz): their factor at s = 0
    low = [f for f in spec.num if len(f) == 3 and f[2] > 0]
    lowz = min(low, key=lambda f: f[2])
    lowp = min((f for f in spec.den if len(f) == 3 and f[2] > lowz[2]), key=lambda f: f[2])
    pair_dc = lowz[2] / lowp[2]
    deg = sum(len(f) - 1 for f in spec.den) - sum(len(f) - 1 for f in spec.num)
    hf = abs(spec.gain) * spec.to_si if deg == 2 else None
    return {"dc_gain_m_per_v": dc, "poles": poles, "zeros": zeros, "real_poles_hz": real_p,
            "real_zeros_hz": real_z, "low_pair": {"zero": _mode(complex(np.roots(lowz)[0])),
                                                  "pole": _mode(complex(np.roots(lowp)[0])), "dc_factor": pair_dc},
            "dc_gain_without_low_pair_m_per_v": dc / pair_dc, "mass_line_m_per_v": hf}


def physics_numbers(system=None, point=(0.0, 0.0)) -> dict:
    """The composed G_yy at ``point``: DC gain, modes and zeros (minimal), mass line, in-band pairs.

    Parameters
    ----------
    system : str, Path or System, optional
        The XY system (default the bundled ``xy``).
    point : tuple of float
        Stage position (x, y) in m at which the mechanism is linearised (default (0, 0)).

    Returns
    -------
    dict
        JSON-ready numbers, units in the keys (e.g. ``dc_gain_m_per_v``, ``stiffness_n_per_m``,
        ``mass_line_mass_kg``; modes and zeros with ``f_hz``); the in-band pairs are those in
        :data:`BAND_HZ`.
    """
    ph = XP.XYPhysics(system)
    lin = ph.linearise(point)
    P = XP.siso(lin, 1, 1)
    pz = XP.pole_zero_structure(ph.system, point, 1, 1)
    g = ph.gain * ph.kt[1]
    lo, hi = BAND_HZ
    dominant = max(pz["modes"], key=lambda m: abs(m["residue"]))
    return {"point_m": list(map(float, point)), "dc_gain_m_per_v": float(np.real(an.freqresp(P, 0.0))),
            "dc_gain_formula_m_per_v": g * pz["compliance_m_per_n"], "first_mode": dominant,
            "lowest_mode": pz["modes"][0],
            "modes": pz["modes"], "zeros": pz["zeros"], "mass_line_m_per_v": g * pz["mass_line_per_kg"],
            "modes_in_band": [m for m in pz["modes"] if lo <= m["f_hz"] <= hi],
            "zeros_in_band": [z for z in pz["zeros"] if lo <= z["f_hz"] <= hi],
            "amplifier_pole_hz": float(ph.system.electronics["amplifier_bandwidth"]),
            "damping_beta_s": pz["damping_beta_s"], "stiffness_n_per_m": 1 / pz["compliance_m_per_n"],
            "mass_line_mass_kg": 1 / pz["mass_line_per_kg"]}


def _margins(P, C) -> dict:
    m = an.loop_margins(P * C)
    return {"phase_margin_deg": m.phase_margin_deg, "crossover_hz": m.gain_crossover_hz,
            "gain_margin_db": m.gain_margin_db, "phase_crossover_hz": m.phase_crossover_hz}


def comparison(system=None, boundary: bool = True) -> dict:
    """Composed G_yy at (0, 0) and (0, 5 mm) vs Eq. (5.2), the printed C_yy on each, the sampled MIMO
    loop's stability and where along the axes it is lost (``boundary``), and the X/Y asymmetry.

    Parameters
    ----------
    system : str, Path or System, optional
        The XY system (default the bundled ``xy``).
    boundary : bool
        Also search the stability boundary along +Y, -Y, +X, -X and +X+Y (default True).

    Returns
    -------
    dict
        JSON-ready numbers (``physics``, ``eq52``, margins, ``sampled_loop_radius``,
        ``magnitude_ratio_db``, ``stability_boundary_m`` [m], ``asymmetry``,
        ``cross_axis_dc_at_5_5mm``), units in the keys.
    """
    s = load_system(system if system is not None else "xy")
    ph = XP.XYPhysics(s)
    out = {"physics": {k: physics_numbers(s, p) for k, p in POINTS.items()}, "eq52": eq52_numbers(s)}
    C = compose.controller(s, 1)
    lin0 = ph.linearise((0.0, 0.0))
    P0 = XP.siso(lin0, 1, 1)
    out["physics_margins"] = _margins(P0, C)
    out["sampled_loop_radius"] = {k: XS.closed_loop_radius(s, p) for k, p in POINTS.items()}
    Pi = compose.identified_plant(s, 1)
    if Pi is not None:
        f = np.array(RATIO_AT_HZ)
        out["identified_margins"] = _margins(Pi, C)
        out["magnitude_ratio_db"] = {f"{x:g}_hz": float(v) for x, v in
                                     zip(f, 20 * np.log10(np.abs(an.freqresp(P0, f) / an.freqresp(Pi, f))))}
    if boundary:
        out["stability_boundary_m"] = {name: XS.stability_boundary(s, d) for name, d in
                                       (("+Y", (0, 1)), ("-Y", (0, -1)), ("+X", (1, 0)), ("-X", (-1, 0)),
                                        ("+X+Y", (1, 1)))}
    # X/Y asymmetry: each axis' own plant with the other axis at +-5 mm, and the static maps
    asym = {}
    for name, p, o in (("Gxx at (0, +5 mm)", (0, 5e-3), 0), ("Gyy at (+5 mm, 0)", (5e-3, 0), 1),
                       ("Gxx at (0, -5 mm)", (0, -5e-3), 0), ("Gyy at (-5 mm, 0)", (-5e-3, 0), 1),
                       ("Gxx at (+5 mm, 0)", (5e-3, 0), 0), ("Gyy at (0, +5 mm)", (0, 5e-3), 1)):
        pz = XP.pole_zero_structure(s, p, o, o)
        dom = max(pz["modes"], key=lambda m: abs(m["residue"]))
        asym[name] = {"first_mode_hz": dom["f_hz"], "compliance_m_per_n": pz["compliance_m_per_n"],
                      "modes_hz": [m["f_hz"] for m in pz["modes"]]}
    out["asymmetry"] = asym
    lin55 = ph.linearise((5e-3, 5e-3))
    comp = np.linalg.inv(lin55.stiffness)
    out["cross_axis_dc_at_5_5mm"] = float(abs(comp[0, 1] / comp[1, 1]))
    return out


def _caption(cmp: dict) -> str:
    p0, p5, e = cmp["physics"]["(0, 0)"], cmp["physics"]["(0, 5 mm)"], cmp["eq52"]
    f1, fe = p0["first_mode"], e["poles"][0]
    zb = ", ".join(f"{z['f_hz']:.1f}" for z in p0["zeros_in_band"]) or "none"
    pb = ", ".join(f"{m['f_hz']:.1f}" for m in p0["modes_in_band"]) or "none"
    eb = [(d["f_hz"], kind) for kind, lst in (("pole", e["poles"]), ("zero", e["zeros"])) for d in lst
          if BAND_HZ[0] <= d["f_hz"] <= BAND_HZ[1] + 5]
    ebt = ", ".join(f"{kind} {f:.2f}" for f, kind in sorted(eb)) or "none"
    m5 = ", ".join(f"{m['f_hz']:.1f}" for m in p5["modes_in_band"])
    mp, mi = cmp["physics_margins"], cmp.get("identified_margins", {})
    rad = cmp["sampled_loop_radius"]
    bnd = cmp.get("stability_boundary_m", {})
    low = e["low_pair"]
    ratio = "/".join(f"{v:+.2f}" for v in cmp.get("magnitude_ratio_db", {}).values())
    btxt = ("; sampled loop with C_yy on both axes unstable beyond " + ", ".join(
        f"{k} {v * 1e3:.2f} mm" for k, v in bnd.items() if math.isfinite(v))) if bnd else ""
    return (
        "XY plant composed from the physics (XYTwin fidelity 'physics': 13-stage XY mechanism of nanopos.flexure, "
        f"T = 0.63 mm, D = β K with β = {p0['damping_beta_s']:g} s (system default), K_t = 11.12 N/A, 1 A/V "
        f"{p0['amplifier_pole_hz']:g} Hz current drive), G_yy at (0, 0) and at (0, 5 mm), beside Eq. (5.2) as printed; "
        "computed, not fitted, and not a thesis claim (see docs/thesis-notes.md). "
        f"DC gain: physics {p0['dc_gain_m_per_v'] * 1e6:.1f} µm/V (G K_t/k, "
        f"k = {p0['stiffness_n_per_m'] * 1e-3:.2f} N/mm) "
        f"vs {e['dc_gain_m_per_v'] * 1e6:.1f} µm/V; Eq. (5.2) without its {low['zero']['f_hz']:.2f}/"
        f"{low['pole']['f_hz']:.2f} Hz zero/pole pair (factor {low['dc_factor']:.3f} at DC) "
        f"{e['dc_gain_without_low_pair_m_per_v'] * 1e6:.1f} µm/V. Mass line ω²|G|: physics "
        f"{p0['mass_line_m_per_v']:.2f} m/V (m = {p0['mass_line_mass_kg']:.3f} kg) vs "
        f"{e['mass_line_m_per_v']:.2f} m/V. "
        f"First resonance: physics {f1['f_hz']:.2f} Hz ζ {f1['zeta']:.4f} vs Eq. (5.2) {fe['f_hz']:.2f} Hz ζ "
        f"{fe['zeta']:.4f}. 100-200 Hz at (0, 0): physics zero {zb} / pole {pb} Hz; Eq. (5.2): {ebt} Hz. "
        f"At (0, 5 mm) G_yy gains small pairs at {m5} Hz. |G_phys/G_5.2| at "
        + "/".join(f"{x:g}" for x in RATIO_AT_HZ) + f" Hz: {ratio} dB. Printed C_yy: on the physics PM "
        f"{mp['phase_margin_deg']:.1f}° at {mp['crossover_hz']:.1f} Hz, GM {mp['gain_margin_db']:.1f} dB at "
        f"{mp['phase_crossover_hz']:.0f} Hz; on Eq. (5.2) PM {mi.get('phase_margin_deg', float('nan')):.1f}° at "
        f"{mi.get('crossover_hz', float('nan')):.1f} Hz, GM {mi.get('gain_margin_db', float('nan')):.1f} dB. "
        f"Sampled MIMO loop spectral radius {rad['(0, 0)'][0]:.5f} at (0, 0), {rad['(0, 5 mm)'][0]:.5f} "
        f"({rad['(0, 5 mm)'][1]:.0f} Hz) at (0, 5 mm){btxt}.")


def produce(ctx) -> None:
    if not ctx.wants("ch5"):
        return
    s = load_system("xy")
    cmp = comparison(s)
    ctx.extra["xy_physics"] = cmp
    ph = XP.XYPhysics(s)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 7.6))
    gs = fig.add_gridspec(3, 1, height_ratios=(1.0, 0.8, 0.8), hspace=0.35)
    am = fig.add_subplot(gs[0])
    ap = fig.add_subplot(gs[1], sharex=am)
    az = fig.add_subplot(gs[2])
    am.set_title("XY: physics-composed G_yy vs Eq. (5.2), command [V] to Y position")
    for ax in (am, ap):
        ax.set_xscale("log")
        ax.grid(True, which="both", alpha=0.3)
    ap.set_ylabel("phase [deg]")
    ap.set_xlabel("frequency [Hz]")
    f = np.logspace(math.log10(F_MIN_HZ), math.log10(F_MAX_HZ), 12000)
    fz = np.linspace(100.0, 220.0, 6000)
    Pi = compose.identified_plant(s, 1)
    curves = [(XP.siso(ph.linearise(p), 1, 1), f"physics at {name}", col, "-", 0.9)
              for (name, p), col in zip(POINTS.items(), ("C0", "C2"))]
    curves.append((Pi, "Eq. (5.2) as printed", "C1", "--", 1.1))
    for P, lab, col, ls, lw in curves:
        plot_bode(am, ap, an.freqresp(P, f), f, label=lab, scale=1e6, color=col, ls=ls, lw=lw)
        az.plot(fz, 20 * np.log10(np.abs(an.freqresp(P, fz)) * 1e6), color=col, ls=ls, lw=lw, label=lab)
    az.set_xlabel("frequency [Hz] (linear, 100-220 Hz)")
    az.set_ylabel("magnitude [dB re 1 µm/V]")
    az.grid(True, alpha=0.3)
    az.set_xlim(100.0, 220.0)
    az.legend(fontsize=7, loc="upper right")
    am.set_ylabel("magnitude [dB re 1 µm/V]")
    p0, e = cmp["physics"]["(0, 0)"], cmp["eq52"]
    f1, fe = p0["first_mode"]["f_hz"], e["poles"][0]["f_hz"]
    for fx, col, ls, lab in ((f1, "C0", ":", f"physics 1st mode {f1:.2f} Hz"),
                             (fe, "C1", ":", f"Eq. (5.2) 1st pole {fe:.2f} Hz")):
        for ax in (am, ap):
            ax.axvline(fx, color=col, ls=ls, lw=0.8, alpha=0.8, label=lab if ax is am else None)
    am.axvspan(*BAND_HZ, color="0.5", alpha=0.08, label="100-200 Hz")
    am.legend(fontsize=7, loc="lower left")
    am.set_ylim(-40, 100)
    mp, mi = cmp["physics_margins"], cmp.get("identified_margins", {})
    ap.set_title(f"printed C_yy: physics PM {mp['phase_margin_deg']:.1f}°/GM {mp['gain_margin_db']:.1f} dB @ "
                 f"{mp['crossover_hz']:.0f} Hz;  Eq. (5.2) PM {mi.get('phase_margin_deg', float('nan')):.1f}°/GM "
                 f"{mi.get('gain_margin_db', float('nan')):.1f} dB @ {mi.get('crossover_hz', float('nan')):.0f} Hz",
                 fontsize=8)
    ap.set_xlim(F_MIN_HZ, F_MAX_HZ)
    ctx.figure("ch5", FIGURE, fig, _caption(cmp))
