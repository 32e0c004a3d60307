"""Modes, zeros, NMP count/margin/damping, residue screen, modal expansion, zero loci (§4.4-4.5).

All numerics are batched over ``B`` models (leading axis) with numpy's stacked linear algebra.

Zeros of an undamped SISO transfer function ``G(s) = c (M s^2 + K)^-1 b`` are found in
``mu = s^2`` from the (n-1)x(n-1) pencil ``N_b^T (K + mu M) N_c`` (``N_b`` spans null(b^T),
``N_c`` spans null(c)): a real negative ``mu`` is a pair of zeros on the imaginary axis, a
complex ``mu`` a zero quartet (one NMP complex pair), a positive ``mu`` a real NMP pair.
With stiffness-proportional damping ``D = beta K`` the same pencil gives
``s^2 = mu (1 + beta s)``; a zero crosses the imaginary axis at
``beta* = |Im nu| / sqrt(Re nu)``, ``nu = -1/mu``, which is the smallest damping that
makes that zero minimum phase.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from nanopos.errors import NanoposError
from nanopos.flexure import library as _lib
from nanopos.flexure import mechanism as _m
from nanopos.flexure import pfm as _pfm

TWO_PI = 2.0 * np.pi
#: |Re z|/|z| below which a zero is taken to lie on the imaginary axis (numerical noise of
#: exact pole-zero cancellations is ~1e-8; the thesis' NMP zeros have margins ~1e-3..1e-1)
MARGIN_TOL = 1e-6


@dataclass
class FlexureModel:
    """A mechanism linearised at one or more operating points (batched ``lin``).

    Attributes
    ----------
    mech : Mechanism
        The built mechanism.
    compiled : Compiled
        Its compiled arrays.
    equilibrium : Equilibrium
        Static equilibria at the operating points (batched).
    lin : Linearized
        Linearised models (batched over B).
    y_op : numpy.ndarray, shape (B,) or (B, k)
        Operating-point values [m].
    m_factor : numpy.ndarray, shape (B, n_stage)
        Stage mass factors [-].
    k_factor : numpy.ndarray, shape (B, n_pfm)
        PFM stiffness factors [-].
    """

    mech: _m.Mechanism
    compiled: _m.Compiled
    equilibrium: _m.Equilibrium
    lin: _m.Linearized
    y_op: np.ndarray            # operating-point values [m], (B,)
    m_factor: np.ndarray        # (B, n_stage)
    k_factor: np.ndarray        # (B, n_pfm)

    def siso(self, input: str | None = None, output: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(b, c) of one input/output pair, batched: (B, n), (B, n).

        Parameters
        ----------
        input : str, optional
            Input (load) name; None: the mechanism's default input.
        output : str, optional
            Output (measured coordinate) name; None: the default output.

        Returns
        -------
        b : numpy.ndarray
            Input vectors in reduced coordinates, shape (B, n).
        c : numpy.ndarray
            Output vectors in reduced coordinates, shape (B, n).
        """
        i = self.mech.input_index(input)
        o = self.mech.output_index(output)
        return self.lin.b[:, :, i], self.lin.c[:, o, :]


def compile_description(desc_or_name) -> _m.Compiled:
    """Build and compile a description dict, a bundled name or a TOML path.

    Parameters
    ----------
    desc_or_name : Mapping, str or pathlib.Path
        Description dict, bundled mechanism name or TOML path.

    Returns
    -------
    Compiled
        The compiled mechanism.

    Raises
    ------
    NanoposError
        If the description is invalid.
    """
    desc = desc_or_name if isinstance(desc_or_name, Mapping) else _lib.description(desc_or_name)
    return _m.compile_mechanism(_m.build(desc))


