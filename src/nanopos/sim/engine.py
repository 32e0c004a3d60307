"""Sampled-data simulation engine: continuous plant under a discrete controller.

The loop runs at the controller rate fs (10 kHz).  Each sample k:

1. the sensors read the plant output at t_k (quantized encoder + jitter, optional
   capacitance probe summed with it, output disturbance, thermal scale factor);
2. the discrete controller (Tustin, Eq. (3.2)/(5.3)) maps e_k = r_k - y_k to u_k, in strict
   IEEE arithmetic (:func:`controller_update`, the order of the C code ``nanopos export c`` writes);
   with ``delay=1`` the command computed at k is applied at k+1 (computation delay);
3. the DAC quantizes and clips u (saturation counted), the amplifier distortion
   polynomial and input-referred noise are applied;
4. the plant, discretised *exactly* by zero-order hold at fs/n_sub, advances over the
   sample; position-dependent actuator terms (K_t(x), reluctance force, back-EMF
   non-uniformity) enter as extra inputs re-evaluated at every sub-step.

Everything runs inside one numba kernel (``cache=True``) over a whole experiment; the
state is returned so that the next call continues from it (periodic operation).
"""

from __future__ import annotations

import math

import control
import numpy as np
from numba import njit
from scipy.linalg import expm

from nanopos.errors import NanoposError


