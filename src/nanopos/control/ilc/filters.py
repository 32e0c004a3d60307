"""Learning filters L(z) and robustness filters Q(z) for iterative learning control.

Every filter is an :class:`IlcFilter`, a discrete LTI operator acting on a whole
iteration (a vector of N samples at the loop rate ``fs`` [Hz])::

    H(z) = z^lead · B(z^-1) / A(z^-1)            (causal part B/A, ``lead`` samples ahead)

and, when ``zero_phase`` is set, applied forward and backward (MATLAB/scipy ``filtfilt``),
so that the operator is |B/A|² with zero phase.  Non-causal operators are fine: the ILC
update is computed retrospectively, once per iteration (§3.4.2).

Filters act on an iteration in one of three ways (``boundary``):

* ``"periodic"`` – the iteration is one period of a periodic signal (the rig runs the
  command continuously, §3.4.1); the operator is applied exactly by FFT (circular
  convolution), which is what Appendix A's ``circshift`` lead and its filtering over three
  stacked iterations approximate;
* ``"pad"`` – a finite trial: scipy ``sosfiltfilt`` with odd padding, leads shift in the
  last sample (use for logs of rigs that reset between trials);
* ``context`` arrays (see :meth:`IlcFilter.apply_with_context`) – filter the stack
  ``[previous, this, next]`` and keep the middle, as Appendix A does.

Designs here:

* :func:`phase_lead` – λ·z^γ, the linear-phase-lead learning filter of §3.4.2;
* :func:`zpetc`, :func:`zmetc`, :func:`nmp_ignore` – stable model inverses of a discrete
  closed loop T(z) with non-minimum-phase zeros (Tomizuka's zero-phase-error tracking
  controller [139], used for Eq. (5.6)), plus the zero-magnitude-error and NMP-ignore
  variants;
* :func:`shaped_gain` – a frequency-shaped learning gain (high below a corner, lower
  above), as suggested in §3.6;
* :func:`butterworth_q` – the zero-phase Butterworth Q filter designed from the spec
  (order, cutoff); :func:`appendix_a_q_printed` returns the rounded coefficients printed
  in Appendix A, which are *unstable* as printed (largest pole radius 1.38).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.signal as sps

from nanopos.errors import NanoposError, require

BOUNDARIES = ("periodic", "pad")


def _as_1d(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    require(a.ndim == 1, f"{name} must be a 1-D array of samples, got shape {a.shape}")
    require(a.size >= 2, f"{name} needs at least 2 samples, got {a.size}")
    require(bool(np.all(np.isfinite(a))), f"{name} contains NaN or infinite samples; only finite values are allowed")
    return a


@dataclass(frozen=True)
class IlcFilter:
    """Discrete operator H(z) = z^lead · k·Π(1 - z_i z^-1)/Π(1 - p_i z^-1) on whole iterations.

    Stored as zeros, poles and gain (the product form stays accurate for the high-order
    loop inverses of Chapter V, whose expanded polynomials are not); with ``zero_phase``
    the causal part is applied forward and backward, giving |H|² with zero phase.
    ``lead``: samples of non-causal advance (γ of §3.4.2); ``fs``: sample rate [Hz].
    Build from coefficients with :meth:`from_ba`.

    Parameters
    ----------
    zeros : array_like of complex
        Zeros z_i of the causal part (1-D; stored as a complex array).
    poles : array_like of complex
        Poles p_i of the causal part (1-D; stored as a complex array).
    gain : float
        Gain k [-] (its real part is stored).
    lead : int, optional
        Samples of non-causal advance.
    zero_phase : bool, optional
        Apply the causal part forward and backward (|H|², zero phase).
    fs : float, optional
        Sample rate [Hz], positive and finite.
    name : str, optional
        Label.

    Raises
    ------
    NanoposError
        If the zeros or poles are not 1-D, any of zeros, poles and gain is not finite, or
        ``fs`` is not positive and finite.
    """

    zeros: np.ndarray
    poles: np.ndarray
    gain: float
    lead: int = 0
    zero_phase: bool = False
    fs: float = 10_000.0
    name: str = ""

    def __post_init__(self):
        z = np.atleast_1d(np.asarray(self.zeros, dtype=complex))
        p = np.atleast_1d(np.asarray(self.poles, dtype=complex))
        require(z.ndim == 1 and p.ndim == 1, "zeros and poles must be 1-D")
        require(bool(np.all(np.isfinite(z)) and np.all(np.isfinite(p))) and np.isfinite(self.gain),
                "filter zeros, poles and gain must be finite")
        require(self.fs > 0 and np.isfinite(self.fs), f"sample rate must be positive, got {self.fs} Hz")
        object.__setattr__(self, "zeros", z)
        object.__setattr__(self, "poles", p)
        object.__setattr__(self, "gain", float(np.real(self.gain)))
        object.__setattr__(self, "lead", int(self.lead))

    @classmethod
    def from_ba(cls, b, a, lead: int = 0, zero_phase: bool = False, fs: float = 10_000.0,
                name: str = "") -> "IlcFilter":
        """From coefficients ``b``, ``a`` in ascending powers of z^-1 (scipy ``lfilter`` convention).

        Parameters
        ----------
        b : array_like
            Numerator coefficients in ascending powers of z^-1 (trailing zeros dropped).
        a : array_like
            Denominator coefficients in ascending powers of z^-1 (trailing zeros dropped).
        lead : int, optional
            Samples of non-causal advance.
        zero_phase : bool, optional
            Apply forward and backward.
        fs : float, optional
            Sample rate [Hz].
        name : str, optional
            Label.

        Returns
        -------
        IlcFilter
            The filter with the roots of ``b`` and ``a`` and gain b[0]/a[0].

        Raises
        ------
        NanoposError
            If ``b`` or ``a`` is empty or has a zero leading term.
        """
        b = np.trim_zeros(np.atleast_1d(np.asarray(b, dtype=float)), "b")
        a = np.trim_zeros(np.atleast_1d(np.asarray(a, dtype=float)), "b")
        require(b.size >= 1 and a.size >= 1 and a[0] != 0 and b[0] != 0,
                "filter coefficients must be non-empty with non-zero leading terms")
        return cls(np.roots(b), np.roots(a), b[0] / a[0], lead, zero_phase, fs, name)

    # ------------------------------------------------------------------ properties
    @property
    def b(self) -> np.ndarray:
        """Numerator in ascending powers of z^-1 (expanded; use only for low orders)."""
        return self.gain * np.real(np.poly(self.zeros)) if self.zeros.size else np.array([self.gain])

    @property
    def a(self) -> np.ndarray:
        """Denominator in ascending powers of z^-1 (expanded; use only for low orders)."""
        return np.real(np.poly(self.poles)) if self.poles.size else np.array([1.0])

    @property
    def sos(self) -> np.ndarray | None:
        """Second-order sections of the causal part (None for a pure gain)."""
        if not self.zeros.size and not self.poles.size:
            return None
        return sps.zpk2sos(self.zeros, self.poles, self.gain)

    @property
    def is_stable(self) -> bool:
        """True if all poles lie strictly inside the unit circle."""
        return bool(np.all(np.abs(self.poles) < 1.0))

    def frequency_response(self, f_hz) -> np.ndarray:
        """Complex response at ``f_hz`` [Hz]: e^{jωT·lead}·H_causal, or |H_causal|² if zero-phase.

        Parameters
        ----------
        f_hz : array_like
            Frequencies [Hz].

        Returns
        -------
        numpy.ndarray
            Complex response [-], same shape as ``f_hz``.
        """
        w = 2 * np.pi * np.asarray(f_hz, dtype=float) / self.fs
        zi = np.exp(-1j * w)
        h = np.full(w.shape, self.gain, dtype=complex)
        for z in self.zeros:
            h = h * (1.0 - z * zi)
        for p in self.poles:
            h = h / (1.0 - p * zi)
        if self.zero_phase:
            h = np.abs(h) ** 2
        return h * np.exp(1j * w * self.lead)

    def rfft_response(self, n: int) -> np.ndarray:
        """Response at the ``n//2+1`` bins of ``numpy.fft.rfft`` for an ``n``-sample iteration.

        Parameters
        ----------
        n : int
            Samples in the iteration.

        Returns
        -------
        numpy.ndarray
            Complex response [-] at ``numpy.fft.rfftfreq(n, 1/fs)``.
        """
        return self.frequency_response(np.fft.rfftfreq(n, 1.0 / self.fs))

    def as_tf(self) -> control.TransferFunction:
        """The operator as a python-control discrete TF in z (expanded: for low orders/plots).

        Returns
        -------
        control.TransferFunction
            Discrete transfer function (dt = 1/fs), zero-phase filters expanded by
            :func:`cascade`.
        """
        f = cascade(self) if self.zero_phase else self
        return _tf_with_lead(f.b, f.a, f.lead, 1.0 / self.fs)

    # ------------------------------------------------------------------ application
    def apply(self, x, boundary: str = "periodic") -> np.ndarray:
        """Filter one iteration ``x`` (length N, or (N, k) columns) and return the result.

        Parameters
        ----------
        x : array_like
            One iteration, shape (N,) or (N, k); same unit in and out.
        boundary : str, optional
            ``'periodic'`` (exact, by FFT) or ``'pad'`` (finite trial: ``sosfiltfilt`` with odd
            padding or ``sosfilt`` from steady state, lead as edge-hold shift).

        Returns
        -------
        numpy.ndarray
            The filtered iteration, same shape as ``x``.

        Raises
        ------
        NanoposError
            If ``boundary`` is not one of :data:`BOUNDARIES`.
        """
        x = np.asarray(x, dtype=float)
        require(boundary in BOUNDARIES, f"boundary must be one of {', '.join(BOUNDARIES)}, got '{boundary}'")
        if boundary == "periodic":
            n = x.shape[0]
            H = self.rfft_response(n)
            X = np.fft.rfft(x, axis=0)
            if x.ndim == 2:
                H = H[:, None]
            return np.fft.irfft(H * X, n=n, axis=0)
        return shift(self._causal(x), self.lead, boundary="pad")

    def _causal(self, x: np.ndarray) -> np.ndarray:
        """The causal part applied to a finite record (zero-phase: ``sosfiltfilt`` with odd padding;
        causal: ``sosfilt`` started in steady state for the first sample)."""
        sos = self.sos
        if sos is None:
            return self.gain * x
        if self.zero_phase:
            return sps.sosfiltfilt(sos, x, axis=0)
        zi = sps.sosfilt_zi(sos)
        if x.ndim == 1:
            return sps.sosfilt(sos, x, zi=zi * x[0])[0]
        return np.column_stack([self._causal(x[:, k]) for k in range(x.shape[1])])

    def apply_with_context(self, prev, this, nxt) -> np.ndarray:
        """Appendix A: filter the stack [prev, this, next] (lead as circular shift) and keep the middle.

        Parameters
        ----------
        prev : array_like
            Previous iteration.
        this : array_like
            Iteration to filter, N samples.
        nxt : array_like
            Next iteration.

        Returns
        -------
        numpy.ndarray
            The N filtered samples of ``this``.
        """
        stack = np.concatenate([np.asarray(prev, float), np.asarray(this, float), np.asarray(nxt, float)])
        n = len(this)
        y = np.roll(self._causal(stack), -self.lead, axis=0)
        return y[n:2 * n]


def _tf_with_lead(num, den, lead, dt) -> control.TransferFunction:
    """TF in z from coefficients in z^-1 (ascending) with an extra z^lead."""
    num = np.asarray(num, float)
    den = np.asarray(den, float)
    # B(z^-1)/A(z^-1) = z^{na'-nb'} B~(z)/A~(z) where B~ = coefficients read as powers of z
    nb_, na_ = len(num) - 1, len(den) - 1
    shift_ = lead + (na_ - nb_)
    numz, denz = num.copy(), den.copy()
    if shift_ > 0:
        numz = np.concatenate([numz, np.zeros(shift_)])
    elif shift_ < 0:
        denz = np.concatenate([denz, np.zeros(-shift_)])
    return control.tf(numz, denz, dt)


def shift(x, lead: int, boundary: str = "periodic") -> np.ndarray:
    """Advance ``x`` by ``lead`` samples (y[k] = x[k+lead]); periodic wrap or edge hold.

    Parameters
    ----------
    x : array_like
        Samples, shape (N,) or (N, k).
    lead : int
        Samples of advance (negative: delay).
    boundary : str, optional
        ``'periodic'``: circular shift; anything else: hold the edge samples.

    Returns
    -------
    numpy.ndarray
        The shifted samples (a copy), same shape as ``x``.
    """
    x = np.asarray(x, dtype=float)
    lead = int(lead)
    if lead == 0:
        return x.copy()
    if boundary == "periodic":
        return np.roll(x, -lead, axis=0)
    n = x.shape[0]
    idx = np.clip(np.arange(n) + lead, 0, n - 1)
    return x[idx]


def cascade(*filters: IlcFilter, name: str = "") -> IlcFilter:
    """Series connection; zero-phase members are expanded to their causal form |H|² =
    H(z)·H(1/z) (mirrored zeros/poles, non-causal), so the result is never zero-phase.

    Parameters
    ----------
    *filters : IlcFilter
        One or more filters with one sample rate.
    name : str, optional
        Label; default: the members' names joined by ``*``.

    Returns
    -------
    IlcFilter
        The series connection (not zero-phase).

    Raises
    ------
    NanoposError
        If no filter is given, the sample rates differ, or a zero-phase member has a root at 0.
    """
    require(len(filters) >= 1, "cascade needs at least one filter")
    fs = filters[0].fs
    require(all(abs(f.fs - fs) < 1e-9 * fs for f in filters), "cascade: all filters must share one sample rate")
    zs, ps, k, lead = [], [], 1.0, 0
    for f in filters:
        zs.append(f.zeros)
        ps.append(f.poles)
        k *= f.gain
        lead += f.lead
        if f.zero_phase:
            # H(1/z) = k·Π(1 - z_i z)/Π(1 - p_i z) = k·Π(-z_i)/Π(-p_i)·z^{nz-np}·Π(1 - z^-1/z_i)/Π(1 - z^-1/p_i)
            require(bool(np.all(f.zeros != 0) and np.all(f.poles != 0)), "cascade: zero-phase filter with roots at 0")
            zs.append(1.0 / f.zeros)
            ps.append(1.0 / f.poles)
            k *= f.gain * np.real(np.prod(-f.zeros) / np.prod(-f.poles))
            lead += f.zeros.size - f.poles.size
    return IlcFilter(np.concatenate(zs), np.concatenate(ps), k, lead, False, fs,
                     name or "*".join(f.name for f in filters))


# ============================================================================ L designs
def phase_lead(gain: float, lead_samples: int, fs: float = 10_000.0) -> IlcFilter:
    """Learning filter L(z) = λ·z^γ (§3.4.2): constant gain λ [-] with γ samples of phase lead.

    Parameters
    ----------
    gain : float
        Learning gain λ [-], positive.
    lead_samples : int
        Phase lead γ [samples], a whole number.
    fs : float, optional
        Sample rate [Hz].

    Returns
    -------
    IlcFilter
        The learning filter.

    Raises
    ------
    NanoposError
        If ``gain`` is not a positive number or ``lead_samples`` is not whole.
    """
    require(np.isfinite(gain) and gain > 0, f"learning gain λ must be a positive number, got {gain}")
    require(float(lead_samples).is_integer(), f"phase lead γ must be a whole number of samples, got {lead_samples}")
    return IlcFilter([], [], float(gain), int(lead_samples), False, fs, f"{gain:g}·z^{int(lead_samples)}")


def _split_zeros(zeros: np.ndarray, max_radius: float, cancel_negative_real: bool):
    """Zeros that may be cancelled (stable, well damped) and those that may not."""
    bad = np.abs(zeros) >= max_radius
    if not cancel_negative_real:
        bad |= (np.real(zeros) < -0.9) & (np.abs(zeros) < max_radius)  # sampling zeros near z = -1
    return zeros[~bad], zeros[bad]


def discrete_zpk(T) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Zeros, poles, gain k and dt of a discrete SISO system, from its state-space form.

    State-space zeros (generalised eigenvalues) stay accurate for high-order loops whose
    expanded polynomials are ill-conditioned.  k is fitted at z0 = e^{0.3j}.

    Parameters
    ----------
    T : control.LTI
        Discrete-time SISO system.

    Returns
    -------
    zeros : numpy.ndarray
        Finite zeros (complex).
    poles : numpy.ndarray
        Poles (complex).
    k : float
        Gain [-].
    dt : float
        Sample time [s].

    Raises
    ------
    NanoposError
        If ``T`` is not a discrete-time python-control system or not SISO.
    """
    require(isinstance(T, control.LTI) and control.isdtime(T, strict=True),
            "T must be a discrete-time python-control system (use control.sample_system)")
    require(T.ninputs == 1 and T.noutputs == 1, "T must be SISO")
    s = control.ss(T)
    z = np.asarray(control.zeros(s), complex)
    z = z[np.isfinite(z)]
    p = np.asarray(control.poles(s), complex)
    z0 = np.exp(0.3j)
    k = complex(s(z0)) * np.prod(z0 - p) / np.prod(z0 - z)
    return z, p, float(np.real(k)), float(s.dt)


