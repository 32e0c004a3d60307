"""Loop analysis of SISO feedback loops (Chapter III §3.3, Chapter V §5.2).

All functions take python-control LTI objects (continuous or discrete) and return plain
numbers or arrays; frequencies are in hertz at this API's edge because that is how the
thesis quotes them (names end in ``_hz``), angles in degrees (``_deg``), gains in dB
(``_db``).  Crossing frequencies are found on a dense logarithmic grid and refined with
Brent's method, so lightly damped pole/zero pairs (which produce several crossings) are
all found; functions that return "the" crossing say which one they pick.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np
from scipy.optimize import brentq

from nanopos.errors import NanoposError

DEFAULT_F_MIN_HZ = 1e-2
DEFAULT_F_MAX_HZ = 5e3


# --------------------------------------------------------------------------- basics
def _check_siso(sys, name: str = "system") -> None:
    if not isinstance(sys, control.LTI):
        raise NanoposError(f"{name} must be a python-control LTI system, got {type(sys).__name__}")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise NanoposError(f"{name} must be SISO, got {sys.noutputs}x{sys.ninputs}")


def freqresp(sys, f_hz) -> np.ndarray:
    """Complex frequency response of a SISO LTI system at ``f_hz`` [Hz].

    Continuous systems are evaluated at s = j2πf, discrete ones at z = exp(j2πf·dt).
    """
    f = np.asarray(f_hz, dtype=float)
    w = 2 * np.pi * f
    if control.isdtime(sys, strict=True):
        x = np.exp(1j * w * sys.dt)
    else:
        x = 1j * w
    return np.asarray(sys(x), dtype=complex).reshape(f.shape)


def default_grid(sys=None, n: int = 40000, f_min_hz: float = DEFAULT_F_MIN_HZ,
                 f_max_hz: float = DEFAULT_F_MAX_HZ) -> np.ndarray:
    """Logarithmic frequency grid [Hz]; capped below Nyquist for discrete systems."""
    if sys is not None and control.isdtime(sys, strict=True):
        f_max_hz = min(f_max_hz, 0.4999 / sys.dt)
    return np.logspace(np.log10(f_min_hz), np.log10(f_max_hz), n)


def _refine(fun, f_grid: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Refine sign changes of ``fun`` between f_grid[i] and f_grid[i+1] (Brent, in log f)."""
    out = []
    for i in idx:
        a, b = np.log(f_grid[i]), np.log(f_grid[i + 1])
        try:
            out.append(np.exp(brentq(lambda lf: fun(np.exp(lf)), a, b, xtol=1e-12)))
        except ValueError:
            out.append(np.sqrt(f_grid[i] * f_grid[i + 1]))
    return np.array(out)


def level_crossings_hz(sys, level_db: float, f_hz: np.ndarray | None = None,
                       direction: str = "both") -> np.ndarray:
    """Frequencies [Hz] where |sys| crosses ``level_db``.

    ``direction``: "up" (from below), "down" (from above) or "both".
    """
    _check_siso(sys)
    f = default_grid(sys) if f_hz is None else np.asarray(f_hz, float)
    mag = 20 * np.log10(np.abs(freqresp(sys, f))) - level_db
    s = np.sign(mag)
    if direction == "up":
        idx = np.where((s[:-1] < 0) & (s[1:] >= 0))[0]
    elif direction == "down":
        idx = np.where((s[:-1] > 0) & (s[1:] <= 0))[0]
    elif direction == "both":
        idx = np.where(s[:-1] * s[1:] < 0)[0]
    else:
        raise NanoposError(f"direction must be 'up', 'down' or 'both', got {direction!r}")
    return _refine(lambda x: 20 * np.log10(abs(freqresp(sys, x))) - level_db, f, idx)


# --------------------------------------------------------------------------- margins
@dataclass(frozen=True)
class LoopMargins:
    """Classical stability margins of a loop transfer function L.

    ``phase_margin_deg`` is the signed margin 180° + ∠L (wrapped to ±180°) of smallest
    magnitude over all gain crossovers (python-control's convention), and
    ``gain_crossover_hz`` the crossover where it occurs;
    ``gain_margin_db`` is the smallest -20·log10|L| over all phase crossovers (∠L = -180°
    mod 360°), at ``phase_crossover_hz``.  All crossings are listed as well.
    """

    gain_margin_db: float
    phase_crossover_hz: float
    phase_margin_deg: float
    gain_crossover_hz: float
    gain_crossovers_hz: tuple[float, ...] = field(default=())
    phase_margins_deg: tuple[float, ...] = field(default=())
    phase_crossovers_hz: tuple[float, ...] = field(default=())
    gain_margins_db: tuple[float, ...] = field(default=())