# ----------------------------------------------------------------------------- discretisation
def zoh_matrices(sys: control.StateSpace, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Exact ZOH discretisation (Ad, Bd, C, D) of a continuous state-space system, step ``dt`` [s].

    Uses the block matrix exponential expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]].

    Parameters
    ----------
    sys : control.StateSpace
        Continuous system (n states, m inputs).
    dt : float
        Step [s], > 0.

    Returns
    -------
    Ad : numpy.ndarray, shape (n, n)
        Discrete state matrix.
    Bd : numpy.ndarray, shape (n, m)
        Discrete input matrix.
    C : numpy.ndarray
        Output matrix (a copy of ``sys.C``).
    D : numpy.ndarray
        Feedthrough matrix (a copy of ``sys.D``).

    Raises
    ------
    NanoposError
        If ``dt`` is not positive.
    """
    if not dt > 0:
        raise NanoposError(f"time step must be positive [s], got {dt!r}")
    A, B = np.asarray(sys.A, float), np.asarray(sys.B, float)
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * dt
    M[:n, n:] = B * dt
    E = expm(M)
    return E[:n, :n].copy(), E[:n, n:].copy(), np.asarray(sys.C, float).copy(), np.asarray(sys.D, float).copy()


def sample_checked(sys, dt: float, method: str, what: str = "controller"):
    """``control.sample_system(sys, dt, method)``; an ill-conditioned conversion (scipy's
    LinAlgWarning, e.g. a coefficient near 1e-300 or a pole at the Tustin point s = 2/dt) is a
    one-line :class:`NanoposError` naming ``what`` instead of a warning and a meaningless system.

    Parameters
    ----------
    sys : control.LTI
        Continuous system.
    dt : float
        Sample time [s].
    method : str
        Conversion method of :func:`control.sample_system` (e.g. ``"tustin"``, ``"zoh"``).
    what : str, default "controller"
        What the system is, for the message.

    Returns
    -------
    control.LTI
        The discrete system, sample time ``dt``.

    Raises
    ------
    NanoposError
        If the conversion is ill-conditioned or fails.
    """
    import warnings

    from scipy.linalg import LinAlgWarning

    with warnings.catch_warnings():
        warnings.simplefilter("error", LinAlgWarning)
        try:
            return control.sample_system(sys, dt, method=method)
        except (LinAlgWarning, np.linalg.LinAlgError, ValueError) as exc:
            why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise NanoposError(f"the {what} cannot be discretised at {1.0 / dt:g} Hz ({why}): check its "
                               "coefficients") from None


def closed_loop_spectral_radius(Ap, Bp, Cp, Ac, Bc, Cc, Dc, n_axes: int, delay: int = 0,
                                fs: float = 1.0) -> tuple[float, float]:
    """Largest |pole| of the sampled loop (plant Ap, Bp, Cp by ZOH; controller Ac, Bc, Cc, Dc;
    unity negative feedback on the first ``n_axes`` inputs/outputs; ``delay`` 0 or 1 sample of
    computation delay) and the frequency [Hz] of that pole at the sample rate ``fs`` [Hz].
    Below 1: stable.

    Parameters
    ----------
    Ap, Bp, Cp : numpy.ndarray
        Discrete (ZOH) plant matrices; the first ``n_axes`` inputs are the commands and the
        first ``n_axes`` outputs the positions.
    Ac, Bc, Cc, Dc : numpy.ndarray
        Discrete controller matrices (``n_axes`` errors -> ``n_axes`` commands).
    n_axes : int
        Number of fed-back channels.
    delay : int, default 0
        Computation delay: 0 or 1 sample.
    fs : float, default 1.0
        Sample rate [Hz], for the pole frequency.

    Returns
    -------
    radius : float
        Largest |pole| of the closed loop.
    f_hz : float
        Frequency of that pole [Hz] (|angle| fs / 2 pi).
    """
    nc, nx, nu = Ac.shape[0], Ap.shape[0], n_axes
    B, Cy = Bp[:, :nu], Cp[:nu]
    if delay:               # the command of sample k is applied at k + 1
        A = np.block([[Ap, np.zeros((nx, nc)), B], [-Bc @ Cy, Ac, np.zeros((nc, nu))],
                      [-Dc @ Cy, Cc, np.zeros((nu, nu))]])
    else:
        A = np.block([[Ap - B @ Dc @ Cy, B @ Cc], [-Bc @ Cy, Ac]])
    lam = np.linalg.eigvals(A)
    k = int(np.argmax(np.abs(lam)))
    return float(abs(lam[k])), float(abs(np.angle(lam[k])) * fs / (2 * math.pi))


def discrete_controller(C, dt: float, method: str = "tustin") -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Discrete state-space matrices of the controller ``C`` (continuous TF/SS or discrete).

    Parameters
    ----------
    C : control.TransferFunction or control.StateSpace
        The controller: continuous (discretised with ``method``) or discrete with sample time
        ``dt``.
    dt : float
        Loop sample time [s].
    method : str, default "tustin"
        Discretisation of a continuous controller (:func:`control.sample_system`).

    Returns
    -------
    A, B, C, D : numpy.ndarray
        Discrete state-space matrices.

    Raises
    ------
    NanoposError
        If ``C`` is not a TransferFunction/StateSpace, its sample time differs from ``dt``, or
        it cannot be discretised.
    """
    if isinstance(C, control.TransferFunction) or isinstance(C, control.StateSpace):
        if control.isdtime(C, strict=True):
            if abs(C.dt - dt) > 1e-12 * dt:
                raise NanoposError(f"controller sample time {C.dt} s does not match the loop's {dt} s")
            Cd = C
        else:
            Cd = sample_checked(C, dt, method, "controller")
        ss = control.ss(Cd)
        return (np.asarray(ss.A, float), np.asarray(ss.B, float), np.asarray(ss.C, float),
                np.asarray(ss.D, float))
    raise NanoposError(f"controller must be a python-control TransferFunction or StateSpace, got {type(C).__name__}")