def _inverse_filter(T, gain: float, kind: str, max_radius: float, cancel_negative_real: bool,
                    name: str) -> IlcFilter:
    """Stable inverses of T = k·Bs(z)·Bu(z)/A(z) in the z^-1 factor form of IlcFilter.

    With A = Π(z - p) (n_p), Bs = Π(z - z_s) (n_s), Bu = Π(z - z_u) (n_u):
    ZPETC  L = A·Bu(1/z)/(k·Bs·Bu(1)²): zeros p ∪ 1/z_u, poles z_s, lead n_p - n_s;
    ZMETC  L = A/(k·Bs·z^nu·Bu(1/z)):   zeros p, poles z_s ∪ 1/z_u, lead n_p - n_s - n_u;
    ignore L = A/(k·Bs·Bu(1)·z^nu):     zeros p, poles z_s, lead n_p - n_s - n_u.
    """
    require(np.isfinite(gain) and gain > 0, f"learning gain λ must be a positive number, got {gain}")
    z, p, k, dt = discrete_zpk(T)
    require(bool(np.all(np.abs(p) < 1.0)), "T(z) must be stable (all poles inside the unit circle) to be inverted")
    require(k != 0, "T(z) has zero gain; it cannot be inverted")
    zs, zu = _split_zeros(z, max_radius, cancel_negative_real)
    require(bool(np.all(zu != 0)), "T(z) has a zero at the origin; remove pure delays before inverting")
    bu1 = float(np.real(np.prod(1.0 - zu))) if zu.size else 1.0
    pm = float(np.real(np.prod(-zu))) if zu.size else 1.0
    n_p, n_s, n_u = p.size, zs.size, zu.size
    if kind == "zpetc":
        zeros, poles, g, lead = np.concatenate([p, 1.0 / zu]), zs, pm / (k * bu1 ** 2), n_p - n_s
    elif kind == "zmetc":
        zeros, poles, g, lead = p, np.concatenate([zs, 1.0 / zu]), 1.0 / (k * pm), n_p - n_s - n_u
    elif kind == "ignore":
        zeros, poles, g, lead = p, zs, 1.0 / (k * bu1), n_p - n_s - n_u
    else:  # pragma: no cover - internal
        raise NanoposError(f"unknown inverse kind '{kind}'")
    return IlcFilter(zeros, poles, gain * g, lead, False, 1.0 / dt, name)