def linear_models(cm: _m.Compiled, y_op=None, m_factor=None, k_factor=None, *, geometric: bool = True,
                  op_inputs: Sequence[str] | None = None, op_outputs: Sequence[str] | None = None,
                  check: bool = True) -> FlexureModel:
    """Static equilibrium + linearisation for a batch of operating points and asymmetries.

    ``y_op`` [m], shape (B,) or (B, k): operating-point values of the outputs ``op_outputs``
    (default: the description's ``operating_point.output``) reached by loads on
    ``op_inputs`` (default ``operating_point.input``); e.g. for the XY mechanism
    ``op_inputs=["Fx", "Fy"], op_outputs=["X1", "Y1"]`` and ``y_op`` of shape (B, 2).
    ``m_factor`` (B, n_stage) and ``k_factor`` (B, n_pfm) scale stage masses and PFM stiffnesses.

    Parameters
    ----------
    cm : Compiled
        Compiled mechanism (:func:`nanopos.flexure.mechanism.compile_mechanism`).
    y_op : float or array_like, optional
        Operating-point output values [m], shape (B,) or (B, k); default the description's
        ``operating_point.value`` (0 if none).
    m_factor : array_like, optional
        Stage mass factors [-], shape (B, n_stage) or (n_stage,); default 1.
    k_factor : array_like, optional
        PFM stiffness factors [-], shape (B, n_pfm) or (n_pfm,); default 1 (multiplied by
        each PFM's own ``stiffness_factor``).
    geometric : bool
        Include the geometric (load) stiffness of the equilibrium.
    op_inputs : sequence of str, optional
        Load inputs that reach the operating point.
    op_outputs : sequence of str, optional
        Outputs that ``y_op`` refers to, one per input.
    check : bool
        Refuse deflections beyond the BCM's range (:func:`check_deflection_range`) and
        unstable linearisations.

    Returns
    -------
    FlexureModel
        Batch of B linearised models.

    Raises
    ------
    NanoposError
        If the inputs and outputs do not pair up, ``y_op`` is not finite, a factor has the
        wrong shape, or a check fails.
    """
    mech = cm.mech
    op = dict(mech.operating_point)
    ins = list(op_inputs) if op_inputs is not None else ([op["input"]] if "input" in op else [])
    outs = list(op_outputs) if op_outputs is not None else ([op["output"]] if "output" in op else [])
    if len(ins) != len(outs):
        raise NanoposError("operating point: give one load input per target output")
    if y_op is None:
        y_op = float(op.get("value", 0.0))
    y = np.asarray(y_op, dtype=float)
    if not np.all(np.isfinite(y)):
        raise NanoposError("operating point must be finite (metres)")
    k = max(len(ins), 1)
    y = y.reshape(-1, k) if y.ndim <= 1 else y
    Bn = max(y.shape[0], 1 if m_factor is None else np.atleast_2d(m_factor).shape[0],
             1 if k_factor is None else np.atleast_2d(k_factor).shape[0])
    y = np.broadcast_to(y, (Bn, k)).astype(float)
    mf = _m._batch(m_factor, Bn, (len(cm.mass),), "mass factors")
    kf = _m._batch(k_factor, Bn, (cm.n_pfm,), "stiffness factors")
    kf = kf * np.array([e.stiffness_factor for e in mech.pfms])
    if not ins or np.all(y == 0):
        eq = _m.Equilibrium(np.zeros((Bn, cm.n)), np.zeros((Bn, cm.n_pfm + cm.R.shape[0])), np.zeros((Bn, k)), 0)
    else:
        F = np.stack([cm.B[:, mech.input_index(i)] for i in ins], axis=1)
        rows = np.stack([cm.C[mech.output_index(o)] for o in outs], axis=0)
        eq = _m.equilibrium(cm, F, target=(rows, y), k_factor=kf)
    lin = _m.linearize(cm, eq, m_factor=mf, k_factor=kf, geometric=geometric)
    if check:
        check_deflection_range(cm, eq)
        _m.check_stable(cm, lin)
    return FlexureModel(mech, cm, eq, lin, y[:, 0] if k == 1 else y, mf, kf)


