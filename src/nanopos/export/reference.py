"""float64 reference runs of the exported realisations, in the generated code's operation order.

``sos_run`` is :func:`scipy.signal.sosfilt` on k e (direct form II transposed: y = b0 x + z1,
z1 = b1 x - a1 y + z2, z2 = b2 x - a2 y), the order the generated SOS code uses; ``ss_run`` is
the twin's own controller arithmetic, :func:`nanopos.sim.engine.controller_update` (the function
the loop kernel calls: u = sum_j C_j x_j + D e, then x = A x + B e, strict IEEE, left-to-right
sums), which is also the order of the generated SS code.
``run_with_limits`` adds the saturation and the clamping anti-windup of the generated code."""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy import signal

from nanopos.errors import NanoposError
from nanopos.sim.engine import controller_update


def sos_run(sos: np.ndarray, k: float, e: np.ndarray) -> np.ndarray:
    """Output [V] of the SOS cascade with input gain ``k`` on ``e`` [m], from rest (float64).

    Parameters
    ----------
    sos : ndarray, shape (n, 6)
        Second-order sections ``[b0 b1 b2 1 a1 a2]`` (unit gain), as in
        :attr:`nanopos.export.realise.Realisation.sos`.
    k : float
        Input gain applied to ``e`` before the first section, in V/m.
    e : ndarray, shape (N,)
        Error sequence in m, one sample per loop period.

    Returns
    -------
    ndarray, shape (N,)
        Command in V.
    """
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
    """Section inputs/outputs x (n+1, N) and the states z1, z2 (n, N) before each sample.

    Parameters
    ----------
    sos : ndarray, shape (n, 6)
        Second-order sections ``[b0 b1 b2 1 a1 a2]`` (unit gain).
    k : float
        Input gain applied to ``e`` before the first section, in V/m.
    e : ndarray, shape (N,)
        Error sequence in m.

    Returns
    -------
    x : ndarray, shape (n + 1, N)
        ``x[0]`` is ``k * e`` and ``x[s + 1]`` the output of section ``s``; the last row is the
        command in V.
    z1, z2 : ndarray, shape (n, N)
        The two direct-form II transposed states of each section before each sample.
    """
    e = np.ascontiguousarray(e, float)
    n, N = sos.shape[0], e.size
    x, z1, z2 = np.empty((n + 1, N)), np.empty((n, N)), np.empty((n, N))
    _sos_states(np.ascontiguousarray(sos, float), float(k), e, x, z1, z2)
    return x, z1, z2


# not cached: numba's cache is keyed on this file only, so a cached copy would keep an old
# controller_update (engine.py) compiled into it
@njit(cache=False, fastmath=False)
def _ss_loop(A, B, C, D, e, u):
    # one sample at a time through the kernel's own controller function (SISO: 1-element e, u)
    x = np.zeros(A.shape[0])
    tmp = np.zeros(A.shape[0])
    ek = np.zeros(1)
    uk = np.zeros(1)
    for t in range(e.shape[0]):
        ek[0] = e[t]
        controller_update(A, B, C, D, x, ek, uk, tmp)
        u[t] = uk[0]


def ss_run(A, B, C, D, e: np.ndarray) -> np.ndarray:
    """Output [V] of the twin's controller arithmetic on ``e`` [m], from rest (float64).

    The same compiled function as the loop kernel's (:func:`nanopos.sim.engine.controller_update`),
    so equal bit for bit to the command the twin computes from the same error sequence.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Discrete state matrix of the controller.
    B : array_like, shape (n, 1)
        Input matrix (error in m to state).
    C : array_like, shape (1, n)
        Output matrix (state to command in V).
    D : array_like, shape (1, 1)
        Feed-through from error [m] to command [V], in V/m.
    e : ndarray, shape (N,)
        Error sequence in m.

    Returns
    -------
    ndarray, shape (N,)
        Command in V.
    """
    e = np.ascontiguousarray(e, float)
    u = np.empty_like(e)
    _ss_loop(*(np.ascontiguousarray(m, float) for m in (A, B, C, D)), e, u)
    return u


def run_with_limits(real, e: np.ndarray, lo: float, hi: float, sign: float) -> np.ndarray:
    """float64 run of ``real`` (sos or ss) with the output clipped to ``[lo, hi]`` [V] and clamping.

    Clamping anti-windup as generated: while the output is clipped and the error pushes it
    further out (sign * e > 0 at the upper limit, < 0 at the lower), the states are not updated.

    Parameters
    ----------
    real : Realisation
        A :class:`nanopos.export.realise.Realisation` of form ``"sos"`` or ``"ss"`` (the forms
        the C code is generated in; ``"tf"`` is refused).
    e : ndarray, shape (N,)
        Error sequence in m.
    lo, hi : float
        Lower and upper output limit in V.
    sign : float
        Sign of the controller's low-frequency action (e.g.
        :meth:`~nanopos.export.realise.Realisation.integrator_sign`), which decides when the
        error pushes a clipped output further out.

    Returns
    -------
    ndarray, shape (N,)
        Clipped command in V.

    Raises
    ------
    NanoposError
        If ``real`` is not of form ``"sos"`` or ``"ss"``.
    """
    if real.form not in ("sos", "ss"):
        raise NanoposError(f"run_with_limits runs the generated forms sos and ss, got '{real.form}'")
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