def zpetc(T, gain: float = 1.0, max_radius: float = 1.0, cancel_negative_real: bool = False) -> IlcFilter:
    """Zero-phase-error tracking controller (Tomizuka) inverse of a discrete closed loop T(z).

    With T = k·Bs(z)·Bu(z)/A(z) (Bu: zeros with |z| >= ``max_radius``, and, if
    ``cancel_negative_real`` is False, also poorly damped sampling zeros near z = -1),

        L(z) = λ · A(z)·Bu(1/z) / (k·Bs(z)·Bu(1)²)

    so that L·T = λ·|Bu(e^{jω})|²/Bu(1)² is real (zero phase error) and 1 at DC.  This is the
    structure of Eq. (5.6): the poles of L are T's stable zeros, its zeros T's poles and
    the mirrored NMP zeros, and it has ``lead`` = relative degree + #NMP excess zeros.

    Parameters
    ----------
    T : control.LTI
        Discrete-time, stable SISO closed loop T(z).
    gain : float, optional
        Learning gain λ [-], > 0.
    max_radius : float, optional
        Zeros with |z| >= ``max_radius`` are not cancelled (treated as NMP).
    cancel_negative_real : bool, optional
        Also cancel the poorly damped sampling zeros near z = -1 (real part < -0.9); False: they
        are treated like NMP zeros.

    Returns
    -------
    IlcFilter
        The learning filter L(z) at the sample rate 1/dt of ``T``.

    Raises
    ------
    NanoposError
        If ``T`` is not a discrete-time stable SISO system, has zero gain or a zero at the
        origin among the uncancelled zeros, or ``gain`` is not positive.
    """
    return _inverse_filter(T, gain, "zpetc", max_radius, cancel_negative_real, f"{gain:g}·ZPETC")