def modal_form(A: np.ndarray, B: np.ndarray, C: np.ndarray, max_cond: float = 1e8):
    """Real modal (block-diagonal) similarity transform of a discrete system (A, B, C).

    A = T J T^-1 with J made of 1x1 (real eigenvalue) and 2x2 [[a, b], [-b, a]] blocks; returns
    (J, T^-1 B, C T, T).  The same input/output map with at most two nonzeros per row of J, so
    the per-sample update costs O(n) instead of O(n^2).  Falls back to the identity transform
    (returns the input) if the eigenvector matrix is worse conditioned than ``max_cond``.

    Parameters
    ----------
    A : numpy.ndarray, shape (n, n)
        Discrete state matrix.
    B : numpy.ndarray, shape (n, m)
        Input matrix.
    C : numpy.ndarray, shape (p, n)
        Output matrix.
    max_cond : float, default 1e8
        Largest condition number of the transform accepted.

    Returns
    -------
    J : numpy.ndarray, shape (n, n)
        Block-diagonal state matrix (or ``A``).
    B : numpy.ndarray, shape (n, m)
        T^-1 B (or ``B``).
    C : numpy.ndarray, shape (p, n)
        C T (or ``C``).
    T : numpy.ndarray, shape (n, n)
        The transform: original state = T x modal state (identity on fallback).
    """
    n = A.shape[0]
    if n == 0:
        return A, B, C, np.eye(0)
    lam, V = np.linalg.eig(A)
    order = np.lexsort((np.imag(lam), np.real(lam)))
    lam, V = lam[order], V[:, order]
    T = np.zeros((n, n))
    J = np.zeros((n, n))
    j = 0
    used = np.zeros(n, bool)
    for k in range(n):
        if used[k]:
            continue
        if abs(lam[k].imag) <= 1e-12 * max(1.0, abs(lam[k])):
            T[:, j] = V[:, k].real / np.linalg.norm(V[:, k].real)
            J[j, j] = lam[k].real
            used[k] = True
            j += 1
        else:
            # partner: the conjugate
            cand = [m for m in range(n) if not used[m] and m != k]
            m = min(cand, key=lambda m: abs(lam[m] - np.conj(lam[k])))
            lk = lam[k] if lam[k].imag > 0 else lam[m]
            vk = V[:, k] if lam[k].imag > 0 else V[:, m]
            sc = np.linalg.norm(vk)
            T[:, j], T[:, j + 1] = vk.real / sc, vk.imag / sc
            J[j, j] = J[j + 1, j + 1] = lk.real
            J[j, j + 1], J[j + 1, j] = lk.imag, -lk.imag
            used[k] = used[m] = True
            j += 2
    if np.linalg.cond(T) > max_cond:
        return A, B, C, np.eye(n)
    Ti = np.linalg.inv(T)
    Jc = Ti @ A @ T
    if np.max(np.abs(Jc - J)) > 1e-9 * max(1.0, np.max(np.abs(J))):
        return A, B, C, np.eye(n)
    return J, Ti @ B, C @ T, T


