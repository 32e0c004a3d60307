"""Physics-composed single-axis plant beside Eq. (3.1): Bode overlay and the numbers that differ.

The plant composed from the system description (:func:`nanopos.plant.compose.physics_plant`:
5 V/V 10 kHz voltage-mode amplifier, coil R, L with back-EMF K_e = K_t, lumped stage + magnet
mass on the bearing stiffness, no structural damping) is put beside the identified plant of
the same system (Eq. (3.1) as printed, :func:`nanopos.plant.compose.identified_plant`), and the
printed controller C(s) (Eq. 3.2) is closed around each.

The thesis prints no number for this comparison, so nothing here is a catalogued claim (the
catalogue's statuses compare a computed value with a thesis value): the numbers go into the
figure caption and ``ctx.extra["system_plant"]``, and are explained in docs/thesis-notes.md
("Physics-composed single-axis plant vs Eq. (3.1)").  Everything is computed from the system
description; nothing is fitted or tuned.
"""

from __future__ import annotations

import math

import control
import numpy as np

from nanopos.control import analysis as an
from nanopos.plant import compose
from nanopos.plotting import bode_figure, plot_bode
from nanopos.system import load_system

CHAPTERS = ("ch3",)
ORDER = 12
FIGURE = "system_plant_vs_eq3_1"
F_MIN_HZ, F_MAX_HZ = 1.0, 1000.0
RATIO_AT_HZ = (10.0, 50.0, 240.0, 1000.0)  # |P_phys / P_3.1| read here (240 Hz: the reported crossover)


def _mode(p: complex) -> dict:
    """Natural frequency [Hz] and damping ratio of a root (pair)."""
    w = abs(p)
    return {"f_hz": w / (2 * math.pi), "zeta": -p.real / w if w > 0 else 1.0}


def _split(roots, below_rad_s: float = math.inf) -> tuple[list[dict], list[float]]:
    """Complex pairs (upper half, by frequency) as modes and real roots [Hz], both below a bound."""
    roots = np.asarray(roots, complex)
    pairs = sorted((r for r in roots if r.imag > 1e-9 and abs(r) < below_rad_s), key=abs)
    real = sorted(abs(r.real) for r in roots if abs(r.imag) <= 1e-9 and abs(r) < below_rad_s)
    return [_mode(r) for r in pairs], [x / (2 * math.pi) for x in real]


def lowfreq_coefficients(P, order: int = 3) -> list[float]:
    """a_1..a_order of P(0)/P(s) = 1 + a_1 s + a_2 s^2 + ... (power series at s = 0) [s^k].

    For the lumped voltage-mode plant (amplifier aside) a_1 = L/R + K_t^2/(R k), a_2 = M/k and
    a_3 = L M/(R k): a way to read any plant through that third-order structure.

    Parameters
    ----------
    P : control.LTI
        A SISO continuous plant with P(0) finite and non-zero.
    order : int
        Number of coefficients (default 3).

    Returns
    -------
    list of float
        a_1 .. a_order, a_k in s^k.
    """
    tf = control.tf(P)
    num = np.ravel(tf.num[0][0])[::-1].astype(float)   # ascending powers
    den = np.ravel(tf.den[0][0])[::-1].astype(float)
    num = np.pad(num, (0, max(0, order + 1 - num.size)))
    den = np.pad(den, (0, max(0, order + 1 - den.size)))
    q = np.zeros(order + 1)                             # den/num as a power series
    for k in range(order + 1):
        q[k] = (den[k] - sum(num[k - j] * q[j] for j in range(k) if k - j < num.size)) / num[0]
    return [float(x / q[0]) for x in q[1:]]


def _margins(P, C) -> dict:
    m = an.loop_margins(P * C)
    return {"phase_margin_deg": m.phase_margin_deg, "crossover_hz": m.gain_crossover_hz,
            "gain_margin_db": m.gain_margin_db, "phase_crossover_hz": m.phase_crossover_hz,
            "crossovers_hz": [float(x) for x in m.gain_crossovers_hz]}