def zmetc(T, gain: float = 1.0, max_radius: float = 1.0, cancel_negative_real: bool = False) -> IlcFilter:
    """Zero-magnitude-error inverse: NMP zeros replaced by their reciprocal poles (|L·T| = λ, all-pass phase).

    Parameters
    ----------
    T : control.LTI
        Discrete-time, stable SISO closed loop T(z).
    gain : float, optional
        Learning gain λ [-], > 0.
    max_radius : float, optional
        Zeros with |z| >= ``max_radius`` are not cancelled (treated as NMP).
    cancel_negative_real : bool, optional
        Also cancel the poorly damped sampling zeros near z = -1 (real part < -0.9); False: they
        are treated like NMP zeros.

    Returns
    -------
    IlcFilter
        The learning filter L(z) at the sample rate 1/dt of ``T``.

    Raises
    ------
    NanoposError
        If ``T`` is not a discrete-time stable SISO system, has zero gain or a zero at the
        origin among the uncancelled zeros, or ``gain`` is not positive.
    """
    return _inverse_filter(T, gain, "zmetc", max_radius, cancel_negative_real, f"{gain:g}·ZMETC")


def nmp_ignore(T, gain: float = 1.0, max_radius: float = 1.0, cancel_negative_real: bool = False) -> IlcFilter:
    """NMP-zero-ignore inverse: uncancellable zeros dropped, DC gain kept (L·T = λ·z^-nu·Bu(z)/Bu(1)).

    Parameters
    ----------
    T : control.LTI
        Discrete-time, stable SISO closed loop T(z).
    gain : float, optional
        Learning gain λ [-], > 0.
    max_radius : float, optional
        Zeros with |z| >= ``max_radius`` are not cancelled (treated as NMP).
    cancel_negative_real : bool, optional
        Also cancel the poorly damped sampling zeros near z = -1 (real part < -0.9); False: they
        are treated like NMP zeros.

    Returns
    -------
    IlcFilter
        The learning filter L(z) at the sample rate 1/dt of ``T``.

    Raises
    ------
    NanoposError
        If ``T`` is not a discrete-time stable SISO system, has zero gain or a zero at the
        origin among the uncancelled zeros, or ``gain`` is not positive.
    """
    return _inverse_filter(T, gain, "ignore", max_radius, cancel_negative_real, f"{gain:g}·NPZ-ignore")