def row_ranges(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and one-past-last nonzero column of each row of ``A`` (int64 arrays)."""
    n = A.shape[0]
    lo = np.zeros(n, np.int64)
    hi = np.zeros(n, np.int64)
    for j in range(n):
        nz = np.nonzero(A[j])[0]
        if nz.size:
            lo[j], hi[j] = nz[0], nz[-1] + 1
    return lo, hi


def block_diag_ss(mats: list[tuple[np.ndarray, ...]]):
    """Block-diagonal stacking of discrete (A, B, C, D) tuples (independent channels)."""
    from scipy.linalg import block_diag

    return tuple(block_diag(*[m[i] for m in mats]) for i in range(4))


# ----------------------------------------------------------------------------- kernel
@njit(cache=True, fastmath=True)
def _round_to(x, q):
    if q <= 0.0:                 # no quantization
        return x
    return q * np.round(x / q)


# fastmath=False explicitly: a callee that leaves it unset inherits its caller's (numba's
# ``inherit_if_not_set("fastmath")``), and the fastmath kernel would contract it to FMAs
@njit(cache=True, nogil=True, fastmath=False)
def controller_update(Ac, Bc, Cc, Dc, xc, e, u, tmp):
    """One sample of the discrete controller: u = Cc xc + Dc e, then xc = Ac xc + Bc e.

    Strict IEEE double arithmetic, each sum accumulated left to right from 0.0 (the state terms,
    then the error terms), every product rounded before it is added: the order of the C code that
    ``nanopos export c --form ss`` writes (:mod:`nanopos.export.ccode`), so the compiled
    controller reproduces the twin's command bit for bit.  Compiled without ``fastmath`` on
    purpose (no contraction to FMA, no reassociation), also when called from the fastmath
    :func:`loop_kernel`, whose other arithmetic keeps it.  Mutates xc, u, tmp (scratch, len(xc)).

    Parameters
    ----------
    Ac, Bc, Cc, Dc : numpy.ndarray
        Discrete controller matrices, shapes (nxc, nxc), (nxc, nch), (nch, nxc), (nch, nch).
    xc : numpy.ndarray, shape (nxc,)
        Controller state; updated in place.
    e : numpy.ndarray, shape (nch,)
        Tracking errors of this sample [m].
    u : numpy.ndarray, shape (nch,)
        Output: the commands of this sample [V].
    tmp : numpy.ndarray, shape (nxc,)
        Scratch space.
    """
    nch = u.shape[0]
    nxc = xc.shape[0]
    for c in range(nch):
        s = 0.0
        for j in range(nxc):
            s += Cc[c, j] * xc[j]
        for i in range(nch):
            s += Dc[c, i] * e[i]
        u[c] = s
    for j in range(nxc):
        s = 0.0
        for i in range(nxc):
            s += Ac[j, i] * xc[i]
        for i in range(nch):
            s += Bc[j, i] * e[i]
        tmp[j] = s
    for j in range(nxc):
        xc[j] = tmp[j]


@njit(cache=True, fastmath=True, nogil=True)
def loop_kernel(rf, u_ol, n_amp, n_s1, n_s2, d_out,
                Ac, Bc, Cc, Dc, xc,
                Ap, Bp, Cp, xp, n_sub, rlo, rhi,
                closed, delay, u_prev,
                dac_q, dac_lo, dac_hi,
                dist2, dist3, rail,
                nl_on, kt0, kt_poly, fr_poly,
                q1, q2, kappa, probe_lo, probe_hi, scale,
                y_meas, y_true, u_out, aux):
    """Run the sampled loop over len(rf) samples (see module doc).  Mutates xc, xp, u_prev.

    rail (nch,): the amplifier's supply rail referred to its input [V] (supply voltage / gain;
    inf for none): the amplifier command is clipped there, so a voltage-mode output that follows
    it through its first-order bandwidth never exceeds the supply.
    rlo/rhi: nonzero column range of each row of Ap (see :func:`modal_form`, :func:`row_ranges`).
    Shapes (nch channels): rf, u_ol, n_amp, n_s1, n_s2, d_out: (N, nch); controller (Ac..Dc)
    acts on nch errors; plant inputs are [command (nch), force (nch), voltage (nch)], plant
    outputs [position, current, velocity, drive voltage] x nch.  kt_poly/fr_poly: (nch, P)
    polynomial coefficients (ascending, x^1.. for K_t(x)/K_t0 - 1; x^0.. for the reluctance
    force [N]).  Returns counts [dac saturations, probe out-of-range, supply-rail saturations].

    Parameters
    ----------
    rf : numpy.ndarray, shape (N, nch)
        Loop reference [m] (closed loop).
    u_ol : numpy.ndarray, shape (N, nch)
        Open-loop command [V] (used when ``closed`` is false).
    n_amp : numpy.ndarray, shape (N, nch)
        Amplifier input-referred noise [V].
    n_s1 : numpy.ndarray, shape (N, nch)
        Encoder reading noise (jitter, thermal drift) [m].
    n_s2 : numpy.ndarray, shape (N, nch)
        Capacitance-probe reading noise [m].
    d_out : numpy.ndarray, shape (N, nch)
        Output disturbance added to the true position [m].
    Ac, Bc, Cc, Dc : numpy.ndarray
        Discrete controller matrices (nch errors -> nch commands).
    xc : numpy.ndarray, shape (nxc,)
        Controller state; updated in place.
    Ap, Bp, Cp : numpy.ndarray
        Plant matrices discretised by ZOH at the sub-step fs/n_sub (modal form).
    xp : numpy.ndarray, shape (nxp,)
        Plant state; updated in place.
    n_sub : int
        ZOH sub-steps per sample.
    rlo, rhi : numpy.ndarray of int64, shape (nxp,)
        Nonzero column range of each row of ``Ap``.
    closed : bool
        Closed loop (controller on ``rf``) or open loop (``u_ol``).
    delay : bool
        One-sample computation delay.
    u_prev : numpy.ndarray, shape (nch,)
        Command of the previous sample [V] (delay); updated in place.
    dac_q : float
        DAC step [V] (<= 0: no quantization).
    dac_lo, dac_hi : float
        DAC output range [V].
    dist2, dist3 : numpy.ndarray, shape (nch,)
        Amplifier distortion coefficients: u + dist2 u^2 + dist3 u^3 (u in V).
    rail : numpy.ndarray, shape (nch,)
        Supply rail referred to the amplifier input [V] (inf: none).
    nl_on : bool
        Apply the position-dependent actuator terms.
    kt0 : numpy.ndarray, shape (nch,)
        Nominal force constant [N/A].
    kt_poly : numpy.ndarray, shape (nch, P)
        Coefficients of K_t(x)/K_t0 - 1 in x^1..x^P [1/m^p].
    fr_poly : numpy.ndarray, shape (nch, P)
        Coefficients of the reluctance force in x^0.. [N/m^p].
    q1 : float
        Encoder quantization step [m] (<= 0: none).
    q2 : float
        Capacitance-probe quantization step [m] (<= 0: none).
    kappa : float
        Fraction of the position read by the probe (0: encoder only); the encoder reads
        (1 - kappa).
    probe_lo, probe_hi : float
        Probe reading range [m] (clipped, counted).
    scale : float
        Encoder scale factor (thermal expansion), 1/(1 + alpha dT).
    y_meas : numpy.ndarray, shape (N, nch)
        Output: measured position [m].
    y_true : numpy.ndarray, shape (N, nch)
        Output: true position (with the output disturbance) [m].
    u_out : numpy.ndarray, shape (N, nch)
        Output: DAC output = amplifier command [V].
    aux : numpy.ndarray, shape (N, n_outputs)
        Output: all plant outputs at each sample (position, current, velocity, drive voltage).

    Returns
    -------
    numpy.ndarray of int64, shape (3,)
        Counts of DAC saturations, probe out-of-range samples and supply-rail saturations.
    """
    N = rf.shape[0]
    nch = rf.shape[1]
    nxc = xc.shape[0]
    nxp = xp.shape[0]
    nin = Bp.shape[1]
    nout = Cp.shape[0]
    e = np.zeros(nch)
    u = np.zeros(nch)
    uin = np.zeros(nin)
    yp = np.zeros(nout)
    tmp_c = np.zeros(nxc)
    tmp_p = np.zeros(nxp)
    n_dac = 0
    n_probe = 0
    n_rail = 0
    P1 = kt_poly.shape[1]
    P2 = fr_poly.shape[1]
    # without the position-dependent actuator terms the force and voltage inputs stay zero:
    # only the command inputs enter the plant update
    nin_on = nin if nl_on else min(nin, nch)
    for k in range(N):
        # plant outputs at t_k
        for o in range(nout):
            s = 0.0
            for j in range(nxp):
                s += Cp[o, j] * xp[j]
            yp[o] = s
            aux[k, o] = s
        # sensors
        for c in range(nch):
            xt = yp[c] + d_out[k, c]
            y_true[k, c] = xt
            a = xt * (1.0 - kappa) * scale + n_s1[k, c]
            ym = _round_to(a, q1)
            if kappa != 0.0:
                b = _round_to(kappa * xt + n_s2[k, c], q2)
                if b < probe_lo:
                    b = probe_lo
                    n_probe += 1
                elif b > probe_hi:
                    b = probe_hi
                    n_probe += 1
                ym += b
            y_meas[k, c] = ym
            e[c] = rf[k, c] - ym
        # controller: strict IEEE, in the generated C code's order (see controller_update)
        if closed:
            controller_update(Ac, Bc, Cc, Dc, xc, e, u, tmp_c)
        else:
            for c in range(nch):
                u[c] = u_ol[k, c]
        # delay, DAC, amplifier distortion + noise
        for c in range(nch):
            uc = u[c]
            if delay:
                ua = u_prev[c]
                u_prev[c] = uc
            else:
                ua = uc
            v = _round_to(ua, dac_q)
            if v < dac_lo:
                v = dac_lo
                n_dac += 1
            elif v > dac_hi:
                v = dac_hi
                n_dac += 1
            u_out[k, c] = v
            ui = v + dist2[c] * v * v + dist3[c] * v * v * v + n_amp[k, c]
            if ui > rail[c]:
                ui = rail[c]
                n_rail += 1
            elif ui < -rail[c]:
                ui = -rail[c]
                n_rail += 1
            uin[c] = ui
        # plant over the sample, n_sub exact ZOH sub-steps
        for sub in range(n_sub):
            if sub > 0:
                for o in range(nout):
                    s = 0.0
                    for j in range(nxp):
                        s += Cp[o, j] * xp[j]
                    yp[o] = s
            if nl_on:
                for c in range(nch):
                    x = yp[c]
                    cur = yp[nch + c]
                    vel = yp[2 * nch + c]
                    dk = 0.0
                    xn = 1.0
                    for p in range(P1):
                        xn *= x
                        dk += kt_poly[c, p] * xn
                    fr = 0.0
                    xn = 1.0
                    for p in range(P2):
                        fr += fr_poly[c, p] * xn
                        xn *= x
                    uin[nch + c] = kt0[c] * dk * cur + fr
                    uin[2 * nch + c] = -kt0[c] * dk * vel
            for j in range(nxp):
                s = 0.0
                for i in range(rlo[j], rhi[j]):
                    s += Ap[j, i] * xp[i]
                for i in range(nin_on):
                    s += Bp[j, i] * uin[i]
                tmp_p[j] = s
            for j in range(nxp):
                xp[j] = tmp_p[j]
    out = np.zeros(3, dtype=np.int64)
    out[0] = n_dac
    out[1] = n_probe
    out[2] = n_rail
    return out



@njit(cache=True, nogil=True)
def current_drive_electrical(cur, vel, R, L, Ke, dt, volt, power):
    """Drive voltage and coil power of a current-mode drive, in one pass over the samples.

    volt = R i + L di/dt + K_e v and power = i^2 R per channel c (R, L, K_e: (nch,)), with di/dt
    as :func:`numpy.gradient` takes it at spacing ``dt`` (central differences inside, one-sided at
    the two ends, zero for a single sample): the same operations in the same order as the numpy
    expressions, so the same numbers.  cur, vel, volt, power: (N, nch).

    Parameters
    ----------
    cur : numpy.ndarray, shape (N, nch)
        Coil current [A].
    vel : numpy.ndarray, shape (N, nch)
        Velocity [m/s].
    R : numpy.ndarray, shape (nch,)
        Coil resistance [ohm].
    L : numpy.ndarray, shape (nch,)
        Coil inductance [H].
    Ke : numpy.ndarray, shape (nch,)
        Back-EMF constant [V s/m].
    dt : float
        Sample spacing [s].
    volt : numpy.ndarray, shape (N, nch)
        Output: drive voltage [V].
    power : numpy.ndarray, shape (N, nch)
        Output: coil power [W].
    """
    n, nch = cur.shape
    h2 = 2.0 * dt
    for k in range(n):
        for c in range(nch):
            if n < 2:
                d = 0.0
            elif k == 0:
                d = (cur[1, c] - cur[0, c]) / dt
            elif k == n - 1:
                d = (cur[k, c] - cur[k - 1, c]) / dt
            else:
                d = (cur[k + 1, c] - cur[k - 1, c]) / h2
            i = cur[k, c]
            volt[k, c] = i * R[c] + d * L[c] + vel[k, c] * Ke[c]
            power[k, c] = i * i * R[c]
