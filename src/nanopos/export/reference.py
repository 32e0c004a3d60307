"""float64 reference runs of the exported realisations, in the generated code's operation order.

``sos_run`` is :func:`scipy.signal.sosfilt` on k e (direct form II transposed: y = b0 x + z1,
z1 = b1 x - a1 y + z2, z2 = b2 x - a2 y), the order the generated SOS code uses; ``ss_run`` is
the controller part of the twin's loop kernel (:func:`nanopos.sim.engine.loop_kernel`: u = sum_j
C_j x_j + D e, then x = A x + B e, compiled with numba ``fastmath`` as the kernel is);
``ss_run_strict`` the same without ``fastmath`` (left-to-right sums, the C code's order).
``run_with_limits`` adds the saturation and the clamping anti-windup of the generated code.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy import signal


def sos_run(sos: np.ndarray, k: float, e: np.ndarray) -> np.ndarray:
    """Output [V] of the SOS cascade with input gain ``k`` on ``e`` [m], from rest (float64)."""
    return signal.sosfilt(np.asarray(sos, float), k * np.asarray(e, float))


@njit(cache=True)
def _sos_states(sos, k, e, x, z1, z2):
    n = sos.shape[0]
    w1 = np.zeros(n)
    w2 = np.zeros(n)
    for t in range(e.shape[0]):
        v = k * e[t]
        x[0, t] = v
        for s in range(n):
            z1[s, t] = w1[s]
            z2[s, t] = w2[s]
            y = sos[s, 0] * v + w1[s]
            w1[s] = sos[s, 1] * v - sos[s, 4] * y + w2[s]
            w2[s] = sos[s, 2] * v - sos[s, 5] * y
            v = y
            x[s + 1, t] = v


def sos_states(sos: np.ndarray, k: float, e: np.ndarray):
    """Section inputs/outputs x (n+1, N) and the states z1, z2 (n, N) before each sample."""
    e = np.ascontiguousarray(e, float)
    n, N = sos.shape[0], e.size
    x, z1, z2 = np.empty((n + 1, N)), np.empty((n, N)), np.empty((n, N))
    _sos_states(np.ascontiguousarray(sos, float), float(k), e, x, z1, z2)
    return x, z1, z2


def _ss_loop(A, B, C, D, e, u):
    n = A.shape[0]
    x = np.zeros(n)
    tmp = np.zeros(n)
    for t in range(e.shape[0]):
        s = 0.0
        for j in range(n):
            s += C[0, j] * x[j]
        s += D[0, 0] * e[t]
        u[t] = s
        for j in range(n):
            s = 0.0
            for i in range(n):
                s += A[j, i] * x[i]
            s += B[j, 0] * e[t]
            tmp[j] = s
        for j in range(n):
            x[j] = tmp[j]


_ss_fast = njit(cache=True, fastmath=True)(_ss_loop)
_ss_strict = njit(cache=True)(_ss_loop)


def _ss_call(fn, A, B, C, D, e):
    e = np.ascontiguousarray(e, float)
    u = np.empty_like(e)
    fn(*(np.ascontiguousarray(m, float) for m in (A, B, C, D)), e, u)
    return u


def ss_run(A, B, C, D, e: np.ndarray) -> np.ndarray:
    """Output [V] of the twin's controller arithmetic (numba, fastmath as in the loop kernel)."""
    return _ss_call(_ss_fast, A, B, C, D, e)


def ss_run_strict(A, B, C, D, e: np.ndarray) -> np.ndarray:
    """As :func:`ss_run` with strict IEEE left-to-right sums (the generated code's order)."""
    return _ss_call(_ss_strict, A, B, C, D, e)


def run_with_limits(real, e: np.ndarray, lo: float, hi: float, sign: float) -> np.ndarray:
    """float64 run of ``real`` (sos or ss) with the output clipped to [lo, hi] [V] and clamping.

    Clamping anti-windup as generated: while the output is clipped and the error pushes it
    further out (sign * e > 0 at the upper limit, < 0 at the lower), the states are not updated.
    """
    e = np.asarray(e, float)
    u = np.empty_like(e)
    if real.form == "sos":
        sos, k = real.sos, real.gain
        w = np.zeros((sos.shape[0], 2))
    else:
        x = np.zeros(real.A.shape[0])
    for t, et in enumerate(e):
        if real.form == "sos":
            v = [k * et]
            for s in range(sos.shape[0]):
                v.append(sos[s, 0] * v[s] + w[s, 0])
            out = v[-1]
        else:
            out = float(real.C[0] @ x + real.D[0, 0] * et)
        freeze = (out > hi and sign * et > 0) or (out < lo and sign * et < 0)
        u[t] = min(max(out, lo), hi)
        if freeze:
            continue
        if real.form == "sos":
            for s in range(sos.shape[0]):
                w[s, 0] = sos[s, 1] * v[s] - sos[s, 4] * v[s + 1] + w[s, 1]
                w[s, 1] = sos[s, 2] * v[s] - sos[s, 5] * v[s + 1]
        else:
            x = real.A @ x + real.B[:, 0] * et
    return u