def shaped_gain(low_gain: float, high_gain: float, corner_hz: float, lead_samples: int = 0,
                fs: float = 10_000.0) -> IlcFilter:
    """Frequency-shaped learning gain (§3.6): λ_low below ``corner_hz`` [Hz], falling to λ_high above.

    Zero-phase first-order shelf |G(e^{jω})|² applied forward-backward, times z^γ:
    G(s) = sqrt(λ_low)·(s/ω_z + 1)/(s/ω_p + 1) with ω_p = 2π·corner, ω_z = ω_p·sqrt(λ_low/λ_high),
    discretised by the bilinear transform with prewarping at the corner.

    Parameters
    ----------
    low_gain : float
        Low-frequency gain λ_low [-], > 0.
    high_gain : float
        High-frequency gain λ_high [-], 0 < λ_high <= λ_low.
    corner_hz : float
        Corner frequency [Hz], in (0, fs/2).
    lead_samples : int, optional
        Phase lead γ [samples].
    fs : float, optional
        Sample rate [Hz].

    Returns
    -------
    IlcFilter
        Zero-phase learning filter.

    Raises
    ------
    NanoposError
        If a gain is not positive, ``high_gain`` > ``low_gain``, or the corner is outside
        (0, fs/2).
    """
    require(low_gain > 0 and high_gain > 0, "shaped gain: both gains must be positive")
    require(high_gain <= low_gain, "shaped gain: the high-frequency gain must not exceed the low-frequency gain")
    require(0 < corner_hz < fs / 2, f"shaped gain: corner must lie in (0, {fs / 2:g}) Hz, got {corner_hz}")
    wp = 2 * np.pi * corner_hz
    wz = wp * np.sqrt(low_gain / high_gain)
    num = np.sqrt(low_gain) * np.array([1 / wz, 1.0])
    den = np.array([1 / wp, 1.0])
    b, a = sps.bilinear(num, den, fs=fs)
    return IlcFilter.from_ba(b, a, lead_samples, True, fs, f"shaped({low_gain:g}->{high_gain:g}@{corner_hz:g}Hz)")