def physics_numbers(system=None, axis: int | str = 0) -> dict:
    """The physics-composed plant's numbers for one axis of ``system`` (a :class:`System`,
    a name or a file; default the bundled single axis), all computed from its description.

    ``dc_gain_m_per_v``: of the composed plant; ``dc_gain_formula_m_per_v``: G_a K_t c^T K^-1 b / R
    (voltage mode; no /R in current mode).  ``suspension_mode``: the lowest complex pole pair of
    the composed plant (coil and mechanics coupled by the back-EMF); ``electrical_poles_hz``: its
    real poles below the amplifier band.  The uncoupled references: ``mechanical_hz`` =
    sqrt(K/M) (lowest undamped mode of the suspension alone), ``quasi_static_zeta`` = that mode's
    damping with the coil's back-EMF damping K_t^2/R added (inductance neglected) and
    ``coil_pole_hz`` = R/(2 pi L).

    Parameters
    ----------
    system : str, Path or System, optional
        The system (default the bundled ``single-axis``).
    axis : int or str
        Axis index or name (default 0).

    Returns
    -------
    dict
        JSON-ready numbers, units in the keys (e.g. ``dc_gain_m_per_v``, ``mechanical_hz``).
    """
    s = load_system(system if system is not None else "single-axis")
    a = s.axis(axis)
    P = compose.physics_plant(s, axis)
    M, D, K, b, c = compose.mechanics(s, axis)
    kt, R, L = a.actuator["force_constant"], a.actuator["resistance"], a.actuator["inductance"]
    G, wa = s.electronics["amplifier_gain"], 2 * math.pi * s.electronics["amplifier_bandwidth"]
    voltage = s.amplifier_mode == "voltage"
    # lowest undamped mode of the suspension alone, mass-normalised
    lam, phi = np.linalg.eig(np.linalg.solve(M, K))
    j = int(np.argmin(lam.real))
    v = np.real(phi[:, j])
    v = v / math.sqrt(float(v @ M @ v))
    w0 = math.sqrt(float(lam[j].real))
    c_emf = kt ** 2 / R if voltage else 0.0
    d_modal = float(v @ D @ v) + c_emf * float(v @ b) ** 2
    dc_formula = G * kt * float(c @ np.linalg.solve(K, b)) / (R if voltage else 1.0)
    # lim s^3 P(s) below the amplifier band: G_a K_t c^T M^-1 b / L (voltage mode, 1/s^3 roll-off)
    hf = G * kt * float(c @ np.linalg.solve(M, b)) / L if voltage else None
    modes, real = _split(P.poles(), 0.5 * wa)
    return {
        "system": s.name, "amplifier_mode": s.amplifier_mode,
        "dc_gain_m_per_v": float(np.real(an.freqresp(P, 0.0))),
        "dc_gain_formula_m_per_v": dc_formula,
        "suspension_mode": modes[0] if modes else None,
        "other_modes": modes[1:],
        "electrical_poles_hz": real,
        "hf_constant_m_per_v_s3": hf,
        "mechanical_hz": w0 / (2 * math.pi),
        "quasi_static_zeta": d_modal / (2 * w0),
        "back_emf_damping_n_s_per_m": c_emf,
        "coil_pole_hz": R / L / (2 * math.pi) if voltage else None,
        "moving_mass_kg": float(M.sum()) if M.shape == (1, 1) else None,
        "stiffness_n_per_m": float(K.sum()) if K.shape == (1, 1) else None,
        "inputs": {"amplifier_gain": G, "amplifier_bandwidth_hz": wa / (2 * math.pi), "resistance_ohm": R,
                   "inductance_h": L, "force_constant_n_per_a": kt, "flexure": a.flexure.kind},
    }