def model(mechanism="mech2", y_op=None, mass_dev: Mapping[str, float] | None = None,
          stiffness_dev: Mapping[str, float] | None = None, *, geometric: bool = True,
          thickness: float | None = None) -> FlexureModel:
    """One linearised model: ``mechanism`` is ``mech1``/``mech2``/``xy``, a TOML path or a dict.

    ``mass_dev`` {stage: percent} (Eq. 4.18), ``stiffness_dev`` {PFM or DPFM name: percent}.

    Parameters
    ----------
    mechanism : str, pathlib.Path or Mapping
        Bundled name, TOML path or description dict.
    y_op : float, optional
        Operating point [m] (see :func:`linear_models`).
    mass_dev : Mapping[str, float], optional
        Stage mass deviations [%], Eq. (4.18).
    stiffness_dev : Mapping[str, float], optional
        PFM or DPFM stiffness deviations [%].
    geometric : bool
        Include the geometric stiffness of the equilibrium.
    thickness : float, optional
        Override the bundled description's flexure thickness [m].

    Returns
    -------
    FlexureModel
        A batch of one (B = 1).

    Raises
    ------
    NanoposError
        If the description is invalid or a check of :func:`linear_models` fails.
    """
    desc = mechanism if isinstance(mechanism, Mapping) else _lib.description(mechanism, thickness)
    mech = _m.build(desc)
    cm = _m.compile_mechanism(mech)
    mf = _m.mass_factors(mech, mass_dev)[None]
    kf = (_m.stiffness_factors(mech, stiffness_dev) / np.array([e.stiffness_factor for e in mech.pfms]))[None]
    return linear_models(cm, y_op, mf, kf, geometric=geometric)


def check_deflection_range(cm: _m.Compiled, eq: _m.Equilibrium) -> None:
    """Refuse operating points whose PFM beam deflections leave the BCM's range of validity.

    The transverse deflection of each PFM, y_e = W_e q [m], must stay within
    ``BCM_MAX_DEFLECTION_RATIO`` x L (§4.4.1); beyond that Eqs. (4.2)-(4.4) are extrapolated.

    Parameters
    ----------
    cm : Compiled
        Compiled mechanism.
    eq : Equilibrium
        Static equilibrium (batched); ``eq.q`` in reduced coordinates [m].

    Raises
    ------
    NanoposError
        If a PFM deflects beyond ``BCM_MAX_DEFLECTION_RATIO`` times its length.
    """
    if cm.n_pfm == 0:
        return
    ratio = np.abs(eq.q @ cm.W.T) / cm.length
    worst = float(np.max(ratio))
    if worst > _pfm.BCM_MAX_DEFLECTION_RATIO:
        e = int(np.argmax(np.max(ratio, axis=0)))
        raise NanoposError(
            f"mechanism '{cm.mech.name}': operating point deflects PFM '{cm.mech.pfms[e].name}' by "
            f"{worst * cm.length[e] * 1e3:.3g} mm = {worst:.3g} L, beyond the beam constraint model's "
            f"{_pfm.BCM_MAX_DEFLECTION_RATIO:g} L ({_pfm.BCM_MAX_DEFLECTION_RATIO * cm.length[e] * 1e3:.3g} mm)")


# ------------------------------------------------------------------------------------------ modes


def modes(lin: _m.Linearized) -> tuple[np.ndarray, np.ndarray]:
    """Natural frequencies [Hz] (B, n) ascending and mass-normalised mode shapes (B, n, n).

    Mode shapes are in reduced coordinates; ``lin.T @ shapes`` gives stage coordinates.

    Parameters
    ----------
    lin : Linearized
        Linearised model (batched), M [kg], K [N/m].

    Returns
    -------
    f_hz : numpy.ndarray
        Natural frequencies [Hz], shape (B, n).
    shapes : numpy.ndarray
        Mass-normalised mode shapes [kg^-1/2], shape (B, n, n).
    """
    L = np.linalg.cholesky(lin.M)
    Li = np.linalg.inv(L)
    A = Li @ lin.K @ np.swapaxes(Li, 1, 2)
    w2, V = np.linalg.eigh(0.5 * (A + np.swapaxes(A, 1, 2)))
    phi = np.swapaxes(Li, 1, 2) @ V
    return np.sqrt(np.clip(w2, 0.0, None)) / TWO_PI, phi


