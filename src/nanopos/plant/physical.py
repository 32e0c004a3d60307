"""Physical plant models for the digital twin (continuous time, SI units).

Single axis (Chapters II-III), voltage-mode drive::

    amplifier   dV_a/dt = w_a (G_a u - V_a)                       (Appendix B, 5 V/V, 10 kHz)
    coil        L di/dt + M_b di_b/dt = V_a - R i - K_e(x) v      (R = 44.3 ohm, L = 133 mH, §2.4.1)
    bobbin      L_b di_b/dt + M_b di/dt = -R_b i_b - K_b v        (aluminium shorted turn, Fig. 2.20)
    force       F = K_t(x) i + K_b i_b + F_r(x)                    (Fig. 2.8: Lorentz + reluctance)
    stage       M x'' = F - c x' - 2 k2 (x - s)                    (stage + magnet, rigid shaft)
    secondary   2 m s'' = -2 k1 s + 2 k2 (x - s) - c_s s'          (DP secondary stages in phase, Fig. 3.2b/c)
    out-of-plane modes (Fig. 3.2d/e) q_j'' + 2 z w_j q_j' + w_j^2 q_j = F / M, read with a small
    coupling eps into the encoder:  y = x + eps (q_110 + q_153).

K_t(x) = K_t0 (1 + d(x)) with d(x) = a1 x + a2 x^2: a drop of 9 % at one stroke end
(Table 2.1) and 5.4 % at the other (asymmetric, §2.3.1 item 5); K_e(x) = K_t(x).  The
reluctance force F_r(x) = -k_r x + F_a (x/D)^2 (0.8 N towards the centre at 5 mm); its
linear part -k_r x belongs to the total stiffness.  The nonlinear parts enter the
sampled-data engine as extra force/voltage inputs, so the linear limit is exactly the
state-space model returned here.

Parameters: R, L, K_t (= 4.5 N/sqrt(W) x sqrt(R), Table 2.1) and the drive are fixed by
the thesis.  The mechanical parameters (M, c, k, the secondary-stage zero/pole, c_s) and the
effective inductance are *identified* by least squares against the measured P(s), Eq.
(3.1), because the design values (m + m_a = 148 g, 3.43 N/mm) together with a back-EMF
constant K_e = K_t = 30 V s/m do not reproduce Eq. (3.1)'s high-frequency gain (see
docs/thesis-notes.md (The digital twin section)).  The identified values are reported beside the design values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np

from nanopos import params
from nanopos.errors import NanoposError



@dataclass(frozen=True)
class PlantModel:
    """A continuous plant ready for the engine.

    sys: inputs [command u (V) x nch, force perturbation (N) x nch, coil-voltage perturbation
    (V) x nch]; outputs [position (m), current (A), velocity (m/s), drive voltage (V)] x nch
    (drive voltage is 0 where not modelled as a state).  kt0 [N/A], kt_poly (nch, P)
    coefficients of K_t(x)/K_t0 - 1 in x^1..x^P [1/m^p], fr_poly (nch, P) coefficients of the
    nonlinear reluctance force in x^0.. [N/m^p]; coil_resistance [ohm], coil_inductance [H],
    back_emf [V s/m] per channel; drive "voltage" or "current".

    Attributes
    ----------
    sys : control.StateSpace
        Continuous plant, inputs (3 nch) [u V, force perturbation N, coil-voltage perturbation V]
        and outputs (4 nch) [position m, current A, velocity m/s, drive voltage V], grouped by
        signal, one per channel within each group.
    nch : int
        Number of channels (axes).
    drive : str
        Amplifier drive: ``"voltage"`` or ``"current"``.
    kt0 : numpy.ndarray, shape (nch,)
        Nominal force constant K_t0 per channel [N/A].
    kt_poly : numpy.ndarray, shape (nch, P)
        Coefficients of K_t(x)/K_t0 - 1 in x^1..x^P [1/m^p] (zeros: uniform K_t).
    fr_poly : numpy.ndarray, shape (nch, P)
        Coefficients of the nonlinear reluctance force in x^0.. [N/m^p] (zeros: none).
    coil_resistance : numpy.ndarray, shape (nch,)
        Coil resistance per channel [ohm].
    coil_inductance : numpy.ndarray, shape (nch,)
        Coil inductance per channel [H].
    back_emf : numpy.ndarray, shape (nch,)
        Back-EMF constant per channel [V s/m].
    description : str
        One-line description of the model; empty if none.
    info : dict
        Provenance and model details (e.g. identified parameters, ``coupling``); contents
        depend on the builder.
    """

    sys: control.StateSpace
    nch: int
    drive: str
    kt0: np.ndarray
    kt_poly: np.ndarray
    fr_poly: np.ndarray
    coil_resistance: np.ndarray
    coil_inductance: np.ndarray
    back_emf: np.ndarray
    description: str = ""
    info: dict = field(default_factory=dict)

    def position_tf(self, channel: int = 0, input_channel: int | None = None) -> control.StateSpace:
        """Linear response command [V] -> position [m] of one channel (SISO state space).

        Parameters
        ----------
        channel : int
            Output (position) channel.
        input_channel : int, optional
            Command channel; default ``channel``.

        Returns
        -------
        control.StateSpace
            Command [V] to position [m].
        """
        j = channel if input_channel is None else input_channel
        s = self.sys
        return control.ss(s.A, s.B[:, [j]], s.C[[channel], :], s.D[[channel], [j]])



# ----------------------------------------------------------------------------- actuator profile
def force_constant_ratio_coefficients(nonuniformity: float, asymmetry: float, stroke: float) -> tuple[float, float]:
    """(a1 [1/m], a2 [1/m^2]) of K_t(x)/K_t0 = 1 + a1 x + a2 x^2.

    The larger end drop equals ``nonuniformity`` (Table 2.1: 0.09); the odd part is
    ``asymmetry`` times it, so the drops are n at x = -stroke and n (1 - 2 asymmetry) at +stroke.

    Parameters
    ----------
    nonuniformity : float
        Larger relative drop n of K_t at the stroke ends [-], in [0, 1).
    asymmetry : float
        Odd fraction of the drop [-], in [0, 0.5].
    stroke : float
        Stroke (one side) [m], > 0.

    Returns
    -------
    a1 : float
        Linear coefficient [1/m].
    a2 : float
        Quadratic coefficient [1/m²].

    Raises
    ------
    NanoposError
        If an argument is outside its range.
    """
    if not (0 <= nonuniformity < 1 and 0 <= asymmetry <= 0.5 and stroke > 0):
        raise NanoposError("need 0 <= nonuniformity < 1, 0 <= asymmetry <= 0.5 and stroke > 0 m, "
                           f"got {nonuniformity!r}, {asymmetry!r}, {stroke!r}")
    odd = asymmetry * nonuniformity
    even = nonuniformity - odd
    return odd / stroke, -even / stroke ** 2


def force_constant_profile(x, kt0: float, a1: float, a2: float) -> np.ndarray:
    """K_t(x) [N/A] = K_t0 (1 + a1 x + a2 x^2), x [m] (Fig. 2.16b analog).

    Parameters
    ----------
    x : float or array_like
        Magnet position [m].
    kt0 : float
        Force constant at the centre K_t0 [N/A].
    a1 : float
        Linear coefficient [1/m].
    a2 : float
        Quadratic coefficient [1/m²].

    Returns
    -------
    numpy.ndarray
        K_t(x) [N/A].
    """
    x = np.asarray(x, dtype=float)
    return kt0 * (1.0 + a1 * x + a2 * x * x)


def reluctance_force(x, centring_force: float, asymmetry_force: float, stroke: float) -> np.ndarray:
    """Zero-current magnet/back-iron force [N] (Fig. 2.8, i = 0): -F_s x/D + F_a (x/D)^2.

    Parameters
    ----------
    x : float or array_like
        Magnet position [m].
    centring_force : float
        Centring force F_s at the stroke [N].
    asymmetry_force : float
        Asymmetric force F_a at the stroke [N].
    stroke : float
        Stroke D [m].

    Returns
    -------
    numpy.ndarray
        Force [N].
    """
    u = np.asarray(x, dtype=float) / stroke
    return -centring_force * u + asymmetry_force * u * u


# ----------------------------------------------------------------------------- bobbin
def bobbin_shell(ps=None, single_axis=None) -> dict:
    """Equivalent shorted turn of the aluminium bobbin (two shells under the two coils, in series).

    R_b = 2 rho 2 pi r_b / (t_b l_c) [ohm]; K_b = 2 B 2 pi r_b [N/A] (Lorentz force per ampere
    of azimuthal shell current in the radial gap field B); the shell is treated as a winding
    with the turns ratio K_b/K_t, so L_b = L (K_b/K_t)^2 and M_b = k_c sqrt(L L_b).

    Parameters
    ----------
    ps : ParameterSet or None
        Twin parameter set (default: the bundled ``twin``).
    single_axis : ParameterSet or None
        Single-axis set for the coil inductance (default: the bundled ``single_axis``).

    Returns
    -------
    dict
        ``R_b`` [Ω], ``K_b`` [N/A], ``L_b`` [H], ``M_b`` [H], ``k_c`` [-], ``corner_hz`` [Hz] and
        ``damping_n_s_per_m`` [N·s/m].
    """
    ps = params.resolve(ps, "twin")
    rho = ps.value("aluminium_resistivity")
    rb = ps.value("bobbin_radius")
    tb = ps.value("bobbin_wall_thickness")
    lc = ps.value("coil_length")
    B = ps.value("air_gap_flux_density")
    L = params.resolve(single_axis, "single_axis").value("coil_inductance")
    kt = ps.value("force_constant")
    Rb = 2 * rho * 2 * math.pi * rb / (tb * lc)
    Kb = 2 * B * 2 * math.pi * rb
    Lb = L * (Kb / kt) ** 2
    kc = 0.9
    return {"R_b": Rb, "K_b": Kb, "L_b": Lb, "M_b": kc * math.sqrt(L * Lb), "k_c": kc,
            "corner_hz": Rb / Lb / (2 * math.pi), "damping_n_s_per_m": Kb ** 2 / Rb}


# ----------------------------------------------------------------------------- lumped DP mechanics
def dp_lumped_parameters(M: float, k_total: float, f_zero: float, f_pole: float) -> dict:
    """k1, k2 [N/m] and secondary mass m [kg] of the symmetric DP model from the zero/pole pair.

    With the secondary stages moving in phase: zero w_z^2 = (k1 + k2)/m, the two poles obey
    w1^2 w2^2 = k_total w_z^2 / M and w1^2 + w2^2 = 2 k2/M + w_z^2, k_total = 2 k1 k2/(k1 + k2).

    Parameters
    ----------
    M : float
        Motion-stage mass [kg].
    k_total : float
        Total bearing stiffness [N/m].
    f_zero : float
        Frequency of the secondary-stage zero [Hz].
    f_pole : float
        Frequency of the second pole [Hz], above ``f_zero``.

    Returns
    -------
    dict
        ``k1``, ``k2`` [N/m], ``m_secondary`` [kg] and ``f1_hz`` (first pole) [Hz].

    Raises
    ------
    NanoposError
        If M, k are not positive, f_pole <= f_zero, or the pair does not fit the DP model.
    """
    wz, w2 = 2 * math.pi * f_zero, 2 * math.pi * f_pole
    if not (M > 0 and k_total > 0 and w2 > wz > 0):
        raise NanoposError(f"need M > 0, k > 0 and pole frequency > zero frequency, got {M}, {k_total}, {f_zero}, {f_pole}")
    w1s = k_total * wz ** 2 / (M * w2 ** 2)
    k2 = M * (w1s + w2 ** 2 - wz ** 2) / 2
    if not 2 * k2 > k_total:
        raise NanoposError("zero/pole pair incompatible with the DP lumped model (k2 too small)")
    k1 = k_total * k2 / (2 * k2 - k_total)
    m = (k1 + k2) / wz ** 2
    return {"k1": k1, "k2": k2, "m_secondary": m, "f1_hz": math.sqrt(w1s) / (2 * math.pi)}


def _single_axis_ss(p: dict) -> control.StateSpace:
    """State space of the single-axis electromechanical model for the parameter dict ``p``.

    With ``p["eddy"]`` the bobbin shorted turn (R_b, L_b, M_b, K_b of :func:`bobbin_shell`)
    is an extra electrical state coupled to the coil by M_b and to the magnet by K_b.
    """
    eddy = bool(p.get("eddy", False))
    names = ["Va", "i"] + (["ib"] if eddy else []) + ["x", "v", "s", "sv", "q1", "q1v", "q2", "q2v"]
    n = len(names)
    ix = {k: j for j, k in enumerate(names)}
    A = np.zeros((n, n))
    B = np.zeros((n, 3))
    wa = 2 * math.pi * p["amp_bw"]
    A[ix["Va"], ix["Va"]] = -wa
    B[ix["Va"], 0] = wa * p["amp_gain"]
    R, L, Kt, Ke = p["R"], p["L"], p["Kt"], p["Ke"]
    if eddy:
        E = np.array([[L, p["M_b"]], [p["M_b"], p["L_b"]]])
        Ei = np.linalg.inv(E)
        rhs = np.zeros((2, n))
        rhs_b = np.zeros((2, 3))
        rhs[0, ix["Va"]] = 1.0
        rhs[0, ix["i"]] = -R
        rhs[0, ix["v"]] = -Ke
        rhs_b[0, 2] = 1.0
        rhs[1, ix["ib"]] = -p["R_b"]
        rhs[1, ix["v"]] = -p["K_b"]
        A[[ix["i"], ix["ib"]], :] = Ei @ rhs
        B[[ix["i"], ix["ib"]], :] = Ei @ rhs_b
    else:
        A[ix["i"], ix["Va"]] = 1.0 / L
        A[ix["i"], ix["i"]] = -R / L
        A[ix["i"], ix["v"]] = -Ke / L
        B[ix["i"], 2] = 1.0 / L
    M, c, k1, k2, m, cs = p["M"], p["c"], p["k1"], p["k2"], p["m"], p["c_s"]
    frow = np.zeros(n)
    frow[ix["i"]] = Kt
    if eddy:
        frow[ix["ib"]] = p["K_b"]
    A[ix["x"], ix["v"]] = 1.0
    A[ix["v"], :] += frow / M
    A[ix["v"], ix["v"]] += -c / M
    A[ix["v"], ix["x"]] += -2 * k2 / M
    A[ix["v"], ix["s"]] += 2 * k2 / M
    B[ix["v"], 1] = 1.0 / M
    A[ix["s"], ix["sv"]] = 1.0
    A[ix["sv"], ix["s"]] = -2 * (k1 + k2) / (2 * m)
    A[ix["sv"], ix["x"]] = 2 * k2 / (2 * m)
    A[ix["sv"], ix["sv"]] = -cs / (2 * m)
    for q, f in (("q1", p["f_twist"]), ("q2", p["f_rod"])):
        w = 2 * math.pi * f
        A[ix[q], ix[q + "v"]] = 1.0
        A[ix[q + "v"], ix[q]] = -w * w
        A[ix[q + "v"], ix[q + "v"]] = -2 * p["zeta_modes"] * w
        A[ix[q + "v"], :] += frow / M
        B[ix[q + "v"], 1] = 1.0 / M
    C = np.zeros((4, n))
    C[0, ix["x"]] = 1.0
    C[0, ix["q1"]] = p["eps"]
    C[0, ix["q2"]] = p["eps"]
    C[1, ix["i"]] = 1.0
    C[2, ix["v"]] = 1.0
    C[3, ix["Va"]] = 1.0
    return control.ss(A, B, C, np.zeros((4, 3)), states=names,
                      inputs=["u", "dF", "dV"], outputs=["x", "i", "v", "Va"])


def _frf(sys: control.StateSpace, s: np.ndarray, out: int = 0, inp: int = 0) -> np.ndarray:
    A, B, C = np.asarray(sys.A), np.asarray(sys.B)[:, inp], np.asarray(sys.C)[out]
    eye = np.eye(A.shape[0])
    return np.array([C @ np.linalg.solve(x * eye - A, B) for x in s])


BACK_EMF = ("physical", "none")


def identify_single_axis(back_emf: str = "physical", twin=None, single_axis=None, driver=None) -> dict:
    """Physical parameters of the single-axis stage identified from Eq. (3.1).

    Fixed by the thesis: R = 44.3 ohm, K_t = 4.5 N/sqrt(W) x sqrt(R) = 29.95 N/A (Table 2.1),
    the 5 V/V, 10 kHz voltage-mode drive, the out-of-plane modes (Fig. 3.2d/e).

    ``back_emf="physical"`` (default): K_e = K_t.  The stage mass M, damping c, total bearing
    stiffness k, the effective coil inductance L, the secondary-stage zero/pole (DP lumped
    model) and their damper c_s are fitted by least squares to the complex relative error
    P_model/P_3.1 - 1 on 300 points over 1-400 Hz (out-of-plane modes off during the fit).
    Started from the design values, this lands on M ~ 150 g and k ~ 3.36 N/mm (design:
    148 g, 3.43 N/mm) with L ~ 90 mH: the back-EMF supplies the first-mode damping and moves the
    electrical pole, and the aluminium shorted turn lowers the effective inductance
    (§2.3.1) below the 133 mH read from the 3 ms step.

    ``back_emf="none"``: Eq. (3.1) taken at face value, P = G_a K_t/(L s + R) H_m(s) with the
    real pole at exactly R/L; solved in closed form (M = G_a K_t/(1.28e4 L), the DP springs
    from the denominator's s^2 and s^0 terms), dampers refined by least squares.  This needs
    M = 88 g and no back-EMF coupling, which the 30 V s/m of the MMA contradicts.
    Parameter sets ``twin``, ``single_axis``, ``driver`` default to the bundled thesis sets;
    results are cached per set of values.

    Parameters
    ----------
    back_emf : {"physical", "none"}
        Back-EMF model, see above.
    twin : ParameterSet or None
        Twin parameter set.
    single_axis : ParameterSet or None
        Single-axis parameter set (Eq. 3.1, coil R and L).
    driver : ParameterSet or None
        Driver parameter set.

    Returns
    -------
    dict
        A copy of the identified parameters (SI: ``M``, ``m`` [kg], ``c``, ``c_s`` [N·s/m],
        ``k1``, ``k2``, ``k_total`` [N/m], ``Kt`` [N/A], ``Ke`` [V·s/m], ``R`` [Ω], ``L`` [H]),
        plus ``back_emf`` and the fit report ``fit``.

    Raises
    ------
    NanoposError
        If ``back_emf`` is not one of ``BACK_EMF``.
    """
    if back_emf not in BACK_EMF:
        raise NanoposError(f"back_emf must be one of {', '.join(BACK_EMF)}, got {back_emf!r}")
    tw, sa, dr = (params.resolve(ps, n) for ps, n in ((twin, "twin"), (single_axis, "single_axis"), (driver, "driver")))
    key = (back_emf, _values_key(tw), _values_key(sa), _values_key(dr))
    if key not in _IDENTIFIED:
        _IDENTIFIED[key] = _identify_single_axis(back_emf, tw, sa, dr)
    return dict(_IDENTIFIED[key])


_IDENTIFIED: dict = {}


def _values_key(ps) -> tuple:
    """A hashable key of a parameter set's values and transfer functions (cache key)."""
    return (tuple(sorted((k, p.value) for k, p in ps.params.items())),
            tuple(sorted((k, t.gain, t.num, t.den, t.to_si) for k, t in ps.tfs.items())))


def _identify_single_axis(back_emf: str, tw, sa, dr) -> dict:
    """The least-squares identification behind :func:`identify_single_axis` (uncached)."""
    from scipy.optimize import least_squares

    spec = sa.tf("P")
    R, L0 = sa.value("coil_resistance"), sa.value("coil_inductance")
    Ga, Kt = dr.value("voltage_mode_gain"), tw.value("force_constant")
    mma = params.bundled("mma")    # one home of the stage and magnet masses (§2.3.1, §2.3.3)
    design = {"M": mma.value("stage_mass") + mma.value("thesis_moving_mass"), "k_total": tw.value("bearing_stiffness"),
              "L": L0, "f_zero": tw.value("secondary_mode_low"), "f_pole": tw.value("secondary_mode_high")}
    base = {"R": R, "L": L0, "Kt": Kt, "Ke": Kt if back_emf == "physical" else 0.0, "amp_gain": Ga,
            "amp_bw": dr.value("voltage_mode_bandwidth"), "f_twist": tw.value("twist_mode"),
            "f_rod": tw.value("rod_mode"), "zeta_modes": tw.value("modal_damping"),
            "eps": tw.value("out_of_plane_coupling"), "back_emf": back_emf, "design": design}
    f = np.logspace(0, math.log10(400.0), 300)
    sv = 2j * math.pi * f
    Pr = np.asarray(spec.as_tf(True)(sv), complex).ravel()

    def lumped(q):
        d = dp_lumped_parameters(q["M"], q["k_total"], q["f_zero"], q["f_pole"])
        q.update(k1=d["k1"], k2=d["k2"], m=d["m_secondary"])
        return q

    if back_emf == "none":
        gain = spec.gain * spec.to_si
        (z1, z0) = spec.num[0][1:]
        dens = [d for d in spec.den if len(d) == 3]
        (b1, b0), (d1, d0) = dens[0][1:], dens[1][1:]
        M = Ga * Kt / (gain * L0)
        two_k2_over_M = b0 + d0 + b1 * d1 - z0 - z1 * b1
        k2 = two_k2_over_M * M / 2
        k1_over_m = b0 * d0 / two_k2_over_M
        m = k2 / (z0 - k1_over_m)
        k1 = k1_over_m * m
        p = dict(base, M=M, c=b1 * M, k1=k1, k2=k2, m=m, c_s=2 * m * z1, k_total=2 * k1 * k2 / (k1 + k2))
        p["f_zero"] = math.sqrt((k1 + k2) / m) / (2 * math.pi)
        keys = ("c", "c_s")
    else:
        p = dict(base, M=design["M"], c=1.0, k_total=design["k_total"], f_zero=92.0, f_pole=99.0, c_s=0.2)
        keys = ("M", "c", "k_total", "L", "f_zero", "f_pole", "c_s")

    def unpack(z):
        q = dict(p, eps=0.0)
        for key, val in zip(keys, np.exp(z)):
            q[key] = float(val)
        return q if back_emf == "none" else lumped(q)

    def resid(z):
        try:
            r = _frf(_single_axis_ss(unpack(z)), sv) / Pr - 1.0
        except NanoposError:
            return np.full(2 * f.size, 1e3)
        return np.concatenate([r.real, r.imag])

    sol = least_squares(resid, np.log([max(p[k], 1e-6) for k in keys]), max_nfev=2000)
    q = unpack(sol.x)
    q["eps"] = p["eps"]
    if back_emf == "physical":
        q["f_pole"] = float(q["f_pole"])
    err = np.abs(_frf(_single_axis_ss(dict(q, eps=0.0)), sv) / Pr - 1.0)
    q["fit"] = {"max_rel_error_1_400hz": float(err.max()), "rms_rel_error": float(np.sqrt(np.mean(err ** 2))),
                "keys": list(keys)}
    return q


def linear_match(model: "PlantModel", f_hz=None) -> dict:
    """Relative deviation |P_model / P_3.1 - 1| of a single-axis model on ``f_hz`` [Hz].

    Parameters
    ----------
    model : PlantModel
        Single-axis model (its channel 0 is compared).
    f_hz : array_like, optional
        Frequencies [Hz]; default 400 points over 1-1000 Hz.

    Returns
    -------
    dict
        ``f_hz`` [Hz], ``rel_error`` [-], ``max_rel_error`` [-] and ``phase_deg`` (phase of
        P_model/P_3.1) [deg].
    """
    from nanopos.plant.linear import single_axis_plant

    f = np.logspace(0, 3, 400) if f_hz is None else np.asarray(f_hz, float)
    s = 2j * np.pi * f
    G = model.position_tf()
    a = np.asarray(G(s), complex).ravel()
    b = np.asarray(single_axis_plant()(s), complex).ravel()
    err = np.abs(a / b - 1)
    return {"f_hz": f, "rel_error": err, "max_rel_error": float(err.max()),
            "phase_deg": np.degrees(np.angle(a / b))}


MMA_PROFILES = ("parametric", "thesis", "fe")


def actuator_profile_coefficients(source: str, stroke: float, kt_degree: int = 4,
                                  f0_degree: int = 5) -> tuple[np.ndarray, np.ndarray, str]:
    """Polynomial coefficients of K_t(x)/K_t(0) - 1 (x^1..) and of the nonlinear part of F0(x).

    F0(x) is fitted in x^0.. with its linear term removed (it belongs to the identified
    stiffness), from :func:`nanopos.actuator.profile.mma_force_profile` (``source`` "thesis" or
    "fe"), by least squares over +-``stroke`` [m].  Returns (kt_poly, fr_poly, provenance).

    Parameters
    ----------
    source : {"thesis", "fe"}
        Force profile of :func:`nanopos.actuator.profile.mma_force_profile`.
    stroke : float
        Fit range ±stroke [m].
    kt_degree : int
        Highest power of the K_t polynomial.
    f0_degree : int
        Highest power of the F0 polynomial.

    Returns
    -------
    kt_poly : numpy.ndarray
        Coefficients of x^1..x^kt_degree [1/m^p], shape (kt_degree,).
    fr_poly : numpy.ndarray
        Coefficients of x^0..x^f0_degree [N/m^p] (x^1 set to 0), shape (f0_degree + 1,).
    provenance : str
        Where the profile came from.
    """
    from nanopos.actuator.profile import mma_force_profile

    prof = mma_force_profile(source)
    x = np.linspace(-stroke, stroke, 201)
    d = np.asarray(prof.kt(x), float) / float(prof.kt(0.0)) - 1.0
    V = np.column_stack([x ** k for k in range(1, kt_degree + 1)])
    kt_poly = np.linalg.lstsq(V, d, rcond=None)[0]
    f0 = np.asarray(prof.f0(x), float)
    W = np.column_stack([x ** k for k in range(0, f0_degree + 1)])
    fr = np.linalg.lstsq(W, f0, rcond=None)[0]
    fr[1] = 0.0
    return kt_poly, fr, f"nanopos.actuator mma_force_profile('{source}'): {prof.provenance.get('kt', '')}"


def single_axis_physical(eddy: bool = False, identified: dict | None = None,
                         back_emf: str = "physical", mma: str = "parametric", twin=None) -> PlantModel:
    """The physical single-axis plant (voltage-mode drive) as a :class:`PlantModel`.

    ``eddy=False`` (default) is the identified plant: its linear limit is Eq. (3.1) within the
    fit error.  (Eq. (3.1) was measured with the aluminium bobbin, so its eddy effects are
    absorbed in the identified parameters, chiefly the low effective inductance.)
    ``eddy=True`` adds an explicit aluminium shorted turn (:func:`bobbin_shell`, geometry of
    §2.3.1) on top, i.e. what a first-principles shell model says the bobbin's eddy currents
    add (Fig. 2.20 comparison: extra first-mode damping and phase lag).
    ``mma``: shape of K_t(x) and the reluctance force: "parametric" (twin.toml: 9 %/5.4 %
    asymmetric drop, 0.8 N centring at 5 mm) or the actuator engineer's curves ("thesis" or
    "fe", :func:`actuator_profile_coefficients`); K_t(0) stays the identified 29.95 N/A.

    Parameters
    ----------
    eddy : bool
        Add the aluminium shorted turn.
    identified : dict, optional
        Identified parameters (default :func:`identify_single_axis` with ``back_emf``).
    back_emf : {"physical", "none"}
        Back-EMF model for the identification.
    mma : {"parametric", "thesis", "fe"}
        Shape of K_t(x) and the reluctance force.
    twin : ParameterSet or None
        Twin parameter set (default: the bundled ``twin``).

    Returns
    -------
    PlantModel
        One channel, voltage drive; inputs [V, N, V], outputs [m, A, m/s, V].

    Raises
    ------
    NanoposError
        If ``mma`` or ``back_emf`` is not an allowed value.
    """
    if mma not in MMA_PROFILES:
        raise NanoposError(f"mma profile must be one of {', '.join(MMA_PROFILES)}, got {mma!r}")
    tw = params.resolve(twin, "twin")
    p = dict(identified or identify_single_axis(back_emf, tw))
    shell = bobbin_shell(tw)
    if eddy:
        p.update(eddy=True, R_b=shell["R_b"], K_b=shell["K_b"], L_b=shell["L_b"],
                 M_b=shell["k_c"] * math.sqrt(p["L"] * shell["L_b"] * (shell["L_b"] > 0)))
        # keep the shell's turns ratio relative to the (effective) coil inductance
        p["L_b"] = p["L"] * (shell["K_b"] / p["Kt"]) ** 2
        p["M_b"] = shell["k_c"] * math.sqrt(p["L"] * p["L_b"])
    sys = _single_axis_ss(p)
    stroke = params.bundled("mma").value("stroke")
    if mma == "parametric":
        a1, a2 = force_constant_ratio_coefficients(tw.value("force_nonuniformity"), tw.value("force_asymmetry"),
                                                   stroke)
        fa = tw.value("reluctance_force_asymmetry")
        kt_poly, fr_poly, prov = np.array([[a1, a2]]), np.array([[0.0, 0.0, fa / stroke ** 2]]), "twin.toml"
    else:
        kp, fp, prov = actuator_profile_coefficients(mma, stroke)
        kt_poly, fr_poly = kp[None, :], fp[None, :]
    return PlantModel(sys=sys, nch=1, drive="voltage", kt0=np.array([p["Kt"]]),
                      kt_poly=kt_poly, fr_poly=fr_poly,
                      coil_resistance=np.array([p["R"]]), coil_inductance=np.array([p["L"]]),
                      back_emf=np.array([p["Ke"]]),
                      description=f"physical single-axis plant (eddy shell {'on' if eddy else 'off'}, back-EMF {p['back_emf']}), voltage drive",
                      info={"eddy": bool(eddy), "mma_profile": prov, "back_emf": p["back_emf"], "fit": p["fit"], "shell": shell,
                            "centring_stiffness_n_per_m": tw.value("reluctance_force_at_stroke") / stroke,
                            **{k: p[k] for k in ("M", "c", "k1", "k2", "m", "c_s", "k_total", "Kt", "Ke", "R", "L")}})


def eddy_effect(f_hz: float = 240.0) -> dict:
    """Phase lag [deg] at ``f_hz`` and first-mode damping ratios with/without the aluminium shell.

    Parameters
    ----------
    f_hz : float
        Frequency of the phase comparison [Hz].

    Returns
    -------
    dict
        ``aluminium`` and ``plastic``: ``phase_deg`` [deg], ``zeta_first`` [-], ``f_first_hz``
        [Hz] each; ``extra_lag_deg`` [deg], the shell's added lag at ``f_hz``.
    """
    out = {}
    for b, eddy in (("aluminium", True), ("plastic", False)):
        m = single_axis_physical(eddy)
        h = np.asarray(m.position_tf()(2j * math.pi * f_hz)).item()
        poles = m.sys.poles()
        first = poles[np.argmin(np.where(np.imag(poles) > 1, np.abs(poles), np.inf))]
        out[b] = {"phase_deg": float(np.degrees(np.angle(h))), "zeta_first": float(-first.real / abs(first)),
                  "f_first_hz": float(abs(first) / (2 * math.pi))}
    out["extra_lag_deg"] = (out["plastic"]["phase_deg"] - out["aluminium"]["phase_deg"] + 180) % 360 - 180
    return out


def single_axis_linear(single_axis=None, driver=None, twin=None) -> PlantModel:
    """P(s) of Eq. (3.1) [V -> m] plus auxiliary amplifier/coil states for power reporting.

    The position output is exactly Eq. (3.1); the auxiliary current i = V_a/(R + L s) and
    drive voltage V_a = 5 u (10 kHz) ignore back-EMF (used only for the limit checks).

    Parameters
    ----------
    single_axis : ParameterSet or None
        Single-axis set: P(s), coil resistance [Ω] and inductance [H] (default: bundled).
    driver : ParameterSet or None
        Driver set: voltage-mode gain [V/V] and bandwidth [Hz] (default: bundled).
    twin : ParameterSet or None
        Twin set: force constant [N/A] (default: bundled).

    Returns
    -------
    PlantModel
        One channel, voltage drive; inputs [V, N, V], outputs [m, A, m/s, V].
    """

    sa, dr = params.resolve(single_axis, "single_axis"), params.resolve(driver, "driver")
    P = sa.tf("P").as_ss(True)
    n = P.nstates
    R, L = sa.value("coil_resistance"), sa.value("coil_inductance")
    wa = 2 * math.pi * dr.value("voltage_mode_bandwidth")
    ga = dr.value("voltage_mode_gain")
    A = np.zeros((n + 2, n + 2))
    B = np.zeros((n + 2, 3))
    A[:n, :n] = P.A
    B[:n, 0] = P.B[:, 0]
    A[n, n] = -wa
    B[n, 0] = wa * ga
    A[n + 1, n] = 1 / L
    A[n + 1, n + 1] = -R / L
    C = np.zeros((4, n + 2))
    C[0, :n] = P.C[0]
    C[1, n + 1] = 1.0
    C[2, :n] = P.C[0] @ P.A  # velocity (relative degree 3: C B = 0)
    C[3, n] = 1.0
    sys = control.ss(A, B, C, np.zeros((4, 3)))
    tw = params.resolve(twin, "twin")
    return PlantModel(sys=sys, nch=1, drive="voltage", kt0=np.array([tw.value("force_constant")]),
                      kt_poly=np.zeros((1, 1)), fr_poly=np.zeros((1, 1)), coil_resistance=np.array([R]),
                      coil_inductance=np.array([L]), back_emf=np.array([tw.value("force_constant")]),
                      description="identified P(s), Eq. (3.1)")


def xy_plant(coupling: float | None = None, twin=None, xy=None, driver=None) -> PlantModel:
    """XY plant: G_yy(s) of Eq. (5.2) on both axes with a cross-axis coupling [V -> m].

    The commands are mixed by [[1, e], [e, 1]] before the per-axis plants (an actuator or
    sensor misalignment of e rad), so G_xy = G_yx = e G_yy: the cross terms are 1/e below the
    direct ones at every frequency (Fig. 5.2: > 50x under 100 Hz).  Auxiliary states: the
    current-mode driver (1 A/V, 1 kHz) gives the coil current for the power checks.

    Parameters
    ----------
    coupling : float, optional
        Cross-axis coupling e [rad], |e| < 1; default the twin set's ``cross_axis_coupling``.
    twin : ParameterSet or None
        Twin set (coupling, voice-coil resistance [Ω] and inductance [H]; default: bundled).
    xy : ParameterSet or None
        XY set: G_yy(s) and the voice-coil force constant [N/A] (default: bundled).
    driver : ParameterSet or None
        Driver set: current-mode gain [A/V] and bandwidth [Hz] (default: bundled).

    Returns
    -------
    PlantModel
        Two channels, current drive; inputs [V x2, N x2, V x2], outputs [m, A, m/s, V] x 2.

    Raises
    ------
    NanoposError
        If the coupling is not finite with |e| < 1.
    """

    tw, dr = params.resolve(twin, "twin"), params.resolve(driver, "driver")
    xy = params.resolve(xy, "xy")
    e = tw.value("cross_axis_coupling") if coupling is None else float(coupling)
    if not (math.isfinite(e) and abs(e) < 1):
        raise NanoposError(f"cross-axis coupling must be finite with |e| < 1, got {coupling!r}")
    G = xy.tf("Gyy").as_ss(True)
    n = G.nstates
    wa = 2 * math.pi * dr.value("current_mode_bandwidth")
    gi = dr.value("current_mode_gain")
    N = 2 * (n + 1)
    A = np.zeros((N, N))
    B = np.zeros((N, 6))
    C = np.zeros((8, N))
    mix = np.array([[1.0, e], [e, 1.0]])
    for a in range(2):
        o = a * (n + 1)
        A[o:o + n, o:o + n] = G.A
        for b in range(2):
            B[o:o + n, b] = G.B[:, 0] * mix[a, b]
        A[o + n, o + n] = -wa
        B[o + n, a] = wa * gi
        C[a, o:o + n] = G.C[0]
        C[2 + a, o + n] = 1.0
        C[4 + a, o:o + n] = G.C[0] @ G.A
    sys = control.ss(A, B, C, np.zeros((8, 6)))
    kt = xy.value("voice_coil_force_constant")
    return PlantModel(sys=sys, nch=2, drive="current", kt0=np.array([kt, kt]), kt_poly=np.zeros((2, 1)),
                      fr_poly=np.zeros((2, 1)),
                      coil_resistance=np.full(2, tw.value("voice_coil_resistance")),
                      coil_inductance=np.full(2, tw.value("voice_coil_inductance")), back_emf=np.array([kt, kt]),
                      description=f"G_yy(s), Eq. (5.2), per axis with cross-axis coupling {e:g}",
                      info={"coupling": e})