# ============================================================================ Q designs
def butterworth_q(order: int, cutoff_hz: float, fs: float = 10_000.0) -> IlcFilter:
    """Zero-phase robustness filter Q = |B/A|² of a Butterworth low-pass (§3.4.2, Appendix A).

    Designed from the spec (``order``, ``cutoff_hz`` [Hz] at ``fs`` [Hz]) with scipy
    ``butter`` in second-order sections; applied forward-backward (``filtfilt``), so its
    magnitude at the cutoff is -6 dB (|H|² of the -3 dB single pass).

    Parameters
    ----------
    order : int
        Butterworth order, 1 to 20.
    cutoff_hz : float
        -3 dB cutoff of the single pass [Hz], in (0, fs/2).
    fs : float, optional
        Sample rate [Hz].

    Returns
    -------
    IlcFilter
        Zero-phase Q filter.

    Raises
    ------
    NanoposError
        If ``order`` is not an integer 1..20 or the cutoff is outside (0, fs/2).
    """
    require(float(order).is_integer() and 1 <= order <= 20, f"Q order must be an integer 1..20, got {order}")
    require(0 < cutoff_hz < fs / 2, f"Q cutoff must lie in (0, {fs / 2:g}) Hz, got {cutoff_hz}")
    z, p, k = sps.butter(int(order), cutoff_hz, fs=fs, output="zpk")
    return IlcFilter(z, p, k, 0, True, fs, f"Butterworth {int(order)}th {cutoff_hz:g} Hz (zero-phase)")