def comparison(system=None, axis: int | str = 0) -> dict:
    """Physics-composed plant vs the system's identified plant (Eq. 3.1 for the thesis stage), and
    the margins of the system's controller (Eq. 3.2) on each.

    Parameters
    ----------
    system : str, Path or System, optional
        The system (default the bundled ``single-axis``).
    axis : int or str
        Axis index or name (default 0).

    Returns
    -------
    dict
        ``physics`` (:func:`physics_numbers` plus ``lowfreq_coefficients``) and
        ``physics_margins``; where the system has an identified plant also ``identified``,
        ``identified_margins`` and ``magnitude_ratio_db``.
    """
    s = load_system(system if system is not None else "single-axis")
    phys = physics_numbers(s, axis)
    Pp, C = compose.physics_plant(s, axis), compose.controller(s, axis)
    phys["lowfreq_coefficients"] = lowfreq_coefficients(Pp)
    out = {"physics": phys, "physics_margins": _margins(Pp, C)}
    Pi = compose.identified_plant(s, axis)
    if Pi is None:
        return out
    pmodes, preal = _split(Pi.poles())
    zmodes, _ = _split(Pi.zeros())
    f = np.array(RATIO_AT_HZ)
    ratio = 20 * np.log10(np.abs(an.freqresp(Pp, f) / an.freqresp(Pi, f)))
    tf = compose.identified_plant(s, axis, form="tf")
    num, den = np.trim_zeros(np.ravel(tf.num[0][0]), "f"), np.trim_zeros(np.ravel(tf.den[0][0]), "f")
    hf = float(num[0] / den[0]) if len(den) - len(num) == 3 else None
    out.update({
        "identified": {"dc_gain_m_per_v": float(np.real(an.freqresp(Pi, 0.0))),
                       "first_mode": pmodes[0] if pmodes else None,
                       "pole_modes": pmodes, "zero_modes": zmodes, "real_poles_hz": preal,
                       "hf_constant_m_per_v_s3": hf, "lowfreq_coefficients": lowfreq_coefficients(Pi)},
        "identified_margins": _margins(Pi, C),
        "magnitude_ratio_db": {f"{x:g}_hz": float(r) for x, r in zip(f, ratio)},
    })
    return out


def _caption(cmp: dict) -> str:
    p, i, mp, mi = cmp["physics"], cmp["identified"], cmp["physics_margins"], cmp["identified_margins"]
    sp, fi = p["suspension_mode"], i["first_mode"]
    hi = i["pole_modes"][1] if len(i["pole_modes"]) > 1 else None
    zi = i["zero_modes"][0] if i["zero_modes"] else None
    ep = ", ".join(f"{x:.2f} Hz" for x in p["electrical_poles_hz"]) or "none"
    sec = (f"Eq. (3.1)'s secondary-stage pair (zero {zi['f_hz']:.2f} Hz ζ {zi['zeta']:.4f}, pole {hi['f_hz']:.2f} Hz "
           f"ζ {hi['zeta']:.4f}) has no counterpart in the lumped one-mass physics. ") if hi and zi else ""
    q = p["inputs"]
    hf_txt = ""
    if p["hf_constant_m_per_v_s3"] and i["hf_constant_m_per_v_s3"]:
        hf_txt = (f" (high-frequency gain lim s³P: G_a K_t/(L M) = {p['hf_constant_m_per_v_s3']:.0f} vs "
                  f"{i['hf_constant_m_per_v_s3']:.0f} m/(V s³), ratio "
                  f"{p['hf_constant_m_per_v_s3'] / i['hf_constant_m_per_v_s3']:.3f})")
    mech = (f"{p['moving_mass_kg'] * 1e3:.0f} g on {p['stiffness_n_per_m'] * 1e-3:.2f} N/mm"
            if p["moving_mass_kg"] is not None else f"{q['flexure']} flexure")
    return (
        f"Physics-composed single-axis plant (compose.physics_plant: {q['amplifier_gain']:g} V/V "
        f"{q['amplifier_bandwidth_hz'] * 1e-3:g} kHz {p['amplifier_mode']} amplifier, R = {q['resistance_ohm']:g} Ω, "
        f"L = {q['inductance_h'] * 1e3:g} mH, K_e = K_t = {q['force_constant_n_per_a']:g} N/A, {mech}) beside "
        "Eq. (3.1) as printed; computed, not fitted, and not a thesis claim (the thesis prints no number for this "
        "comparison; see docs/thesis-notes.md). "
        f"DC gain G_a K_t/(R k) = {p['dc_gain_m_per_v'] * 1e3:.4f} mm/V vs {i['dc_gain_m_per_v'] * 1e3:.4f} mm/V. "
        f"Suspension mode: coupled physics {sp['f_hz']:.2f} Hz ζ {sp['zeta']:.3f} (uncoupled sqrt(k/M) "
        f"{p['mechanical_hz']:.2f} Hz with back-EMF damping K_t²/R = {p['back_emf_damping_n_s_per_m']:.2f} N s/m: "
        f"ζ {p['quasi_static_zeta']:.3f}) vs Eq. (3.1) {fi['f_hz']:.2f} Hz ζ {fi['zeta']:.3f}. "
        f"Electrical pole: coupled physics {ep} (R/L = {p['coil_pole_hz'] * 2 * math.pi:.1f} rad/s = "
        f"{p['coil_pole_hz']:.2f} Hz uncoupled) vs Eq. (3.1) {i['real_poles_hz'][0] * 2 * math.pi:.1f} rad/s = "
        f"{i['real_poles_hz'][0]:.2f} Hz. {sec}"
        "|P_phys/P_3.1| at " + "/".join(f"{x:g}" for x in RATIO_AT_HZ) + " Hz: "
        + "/".join(f"{v:+.2f}" for v in cmp["magnitude_ratio_db"].values()) + " dB" + hf_txt
        + ". Printed C(s) (Eq. 3.2): on the physics plant PM "
        f"{mp['phase_margin_deg']:.1f}° at {mp['crossover_hz']:.0f} Hz, GM {mp['gain_margin_db']:.1f} dB at "
        f"{mp['phase_crossover_hz']:.0f} Hz; on Eq. (3.1) PM {mi['phase_margin_deg']:.1f}° at "
        f"{mi['crossover_hz']:.0f} Hz, GM {mi['gain_margin_db']:.1f} dB at {mi['phase_crossover_hz']:.0f} Hz.")