def _phase_margin_at(h: complex) -> float:
    """Signed phase margin at a gain crossover: 180° + ∠h wrapped to (-180°, 180°]."""
    pm = np.degrees(np.angle(h)) + 180.0
    return float((pm + 180.0) % 360.0 - 180.0) if pm > 180.0 else float(pm)


def gain_crossovers_hz(L, f_hz: np.ndarray | None = None) -> np.ndarray:
    """All frequencies [Hz] where |L| = 1 (0 dB)."""
    return level_crossings_hz(L, 0.0, f_hz)


def phase_crossovers_hz(L, f_hz: np.ndarray | None = None) -> np.ndarray:
    """All frequencies [Hz] where ∠L = -180° (mod 360°), i.e. L is real and negative."""
    _check_siso(L)
    f = default_grid(L) if f_hz is None else np.asarray(f_hz, float)
    h = freqresp(L, f)
    im = np.imag(h)
    idx = np.where((np.sign(im[:-1]) * np.sign(im[1:]) < 0) & (np.real(h[:-1] + h[1:]) < 0))[0]
    return _refine(lambda x: np.imag(freqresp(L, x)), f, idx)


def loop_margins(L, f_hz: np.ndarray | None = None) -> LoopMargins:
    """Gain and phase margins with their crossover frequencies (see :class:`LoopMargins`)."""
    wc = gain_crossovers_hz(L, f_hz)
    pms = np.array([_phase_margin_at(freqresp(L, x)) for x in wc])
    wp = phase_crossovers_hz(L, f_hz)
    gms = np.array([-20 * np.log10(abs(freqresp(L, x))) for x in wp])
    if len(pms):
        i = int(np.argmin(np.abs(pms)))
        pm, fc = float(pms[i]), float(wc[i])
    else:
        pm, fc = float("inf"), float("nan")
    if len(gms):
        j = int(np.argmin(gms))
        gm, fp = float(gms[j]), float(wp[j])
    else:
        gm, fp = float("inf"), float("nan")
    return LoopMargins(gm, fp, pm, fc, tuple(wc), tuple(pms), tuple(wp), tuple(gms))


def disk_margin(L, f_hz: np.ndarray | None = None, skew: float = 0.0) -> dict[str, float]:
    """Disk margin α and its gain [dB] / phase [deg] margins (python-control's disk_margins).

    Balanced (skew 0): α = 1/max_ω |S - T|/2.
    """
    f = default_grid(L, 20000) if f_hz is None else np.asarray(f_hz, float)
    dm, dgm, dpm = control.disk_margins(L, 2 * np.pi * f, skew=skew)
    return {"alpha": float(dm), "gain_margin_db": float(20 * np.log10(dgm)) if np.isfinite(dgm) else float("inf"),
            "phase_margin_deg": float(dpm)}


# --------------------------------------------------------------------------- closed loop
def sensitivity(L):
    """S = 1/(1+L), Eq. (3.5)."""
    _check_siso(L, "L")
    return control.feedback(1, L)


def complementary_sensitivity(L):
    """T = L/(1+L), Eq. (3.3)."""
    _check_siso(L, "L")
    return control.feedback(L, 1)


def input_disturbance_tf(G, C):
    """T_di = G/(1+GC), Eq. (5.4): input (actuator) disturbance to position."""
    return control.feedback(G, C)


def output_disturbance_tf(G, C):
    """T_do = 1/(1+GC), Eq. (5.5): output disturbance to position (= S)."""
    return control.feedback(1, G * C)


def is_closed_loop_stable(L) -> bool:
    """True if the unity-feedback loop around L is internally stable (poles of T)."""
    poles = complementary_sensitivity(L).poles()
    if control.isdtime(L, strict=True):
        return bool(np.all(np.abs(poles) < 1))
    return bool(np.all(np.real(poles) < 0))


def gain_at_db(sys, f_hz: float) -> float:
    """|sys(j2πf)| in dB."""
    return float(20 * np.log10(abs(freqresp(sys, f_hz))))


def phase_at_deg(sys, f_hz: float) -> float:
    """∠sys(j2πf) in degrees, wrapped to (-180, 180]."""
    return float(np.degrees(np.angle(freqresp(sys, f_hz))))