def unity_q(fs: float = 10_000.0) -> IlcFilter:
    """Q(z) = 1 (no robustness filtering).

    Parameters
    ----------
    fs : float, optional
        Sample rate [Hz].

    Returns
    -------
    IlcFilter
        The unit operator.
    """
    return IlcFilter([], [], 1.0, 0, False, fs, "Q=1")


#: Appendix A, the Q filter as printed (rounded to two decimals; 1e-6 scale on the numerator).
APPENDIX_A_Q_NUM = 1e-6 * np.array([0.29, 2.03, 6.11, 10.19, 10.19, 6.11, 2.03, 0.29])
APPENDIX_A_Q_DEN = np.array([1, -5.87, 14.85, -20.97, 17.84, -9.15, 2.61, -0.32])


def appendix_a_q_printed(fs: float = 10_000.0) -> IlcFilter:
    """The Q filter exactly as printed in Appendix A (``Qnum``, ``Qden``).

    The printed denominator is rounded to two decimals; its largest pole radius is 1.38,
    so the filter is unstable and its DC gain is negative.  The printed numbers agree, to
    the printed digits, with ``butter(7, 400 Hz)`` at 10 kHz: use :func:`butterworth_q`.

    Parameters
    ----------
    fs : float, optional
        Sample rate [Hz].

    Returns
    -------
    IlcFilter
        Zero-phase filter from :data:`APPENDIX_A_Q_NUM`, :data:`APPENDIX_A_Q_DEN`.
    """
    return IlcFilter.from_ba(APPENDIX_A_Q_NUM, APPENDIX_A_Q_DEN, 0, True, fs, "Appendix A Q (printed, unstable)")