def produce(ctx) -> None:
    if not ctx.wants("ch3"):
        return
    s = load_system("single-axis")
    cmp = comparison(s)
    ctx.extra["system_plant"] = cmp
    Pp, Pi = compose.physics_plant(s), compose.identified_plant(s)
    f = np.logspace(math.log10(F_MIN_HZ), math.log10(F_MAX_HZ), 2000)
    p, i = cmp["physics"], cmp["identified"]
    fig, am, ap = bode_figure("Single axis: physics-composed plant vs Eq. (3.1), command [V] to position",
                              figsize=(7.0, 5.6))
    plot_bode(am, ap, an.freqresp(Pp, f), f, label="physics (system description)", scale=1e6, color="C0")
    plot_bode(am, ap, an.freqresp(Pi, f), f, label="Eq. (3.1) as printed", scale=1e6, color="C1", ls="--")
    am.set_ylabel("magnitude [dB re 1 µm/V]")
    marks = [(p["suspension_mode"]["f_hz"], "C0", ":", f"physics pair {p['suspension_mode']['f_hz']:.1f} Hz"),
             (p["electrical_poles_hz"][0], "C0", "-.", f"physics real pole {p['electrical_poles_hz'][0]:.1f} Hz"),
             (i["first_mode"]["f_hz"], "C1", ":", f"Eq. (3.1) pair {i['first_mode']['f_hz']:.1f} Hz"),
             (i["real_poles_hz"][0], "C1", "-.", f"Eq. (3.1) real pole {i['real_poles_hz'][0]:.1f} Hz")]
    for fx, col, ls, lab in marks:
        for ax in (am, ap):
            ax.axvline(fx, color=col, ls=ls, lw=0.9, alpha=0.8, label=lab if ax is am else None)
    if len(i["pole_modes"]) > 1 and i["zero_modes"]:
        zf, pf = i["zero_modes"][0]["f_hz"], i["pole_modes"][1]["f_hz"]
        am.axvspan(zf, pf, color="C1", alpha=0.12, label=f"Eq. (3.1) secondary pair {zf:.0f}/{pf:.0f} Hz")
    am.legend(fontsize=7, loc="lower left")
    mp, mi = cmp["physics_margins"], cmp["identified_margins"]
    ap.set_title(f"printed C(s): physics PM {mp['phase_margin_deg']:.1f}°/GM {mp['gain_margin_db']:.1f} dB "
                 f"@ {mp['crossover_hz']:.0f} Hz;  Eq. (3.1) PM {mi['phase_margin_deg']:.1f}°/GM "
                 f"{mi['gain_margin_db']:.1f} dB @ {mi['crossover_hz']:.0f} Hz", fontsize=8)
    ap.set_xlim(F_MIN_HZ, F_MAX_HZ)
    ctx.figure("ch3", FIGURE, fig, _caption(cmp))
