"""Coefficient-rounding analysis of a realisation, the refusal rule, and the single-precision bound.

Rounding: every stored coefficient is rounded to the chosen precision (float64 or float32) and
the poles of the *rounded* realisation are computed (in float64: roots of each section's
denominator, eigenvalues of the rounded A, roots of the rounded expanded denominator) and
matched one to one with the exact discrete poles from the factors.  Reported: the largest
relative move max |dp|/|p| in the z-plane, the largest pole radius, and the largest move of the
equivalent continuous pole s = 2 f_s (z - 1)/(z + 1) relative to max(|s|, 2 pi rad/s).

Refusal (:func:`check`): the rounded realisation is refused when a pole that was strictly inside
the unit circle leaves it (|p| > 1 + 1e-12), when a pole on the unit circle (an integrator)
moves outwards by more than :data:`MARGINAL_TOL`, or when an equivalent continuous pole moves
by more than ``max_shift`` (default :data:`MAX_SHIFT`, 1 %).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linear_sum_assignment

from nanopos.errors import NanoposError
from nanopos.export.realise import Realisation

PRECISIONS = {"double": np.float64, "single": np.float32}
#: Largest accepted move of an equivalent continuous pole, relative to max(|s|, 2 pi rad/s).
MAX_SHIFT = 1e-2
#: Largest accepted outward move of a pole that is exactly on the unit circle (an integrator).
MARGINAL_TOL = 1e-6
#: Unit roundoff of each precision.
UNIT_ROUNDOFF = {"double": 2.0 ** -53, "single": 2.0 ** -24}


def _dtype(precision: str):
    if precision not in PRECISIONS:
        raise NanoposError(f"precision must be 'double' or 'single', got {precision!r}")
    return PRECISIONS[precision]


def rounded(x: np.ndarray, precision: str) -> np.ndarray:
    """``x`` rounded to ``precision`` and returned as float64 (the values the C code stores).

    Parameters
    ----------
    x : array_like
        Values to round.
    precision : {"double", "single"}
        Target precision.

    Returns
    -------
    ndarray
        ``x`` rounded to ``precision``, as float64, same shape as ``x``.
    """
    return np.asarray(x, float).astype(_dtype(precision)).astype(np.float64)


def rounded_poles(real: Realisation, precision: str) -> np.ndarray:
    """Poles of ``real`` with every coefficient rounded to ``precision`` (computed in float64).

    Parameters
    ----------
    real : Realisation
        The realisation (``"sos"``, ``"ss"`` or ``"tf"``).
    precision : {"double", "single"}
        Precision the coefficients are rounded to.

    Returns
    -------
    ndarray of complex
        The z-plane poles of the rounded realisation (section by section for ``"sos"``).
    """
    if real.form == "sos":
        a = rounded(real.sos[:, 3:], precision)
        out = []
        for a0, a1, a2 in a:
            out.extend(np.roots([a0, a1]) if a2 == 0 else np.roots([a0, a1, a2]))
        return np.asarray(out, complex)
    if real.form == "ss":
        return np.linalg.eigvals(rounded(real.A, precision)).astype(complex)
    a = rounded(real.a, precision)
    return np.roots(a).astype(complex)


def _continuous(z: np.ndarray, fs: float) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return 2.0 * fs * (z - 1.0) / (z + 1.0)


def report(real: Realisation, precision: str, max_shift: float = MAX_SHIFT) -> dict:
    """Pole sensitivity of ``real`` rounded to ``precision`` (see module doc); a JSON-ready dict.

    Parameters
    ----------
    real : Realisation
        The realisation to analyse.
    precision : {"double", "single"}
        Precision the coefficients are rounded to.
    max_shift : float
        Largest accepted relative move of an equivalent continuous pole (default
        :data:`MAX_SHIFT`, 1e-2).

    Returns
    -------
    dict
        ``precision``, ``form``, ``n_poles``, ``max_rel_pole_move`` (max |dp|/|p| in the
        z-plane), ``max_pole_radius``, ``max_s_shift`` (relative to max(|s|, 2 pi rad/s)),
        ``stable``, ``ok``, ``reason`` (empty when accepted) and ``max_shift``.

    Raises
    ------
    NanoposError
        If the rounded realisation has a different number of poles than the factored model.
    """
    exact = np.asarray(real.poles, complex)
    got = rounded_poles(real, precision)
    if got.size != exact.size:
        raise NanoposError(f"realisation has {got.size} poles, the factored model {exact.size}")
    if exact.size == 0:
        return {"precision": precision, "form": real.form, "n_poles": 0, "max_rel_pole_move": 0.0,
                "max_pole_radius": 0.0, "max_s_shift": 0.0, "stable": True, "ok": True, "reason": "",
                "max_shift": max_shift}
    cost = np.abs(exact[:, None] - got[None, :])
    i, j = linear_sum_assignment(cost)
    pe, pr = exact[i], got[j]
    rel = np.abs(pr - pe) / np.maximum(np.abs(pe), 1e-300)
    se, sr = _continuous(pe, real.fs_hz), _continuous(pr, real.fs_hz)
    finite = np.isfinite(se) & np.isfinite(sr)
    s_shift = np.abs(sr - se)[finite] / np.maximum(np.abs(se[finite]), 2 * math.pi)
    marginal = np.abs(pe) >= 1.0 - 1e-12
    out_strict = (~marginal) & (np.abs(pr) > 1.0 + 1e-12)
    out_marg = marginal & (np.abs(pr) > np.abs(pe) + MARGINAL_TOL)
    stable = not (out_strict.any() or out_marg.any())
    worst = float(s_shift.max()) if s_shift.size else 0.0
    reason = ""
    if not stable:
        reason = (f"rounded to {precision}, the {real.form} realisation is unstable "
                  f"(a pole at |z| = {np.abs(pr).max():.9g})")
    elif not worst <= max_shift:
        reason = (f"rounded to {precision}, a pole of the {real.form} realisation moves by {worst:.2g} "
                  f"(equivalent s-plane, relative), more than the {max_shift:g} accepted")
    return {"precision": precision, "form": real.form, "n_poles": int(exact.size),
            "max_rel_pole_move": float(rel.max()), "max_pole_radius": float(np.abs(pr).max()),
            "max_s_shift": worst, "stable": bool(stable), "ok": not reason, "reason": reason,
            "max_shift": max_shift}


def check(real: Realisation, precision: str, max_shift: float = MAX_SHIFT) -> dict:
    """:func:`report`, raising a one-line :class:`NanoposError` when the realisation is refused.

    Parameters
    ----------
    real : Realisation
        The realisation to check.
    precision : {"double", "single"}
        Precision the coefficients are rounded to.
    max_shift : float
        Largest accepted relative move of an equivalent continuous pole (default
        :data:`MAX_SHIFT`).

    Returns
    -------
    dict
        The :func:`report` of an accepted realisation.

    Raises
    ------
    NanoposError
        If the rounded realisation is unstable or a pole moves by more than ``max_shift``.
    """
    rep = report(real, precision, max_shift)
    if not rep["ok"]:
        hint = " (use --form sos)" if real.form != "sos" else " (use --precision double)"
        raise NanoposError(f"{real.description or 'controller'}: {rep['reason']}; refusing to export it{hint}")
    return rep


# ----------------------------------------------------------------------------- single-precision bound
def _gamma(n: int, u: float) -> float:
    return n * u / (1.0 - n * u)


def sos_error_bound(real: Realisation, e: np.ndarray, precision: str = "single") -> dict:
    """A first-order worst-case bound on |u_C - u_ref| of the SOS code in ``precision``.

    u_ref is the float64 cascade (:func:`nanopos.export.reference.sos_run`) on ``e`` [m]; u_C
    the generated code fed with ``e`` rounded to ``precision``.  The error splits exactly into

    1. the effect of rounding the coefficients, the gain and the input: the float64 cascade
       with rounded coefficients on the rounded input, minus u_ref (computed, ``coef``);
    2. the arithmetic rounding: each operation adds at most u |result| (u = 2^-24); per
       section and sample the local errors are at most E_y = gamma_2 max(|b0 x| + |z1|),
       E_1 = gamma_3 max(|b1 x| + |a1 y| + |z2|), E_2 = gamma_2 max(|b2 x| + |a2 y|); an error
       in y or z1 of section s reaches the output through g_s = (1/A_s) prod_{t>s} H_t and an
       error in z2 through z^-1 g_s, the input product k x through prod_t H_t, so
       |arith| <= sum_s ||g_s||_1 (E_y + E_1 + E_2) + ||g_0||_1 gamma_1 max|k e|
       with the l1 norms over the record length (an integrator's g grows linearly with it).

    Returns ``{"coef": max |coef_k|, "arith": the arithmetic bound, "bound": their sum}`` [V].

    Parameters
    ----------
    real : Realisation
        A realisation of form ``"sos"``.
    e : ndarray, shape (N,)
        Error sequence in m.
    precision : {"single", "double"}
        Precision of the generated code (default ``"single"``).

    Returns
    -------
    dict
        ``coef``, ``arith`` and ``bound``, each in V.
    """
    from nanopos.export.reference import sos_run, sos_states

    u = UNIT_ROUNDOFF[precision]
    e = np.asarray(e, float)
    sos, k = real.sos, real.gain
    ref = sos_run(sos, k, e)
    coef = sos_run(rounded(sos, precision), float(rounded(np.array([k]), precision)[0]), rounded(e, precision)) - ref
    x, z1, z2 = sos_states(sos, k, e)               # section inputs (n+1, N), states before each sample
    n = sos.shape[0]
    N = e.size
    imp = np.zeros(N)
    imp[0] = 1.0
    arith = 0.0
    for s in range(n):
        b0, b1, b2, _, a1, a2 = sos[s]
        xs, ys = x[s], x[s + 1]
        E = (_gamma(2, u) * np.max(np.abs(b0 * xs) + np.abs(z1[s]))
             + _gamma(3, u) * np.max(np.abs(b1 * xs) + np.abs(a1 * ys) + np.abs(z2[s]))
             + _gamma(2, u) * np.max(np.abs(b2 * xs) + np.abs(a2 * ys)))
        g = _noise_response(sos, s, imp)
        arith += np.sum(np.abs(g)) * E
    g0 = sos_run(sos, 1.0, imp)
    arith += np.sum(np.abs(g0)) * _gamma(1, u) * np.max(np.abs(k * e))
    return {"coef": float(np.max(np.abs(coef))), "arith": float(arith), "bound": float(np.max(np.abs(coef)) + arith)}


def _noise_response(sos: np.ndarray, s: int, imp: np.ndarray) -> np.ndarray:
    """Impulse response of (1/A_s(z)) prod_{t>s} H_t(z) over len(imp) samples."""
    from scipy import signal

    g = signal.lfilter([1.0], sos[s, 3:] if sos[s, 5] != 0 else sos[s, 3:5], imp)
    if s + 1 < sos.shape[0]:
        g = signal.sosfilt(sos[s + 1:], g)
    return g