def max_pole_radius(f: IlcFilter) -> float:
    """Largest pole radius of the causal part B/A of ``f``.

    Parameters
    ----------
    f : IlcFilter
        The filter.

    Returns
    -------
    float
        max |p_i| [-]; 0 without poles.
    """
    return float(np.max(np.abs(f.poles))) if f.poles.size else 0.0


def matching_butterworth(b, a, fs: float = 10_000.0, orders=range(1, 11), cutoffs_hz=None):
    """(order, cutoff_hz, max coefficient error) of the Butterworth closest to printed (b, a).

    Searches orders of the printed length and a 1 Hz cutoff grid; used to identify the
    design behind Appendix A's rounded coefficients.

    Parameters
    ----------
    b : array_like
        Printed numerator coefficients.
    a : array_like
        Printed denominator coefficients; the order searched is ``len(a) - 1``.
    fs : float, optional
        Sample rate [Hz].
    orders : iterable of int, optional
        Not used (the order is taken from ``a``).
    cutoffs_hz : array_like, optional
        Cutoffs to search [Hz]; default 50 to 1999 Hz in 1 Hz steps.

    Returns
    -------
    tuple of (int, float, float)
        Order, best cutoff [Hz] and the largest absolute denominator-coefficient error [-].
    """
    b = np.asarray(b, float)
    a = np.asarray(a, float)
    order = len(a) - 1
    cutoffs_hz = np.arange(50.0, 2000.0, 1.0) if cutoffs_hz is None else np.asarray(cutoffs_hz, float)
    best = (order, float("nan"), np.inf)
    for fc in cutoffs_hz:
        bb, aa = sps.butter(order, fc, fs=fs)
        err = float(np.max(np.abs(aa - a)))
        if err < best[2]:
            best = (order, float(fc), float(err))
    return best