def mode_shapes_stage(lin: _m.Linearized, phi: np.ndarray) -> np.ndarray:
    """Mode shapes in stage coordinates (B, N, n), each mode scaled to unit max |component|.

    Parameters
    ----------
    lin : Linearized
        Linearised model (batched).
    phi : numpy.ndarray
        Mode shapes in reduced coordinates, shape (B, n, n) (from :func:`modes`).

    Returns
    -------
    numpy.ndarray
        Shapes in stage coordinates, shape (B, N, n), dimensionless.
    """
    full = lin.T @ phi
    mx = np.max(np.abs(full), axis=1, keepdims=True)
    j = np.argmax(np.abs(full), axis=1)[:, None, :]
    sign = np.sign(np.take_along_axis(full, j, axis=1))
    return full / (mx * sign)


def residues(lin: _m.Linearized, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Modal expansion G(s) = sum r_i / (s^2 + w_i^2), Eq. (4.19): (f_i [Hz], r_i [1/kg]).

    Parameters
    ----------
    lin : Linearized
        Linearised model (batched).
    b : numpy.ndarray
        Input vectors, shape (B, n).
    c : numpy.ndarray
        Output vectors, shape (B, n).

    Returns
    -------
    f_hz : numpy.ndarray
        Natural frequencies f_i [Hz], shape (B, n), ascending.
    r : numpy.ndarray
        Modal residues r_i [1/kg], shape (B, n).
    """
    f, phi = modes(lin)
    r = np.einsum("bi,bij->bj", c, phi) * np.einsum("bij,bi->bj", phi, b)
    return f, r


def residue_screen(r: np.ndarray, rel_tol: float = 1e-6) -> np.ndarray:
    """Necessary condition for complex NMP zeros (Rath, Cui & Awtar 2021), batched -> bool (B,).

    Undamped G(jw) changes sign between two adjacent poles whose residues share a sign, so
    such an interval holds an imaginary-axis zero; with all n-1 intervals like that every
    zero is accounted for and none can be complex.  Returns True where complex zeros are
    *possible* (some adjacent residues differ in sign, or a residue below ``rel_tol`` times
    the largest makes its sign uncertain), False where they are impossible.

    Parameters
    ----------
    r : array_like
        Residues [1/kg], shape (B, n), in ascending order of frequency (:func:`residues`).
    rel_tol : float
        Residues below this fraction of the largest count as of uncertain sign.

    Returns
    -------
    numpy.ndarray
        Bool, shape (B,).
    """
    r = np.asarray(r, dtype=float)
    scale = np.max(np.abs(r), axis=1, keepdims=True)
    s = np.sign(r)
    s[np.abs(r) <= rel_tol * scale] = 0.0
    prod = s[:, 1:] * s[:, :-1]
    return np.any(prod <= 0, axis=1)


# ------------------------------------------------------------------------------------------ zeros


def _null_of_vector(v: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the complement of each row vector: (B, n) -> (B, n, n-1)."""
    _, _, vh = np.linalg.svd(v[:, None, :], full_matrices=True)
    return np.swapaxes(vh[:, 1:, :], 1, 2)


def zeros_mu(lin: _m.Linearized, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Transmission zeros in mu = s^2 of c (M s^2 + K)^-1 b, batched (B, n-1) complex.

    Infinite zeros (relative degree > 2) are returned as nan.

    Parameters
    ----------
    lin : Linearized
        Linearised model (batched), M [kg], K [N/m].
    b : numpy.ndarray
        Input vectors, shape (B, n).
    c : numpy.ndarray
        Output vectors, shape (B, n).

    Returns
    -------
    numpy.ndarray
        Zeros μ = s² [(rad/s)²], complex, shape (B, n-1), ordered by |μ| (nan last).
    """
    Nb = _null_of_vector(b)
    Nc = _null_of_vector(c)
    Kz = np.swapaxes(Nb, 1, 2) @ lin.K @ Nc
    Mz = np.swapaxes(Nb, 1, 2) @ lin.M @ Nc
    try:
        cond = np.linalg.cond(Mz)
    except np.linalg.LinAlgError:
        cond = np.full(len(Mz), np.inf)
    out = np.full(Kz.shape[:2], np.nan + 0j, dtype=complex)
    ok = cond < 1e12
    if np.any(ok):
        out[ok] = np.linalg.eigvals(-np.linalg.solve(Mz[ok], Kz[ok]))
    if np.any(~ok):
        import scipy.linalg as sla
        for j in np.nonzero(~ok)[0]:
            w = sla.eigvals(-Kz[j], Mz[j])
            out[j, :len(w)] = np.where(np.isfinite(w) & (np.abs(w) < 1e30), w, np.nan)
    order = np.argsort(np.where(np.isnan(out.real), np.inf, np.abs(out)), axis=1)
    return np.take_along_axis(out, order, axis=1)


def zeros_s(mu: np.ndarray) -> np.ndarray:
    """All zeros in s (B, 2m): for each mu the two roots +-sqrt(mu) [rad/s].

    Parameters
    ----------
    mu : numpy.ndarray
        Zeros in μ = s² [(rad/s)²], shape (B, m).

    Returns
    -------
    numpy.ndarray
        Zeros in s [rad/s], complex, shape (B, 2m).
    """
    r = np.sqrt(mu.astype(complex))
    return np.concatenate([r, -r], axis=1)


@dataclass
class NMPSummary:
    """NMP result with its robustness margin (batched arrays).

    Every attribute is an array of shape (B,).

    Attributes
    ----------
    nmp_pairs : numpy.ndarray
        Number of complex NMP pairs in the band (int).
    nmp_pairs_total : numpy.ndarray
        Number of complex NMP pairs at any frequency (int).
    nmp_real : numpy.ndarray
        Number of real positive zeros, any frequency (int).
    nmp_margin : numpy.ndarray
        |Re z|/|z| of the worst NMP zero [-] (0 if minimum phase).
    damping_to_min_phase : numpy.ndarray
        beta [s]: smallest stiffness-proportional damping D = beta K making G minimum phase
        (0 if already minimum phase, inf where no such beta exists).
    zeta_equivalent : numpy.ndarray
        beta * |z| / 2 at the zero that needs the most damping [-].
    worst_zero_hz : numpy.ndarray
        |z| / 2 pi of the worst NMP zero [Hz] (nan if none).
    """

    nmp_pairs: np.ndarray          # complex NMP pairs in the band (int)
    nmp_pairs_total: np.ndarray    # complex NMP pairs at any frequency
    nmp_real: np.ndarray           # real positive zeros (any frequency)
    nmp_margin: np.ndarray         # |Re z|/|z| of the worst NMP zero (0 if minimum phase)
    damping_to_min_phase: np.ndarray   # beta [s]: smallest D = beta K making G minimum phase
    zeta_equivalent: np.ndarray    # beta * |z| / 2 at the zero that needs the most damping
    worst_zero_hz: np.ndarray      # |z| / 2 pi of the worst NMP zero (nan if none)


def nmp_summary(mu: np.ndarray, band_hz: tuple[float, float] = (100.0, 200.0),
                margin_tol: float = MARGIN_TOL) -> NMPSummary:
    """Count NMP complex pairs in ``band_hz``, margins and the damping that removes them.

    Parameters
    ----------
    mu : numpy.ndarray
        Zeros in μ = s² [(rad/s)²], shape (B, m) (from :func:`zeros_mu`; nan for infinite).
    band_hz : tuple of float
        (low, high) band [Hz] in which complex NMP pairs are counted.
    margin_tol : float
        |Re z|/|z| above which a zero counts as non-minimum phase.

    Returns
    -------
    NMPSummary
        Batched counts, margins, β [s] and the frequency [Hz] of the worst zero.

    Raises
    ------
    NanoposError
        If not 0 <= low < high.
    """
    lo, hi = band_hz
    if not (0 <= lo < hi):
        raise NanoposError(f"band must be LO,HI with 0 <= LO < HI in Hz, got {band_hz}")
    mu = np.asarray(mu, dtype=complex)
    valid = np.isfinite(mu.real)
    mu0 = np.where(valid, mu, -1.0)
    z = np.sqrt(mu0)                        # principal root, Re >= 0
    absz = np.abs(z)
    margin = np.where(absz > 0, np.abs(z.real) / np.where(absz > 0, absz, 1.0), 0.0)
    nmp = valid & (margin > margin_tol)
    cplx = nmp & (np.abs(mu0.imag) > margin_tol * np.abs(mu0))
    upper = cplx & (mu0.imag > 0)           # one entry per conjugate pair
    real_pos = nmp & ~cplx & (mu0.real > 0)
    fz = absz / TWO_PI
    in_band = (fz >= lo) & (fz <= hi)
    pairs = np.sum(upper & in_band, axis=1)
    pairs_total = np.sum(upper, axis=1)
    n_real = np.sum(real_pos, axis=1)
    worst_margin = np.max(np.where(nmp, margin, 0.0), axis=1)
    nu = -1.0 / np.where(np.abs(mu0) > 0, mu0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        beta = np.where(cplx & (nu.real > 0), np.abs(nu.imag) / np.sqrt(np.abs(nu.real)), 0.0)
        beta = np.where(cplx & (nu.real <= 0), np.inf, beta)
    beta = np.where(real_pos, np.inf, beta)
    bmax = np.max(beta, axis=1)
    jb = np.argmax(beta, axis=1)
    zeta = bmax * np.take_along_axis(absz, jb[:, None], axis=1)[:, 0] / 2.0
    jw = np.argmax(np.where(nmp, margin, -1.0), axis=1)
    worst_f = np.where(np.any(nmp, axis=1), np.take_along_axis(fz, jw[:, None], axis=1)[:, 0], np.nan)
    return NMPSummary(pairs, pairs_total, n_real, worst_margin, bmax, zeta, worst_f)


def damped_zeros(mu: np.ndarray, beta: float) -> np.ndarray:
    """Zeros in s with stiffness-proportional damping D = beta K: roots of s^2 - beta mu s - mu.

    Parameters
    ----------
    mu : numpy.ndarray
        Undamped zeros in μ = s² [(rad/s)²], shape (..., m).
    beta : float
        Stiffness-proportional damping coefficient β [s].

    Returns
    -------
    numpy.ndarray
        Zeros in s [rad/s], complex, shape (..., 2m).
    """
    mu = np.asarray(mu, dtype=complex)
    disc = np.sqrt((beta * mu) ** 2 + 4.0 * mu)
    return np.concatenate([(beta * mu + disc) / 2.0, (beta * mu - disc) / 2.0], axis=-1)


# ----------------------------------------------------------------------- frequency domain / LTI


def frequency_response(lin: _m.Linearized, b: np.ndarray, c: np.ndarray, f_hz: np.ndarray,
                       beta: float = 0.0, alpha: float = 0.0) -> np.ndarray:
    """G(j 2 pi f) = c (K - w^2 M + j w (alpha M + beta K))^-1 b [m/N], batched (B, F).

    Parameters
    ----------
    lin : Linearized
        Linearised model (batched), M [kg], K [N/m].
    b : numpy.ndarray
        Input vectors, shape (B, n).
    c : numpy.ndarray
        Output vectors, shape (B, n).
    f_hz : numpy.ndarray
        Frequencies [Hz], shape (F,).
    beta : float
        Stiffness-proportional damping β [s].
    alpha : float
        Mass-proportional damping α [1/s].

    Returns
    -------
    numpy.ndarray
        Complex response [m/N], shape (B, F).
    """
    f = np.asarray(f_hz, dtype=float)
    w = TWO_PI * f
    D = alpha * lin.M + beta * lin.K
    Z = (lin.K[:, None] - (w**2)[None, :, None, None] * lin.M[:, None]
         + 1j * w[None, :, None, None] * D[:, None])
    x = np.linalg.solve(Z, np.broadcast_to(b[:, None, :, None], Z.shape[:3] + (1,)).astype(complex))[..., 0]
    return np.einsum("bi,bfi->bf", c, x)


def state_space(fm: FlexureModel, index: int = 0, input: str | None = None, output: str | None = None,
                beta: float = 0.0, alpha: float = 0.0):
    """python-control StateSpace [N -> m] of one batch member; D = alpha M + beta K.

    Parameters
    ----------
    fm : FlexureModel
        Linearised model (batched).
    index : int
        Batch member.
    input : str, optional
        Input (load) name; None: the default input.
    output : str, optional
        Output name; None: the default output.
    beta : float
        Stiffness-proportional damping β [s].
    alpha : float
        Mass-proportional damping α [1/s].

    Returns
    -------
    control.StateSpace
        States (q [m], q̇ [m/s]); input force [N], output position [m].
    """
    import control

    lin = fm.lin
    M, K = lin.M[index], lin.K[index]
    b, c = (v[index] for v in fm.siso(input, output))
    n = M.shape[0]
    Mi = np.linalg.inv(M)
    D = alpha * M + beta * K
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ K, -Mi @ D]])
    Bm = np.concatenate([np.zeros(n), Mi @ b])[:, None]
    Cm = np.concatenate([c, np.zeros(n)])[None, :]
    return control.ss(A, Bm, Cm, np.zeros((1, 1)))


def transfer_function(fm: FlexureModel, index: int = 0, input: str | None = None,
                      output: str | None = None, beta: float = 0.0, alpha: float = 0.0):
    """python-control TransferFunction [m/N] of one batch member.

    Parameters
    ----------
    fm : FlexureModel
        Linearised model (batched).
    index : int
        Batch member.
    input : str, optional
        Input (load) name; None: the default input.
    output : str, optional
        Output name; None: the default output.
    beta : float
        Stiffness-proportional damping β [s].
    alpha : float
        Mass-proportional damping α [1/s].

    Returns
    -------
    control.TransferFunction
        Force [N] to position [m].
    """
    import control

    return control.ss2tf(state_space(fm, index, input, output, beta, alpha))


# ----------------------------------------------------------------------------- summaries / loci


def analyse(fm: FlexureModel, input: str | None = None, output: str | None = None,
            band_hz: tuple[float, float] = (100.0, 200.0)) -> dict:
    """Modes, zeros and NMP summary of every batch member as plain arrays.

    Parameters
    ----------
    fm : FlexureModel
        Linearised model (batched).
    input : str, optional
        Input (load) name; None: the default input.
    output : str, optional
        Output name; None: the default output.
    band_hz : tuple of float
        (low, high) band [Hz] for the NMP count (:func:`nmp_summary`).

    Returns
    -------
    dict
        ``modes_hz`` [Hz] (B, n), ``shapes`` (B, n, n), ``mu`` [(rad/s)²], ``zeros`` [rad/s],
        ``nmp`` (:class:`NMPSummary`), ``residues`` [1/kg] and ``screen_possible`` (bool, (B,)).
    """
    b, c = fm.siso(input, output)
    f, phi = modes(fm.lin)
    mu = zeros_mu(fm.lin, b, c)
    nmp = nmp_summary(mu, band_hz)
    fr, r = residues(fm.lin, b, c)
    return {"modes_hz": f, "shapes": phi, "mu": mu, "zeros": zeros_s(mu), "nmp": nmp,
            "residues": r, "screen_possible": residue_screen(r)}


def zero_locus(mechanism, parameter: str, values: Sequence[float], *, y_op=None,
               mass_dev: Mapping[str, float] | None = None, stage: str = "2", input=None, output=None,
               geometric: bool = True, thickness: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Zeros (in s, rad/s) versus a parameter: ``'mass_dev'`` of ``stage`` [%] or ``'y_op'`` [m].

    Returns (values (P,), zeros (P, 2m)); Fig. 4.12 (a)/(b).

    Parameters
    ----------
    mechanism : str, pathlib.Path or Mapping
        Bundled name, TOML path or description dict.
    parameter : {"mass_dev", "y_op"}
        Parameter that is varied.
    values : sequence of float
        Its values: mass deviation of ``stage`` [%] or operating point [m].
    y_op : float, optional
        Fixed operating point [m] when varying ``mass_dev``.
    mass_dev : Mapping[str, float], optional
        Base stage mass deviations [%].
    stage : str
        Stage whose mass is varied.
    input : str, optional
        Input (load) name; None: the default input.
    output : str, optional
        Output name; None: the default output.
    geometric : bool
        Include the geometric stiffness of the equilibrium.
    thickness : float, optional
        Override the bundled description's flexure thickness [m].

    Returns
    -------
    values : numpy.ndarray
        The parameter values, shape (P,).
    zeros : numpy.ndarray
        Zeros in s [rad/s], complex, shape (P, 2m).

    Raises
    ------
    NanoposError
        If ``parameter`` is neither "mass_dev" nor "y_op", or a model cannot be built.
    """
    desc = mechanism if isinstance(mechanism, Mapping) else _lib.description(mechanism, thickness)
    mech = _m.build(desc)
    cm = _m.compile_mechanism(mech)
    vals = np.asarray(values, dtype=float)
    base = _m.mass_factors(mech, mass_dev)
    if parameter == "mass_dev":
        mf = np.repeat(base[None], len(vals), axis=0)
        mf[:, mech.stage_index(stage)] = 1.0 + vals / 100.0
        fm = linear_models(cm, y_op, mf, geometric=geometric)
    elif parameter == "y_op":
        fm = linear_models(cm, vals, np.repeat(base[None], len(vals), axis=0), geometric=geometric)
    else:
        raise NanoposError(f"zero locus parameter must be 'mass_dev' or 'y_op', got '{parameter}'")
    b, c = fm.siso(input, output)
    return vals, zeros_s(zeros_mu(fm.lin, b, c))


def nmp_threshold(mechanism, mass_dev: Mapping[str, float], y_max: float, *, n_grid: int = 201,
                  band_hz=(100.0, 200.0), input=None, output=None, thickness=None,
                  geometric: bool = True) -> float:
    """Smallest operating point in ``[0, y_max]`` [m] where an NMP pair appears (bisection refined); nan if none.

    Parameters
    ----------
    mechanism : str, pathlib.Path or Mapping
        Bundled name, TOML path or description dict.
    mass_dev : Mapping[str, float]
        Stage mass deviations [%].
    y_max : float
        Upper end of the searched operating points [m].
    n_grid : int
        Number of grid points before the bisection.
    band_hz : tuple of float
        (low, high) band [Hz] in which NMP pairs are counted.
    input : str, optional
        Input (load) name; None: the default input.
    output : str, optional
        Output name; None: the default output.
    thickness : float, optional
        Override the bundled description's flexure thickness [m].
    geometric : bool
        Include the geometric stiffness of the equilibrium.

    Returns
    -------
    float
        Threshold operating point [m]; nan if there is no NMP pair up to ``y_max``.
    """
    desc = mechanism if isinstance(mechanism, Mapping) else _lib.description(mechanism, thickness)
    mech = _m.build(desc)
    cm = _m.compile_mechanism(mech)
    mf = _m.mass_factors(mech, mass_dev)

    def count(y):
        y = np.atleast_1d(y)
        fm = linear_models(cm, y, np.repeat(mf[None], len(y), axis=0), geometric=geometric)
        b, c = fm.siso(input, output)
        return nmp_summary(zeros_mu(fm.lin, b, c), band_hz).nmp_pairs

    grid = np.linspace(0.0, y_max, n_grid)
    n = count(grid)
    hit = np.nonzero(n > 0)[0]
    if hit.size == 0:
        return float("nan")
    j = hit[0]
    if j == 0:
        return 0.0
    lo, hi = grid[j - 1], grid[j]
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if count(mid)[0] > 0:
            hi = mid
        else:
            lo = mid
    return float(hi)