def peak_sensitivity(L, f_hz: np.ndarray | None = None) -> tuple[float, float]:
    """(max |S| in dB, frequency [Hz] where it occurs)."""
    f = default_grid(L) if f_hz is None else np.asarray(f_hz, float)
    s = np.abs(freqresp(sensitivity(L), f))
    i = int(np.argmax(s))
    return float(20 * np.log10(s[i])), float(f[i])


# --------------------------------------------------------------------------- bandwidths
def open_loop_bandwidth_hz(G, drop_db: float = -3.0) -> float:
    """First frequency [Hz] where |G| falls ``drop_db`` below its DC gain (§3.2.1)."""
    _check_siso(G)
    return float(control.bandwidth(G, drop_db)) / (2 * np.pi)


def sensitivity_bandwidth_hz(L, level_db: float = -3.0, f_hz: np.ndarray | None = None) -> float:
    """Sensitivity bandwidth: first frequency [Hz] where |S| crosses ``level_db`` from below (§3.3).

    This is the thesis' definition taken literally.  Lightly damped plant zeros put
    notches in |L| that can make |S| cross -3 dB early; see
    :func:`level_crossings_hz` for all crossings.
    """
    x = level_crossings_hz(sensitivity(L), level_db, f_hz, direction="up")
    if not len(x):
        raise NanoposError(f"|S| never crosses {level_db} dB from below in the frequency grid")
    return float(x[0])


# --------------------------------------------------------------------------- sampling
def zoh_phase_loss_deg(f_hz, loop_rate_hz: float, delay_samples: float = 0.0):
    """Phase lag [deg] of a zero-order hold (half a sample) plus ``delay_samples`` of delay.

    φ = 360·f·(1/2 + d)/f_s.  With d = 0 this is the classic ZOH estimate.
    """
    if loop_rate_hz <= 0:
        raise NanoposError(f"loop rate must be positive, got {loop_rate_hz} Hz")
    if delay_samples < 0:
        raise NanoposError(f"delay must be >= 0 samples, got {delay_samples}")
    return 360.0 * np.asarray(f_hz, float) * (0.5 + delay_samples) / loop_rate_hz


def sampled_loop(P, C, loop_rate_hz: float, controller_method: str = "tustin", delay_samples: int = 0):
    """Discrete loop L(z) = P_zoh(z)·C_d(z)·z^-d at ``loop_rate_hz`` (P by ZOH, C by ``controller_method``).

    Returned in state-space form: high-order polynomials in z with poles clustered near
    z = 1 lose all accuracy at a 10 kHz rate, state space does not.  Pass P and C as
    well-conditioned state spaces (``nanopos.plant.linear.xy_plant(form="ss")``); a
    high-order TransferFunction is converted with ``control.ss``, which for Eq. (5.2) is
    not accurate enough.
    """
    dt = 1.0 / loop_rate_hz
    Pd = control.sample_system(control.ss(P), dt, "zoh")
    Cd = control.sample_system(control.ss(C), dt, controller_method)
    L = Pd * Cd
    if delay_samples:
        L = L * control.ss(control.tf([1], [1] + [0] * int(delay_samples), dt))
    return L


# --------------------------------------------------------------------------- tracking
def sine_tracking_error_amplitude(T, f_hz: float, amplitude: float, F=None) -> float:
    """Steady-state error amplitude of a sine of ``amplitude`` through T (and pre-filter F).

    e = r - y, so |E| = A·|1 - T(jω)F(jω)| (F = 1 if None).  Same unit as ``amplitude``.
    """
    h = freqresp(T, f_hz)
    if F is not None:
        h = h * freqresp(F, f_hz)
    return float(amplitude * abs(1 - h))


# --------------------------------------------------------------------------- waterbed
def waterbed_lower_bound(alpha: float, omega1: float, omega_c: float, epsilon: float, k: float) -> float:
    """Lower bound on sup_{ω∈(ω1,ωc)} ln|S(jω)|, Eq. (3.8).

    Given |S| ≤ α < 1 for ω ≤ ω1 (Eq. 3.6) and |T| < ε(ωc/ω)^(1+k) for ω > ωc (Eq. 3.7),
    sup ln|S| ≥ [ω1·ln(1/α) − 3εωc/(2k)] / (ωc − ω1).  Frequencies in any one unit.
    Returns the bound in nepers (natural log); multiply by 20/ln(10) for dB.
    """
    if not (0 < alpha < 1):
        raise NanoposError(f"alpha must be in (0, 1), got {alpha}")
    if not (0 < omega1 < omega_c):
        raise NanoposError(f"need 0 < omega1 < omega_c, got omega1={omega1}, omega_c={omega_c}")
    if not (0 < epsilon < 0.5):
        raise NanoposError(f"epsilon must be in (0, 1/2), got {epsilon}")
    if k <= 0:
        raise NanoposError(f"k must be > 0, got {k}")
    return (omega1 * np.log(1 / alpha) - 3 * epsilon * omega_c / (2 * k)) / (omega_c - omega1)


@dataclass(frozen=True)
class WaterbedCheck:
    """Eq. (3.6)-(3.8) evaluated for a given loop."""

    alpha: float
    f1_hz: float
    fc_hz: float
    epsilon: float
    k: float
    bound_db: float
    actual_peak_db: float


def waterbed_check(L, f1_hz: float, fc_hz: float, k: float, f_hz: np.ndarray | None = None) -> WaterbedCheck:
    """Evaluate the waterbed bound for loop L.

    α = max |S| on (0, f1]; ε = the smallest value with |T| ≤ ε(fc/f)^(1+k) for f > fc;
    the bound of Eq. (3.8) is compared with the actual peak of |S| on (f1, fc).
    Raises if ε ≥ 1/2 (Eq. 3.7's premise fails for this fc, k).
    """
    f = default_grid(L) if f_hz is None else np.asarray(f_hz, float)
    S = np.abs(freqresp(sensitivity(L), f))
    T = np.abs(freqresp(complementary_sensitivity(L), f))
    lo, hi = f <= f1_hz, f > fc_hz
    mid = (~lo) & (~hi)
    alpha = float(S[lo].max())
    eps = float(np.max(T[hi] * (f[hi] / fc_hz) ** (1 + k)))
    bound = waterbed_lower_bound(alpha, f1_hz, fc_hz, eps, k)
    return WaterbedCheck(alpha, f1_hz, fc_hz, eps, k, float(bound * 20 / np.log(10)),
                         float(20 * np.log10(S[mid].max())))


# --------------------------------------------------------------------------- areas
def magnitude_area(sys, f_lo_hz: float, f_hi_hz: float, n: int = 20000) -> float:
    """Area under |sys(j2πf)| on a linear frequency axis between f_lo and f_hi [unit·Hz]."""
    if not (0 < f_lo_hz < f_hi_hz):
        raise NanoposError(f"need 0 < f_lo < f_hi, got {f_lo_hz}, {f_hi_hz}")
    f = np.logspace(np.log10(f_lo_hz), np.log10(f_hi_hz), n)
    from scipy.integrate import trapezoid

    return float(trapezoid(np.abs(freqresp(sys, f)), f))


def area_ratio(G, T_di, f_lo_hz: float = 1.0, f_hi_hz: float = 1000.0) -> float:
    """Ratio of the areas under |G| and |T_di| (§5.2, Fig. 5.6), linear frequency axis."""
    return magnitude_area(G, f_lo_hz, f_hi_hz) / magnitude_area(T_di, f_lo_hz, f_hi_hz)


def rms_gain_ratio(G, T_di, f_lo_hz: float = 1.0, f_hi_hz: float = 1000.0, n: int = 20000) -> float:
    """sqrt(∫|G|² df / ∫|T_di|² df): the RMS-noise ratio for white input noise in the band."""
    from scipy.integrate import trapezoid

    f = np.logspace(np.log10(f_lo_hz), np.log10(f_hi_hz), n)
    g = np.abs(freqresp(G, f)) ** 2
    t = np.abs(freqresp(T_di, f)) ** 2
    return float(np.sqrt(trapezoid(g, f) / trapezoid(t, f)))


# --------------------------------------------------------------------------- gain search
def reconciling_gain(metric, target: float, k_lo: float = 0.3, k_hi: float = 1.5, n: int = 241) -> float | None:
    """Loop-gain factor k (k_lo..k_hi) for which ``metric(k)`` equals ``target``, or None.

    Scans k on a grid and refines the first sign change with Brent's method.  Used to
    document which gain factor would reconcile a printed model with a reported number;
    never used to change a computed value.
    """
    ks = np.linspace(k_lo, k_hi, n)
    vals = np.array([metric(k) - target for k in ks])
    idx = np.where(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]
    if not len(idx):
        return None
    i = idx[0]
    return float(brentq(lambda k: metric(k) - target, ks[i], ks[i + 1], xtol=1e-6))
