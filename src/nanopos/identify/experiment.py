"""Identification experiments: excite a rig, estimate the FRF, fit a model (§3.2.1, §5.2).

A *rig* is any callable mapping an input record u [V] to an output record y [m] at a
sample rate fs [Hz] - the digital twin (``open_loop_rig`` of the sim layer's ``identification`` module), a
wrapper around recorded hardware, or :class:`LinearRig` (a thesis transfer function with
encoder noise and quantisation, for tests and for the comparison experiment of the report).

:func:`chirp_identification` reproduces the thesis workflow: a periodic chirp from
f_min to f_max whose amplitude is scheduled from a prior model so that the stage stays
within a displacement bound (10 um in §3.2.1), a pilot-based rescale if the measured
peak exceeds the bound, the periodic FRF estimator with noise variance, log-binning and
an invfreqs-equivalent fit of chosen orders.  :func:`closed_loop_identification` is the
three-point variant with the loop closed.

:func:`twin_setup` holds the thesis' model structure (Eq. 3.1: 2/5; Eq. 5.2: 9/11 with the
fixed (s - 7500)/(s + 7500) pair); the sim layer's ``identification`` module runs these
experiments on the twin (``identify_on_twin``, ``identify_on_twin_closed_loop``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from nanopos.errors import NanoposError
from nanopos.identify import excitation as exc
from nanopos.identify.fit import FitResult, fit_report, fit_tf, fit_with_delay_search, nmp_pair
from nanopos.identify.frf import FRF, log_bin, periodic_estimate

Progress = Callable[[str, float], None]


@dataclass
class ChirpDesign:
    """Experiment design (SI): band [Hz], sweep law, period [s], number of averaged periods,
    transient periods skipped, displacement bound [m], actuator range [V], amplitude
    margin on the prior model, the fraction of the period tapered at each end, and how far
    beyond f_max the sweep runs (so that the end taper lies outside the analysed band).

    Attributes
    ----------
    f_min : float
        Lowest frequency of the band in Hz (default 1).
    f_max : float
        Highest frequency of the analysed band in Hz (default 1000).
    method : str
        Sweep law of :func:`~nanopos.identify.excitation.chirp_signal`, ``"logarithmic"``
        (default) or ``"linear"``.
    period_s : float
        Length of one chirp period in s (default 2).
    n_periods : int
        Number of averaged periods (default 4).
    n_skip : int
        Transient periods run first and skipped by the estimator (default 1).
    bound_m : float
        Displacement bound in m (default 10e-6, the 10 um of §3.2.1).
    u_max : float
        Actuator range: largest input amplitude in V (default 10).
    margin : float
        Fraction of ``bound_m`` the amplitude schedule aims at, in (0, 1] (default 0.5).
    taper_fraction : float
        Fraction of the period tapered (raised cosine) at each end (default 0.02).
    overshoot : float
        The sweep ends at ``overshoot * f_max`` (at most 0.45 fs) (default 1.15).
    """

    f_min: float = 1.0
    f_max: float = 1000.0
    method: str = "logarithmic"
    period_s: float = 2.0
    n_periods: int = 4
    n_skip: int = 1
    bound_m: float = 10e-6
    u_max: float = 10.0
    margin: float = 0.5
    taper_fraction: float = 0.02
    overshoot: float = 1.15


@dataclass
class IdentificationResult:
    """Everything an identification run produced (SI units).

    Attributes
    ----------
    frf : FRF
        The estimated frequency response [m/V] within the analysed band.
    frf_fit : FRF
        The response the model was fitted to (``frf``, or its log-binned copy).
    fit : FitResult
        The fitted model.
    report : list of dict
        Fit quality per band, :func:`~nanopos.identify.fit.fit_report` of ``frf``.
    fs : float
        Sample rate in Hz.
    u : ndarray, shape (N,)
        Input record in V (the command, for a closed-loop run).
    y : ndarray, shape (N,)
        Output record (position) in m.
    peak_displacement_m : float
        Largest |y - mean(y)| of the record in m.
    design : ChirpDesign or None
        The experiment design of an open-loop chirp run; None for a closed-loop run.
    notes : list of str
        Remarks of the run (rescales, method).
    """

    frf: FRF
    frf_fit: FRF
    fit: FitResult
    report: list[dict]
    fs: float
    u: np.ndarray
    y: np.ndarray
    peak_displacement_m: float
    design: ChirpDesign | None = None
    notes: list[str] = field(default_factory=list)


class LinearRig:
    """A transfer function G(s) [m/V] sampled with ZOH at fs, plus white position noise
    (``noise_rms`` [m]) and encoder quantisation (``quantum`` [m]).

    A linear stand-in for a rig (tests, comparison experiments); vectorised (scipy ``sosfilt``).

    Parameters
    ----------
    G : control.TransferFunction
        SISO plant [m/V]; proper, with distinct poles.
    fs : float
        Sample rate in Hz (default 10 kHz).
    noise_rms : float
        RMS of the white position noise added to the output, in m (0: none).
    quantum : float
        Encoder resolution in m; the output is rounded to multiples of it (0: none).
    seed : int
        Seed of the noise generator.

    Raises
    ------
    NanoposError
        If ``G`` is improper or has repeated poles.
    """

    def __init__(self, G, fs: float = 10_000.0, noise_rms: float = 0.0, quantum: float = 0.0, seed: int = 0):
        num = np.trim_zeros(np.asarray(G.num[0][0], dtype=float), "f")
        den = np.asarray(G.den[0][0], dtype=float)
        if num.size > den.size:
            raise NanoposError("LinearRig needs a proper transfer function")
        z, p = np.roots(num), np.roots(den)
        k = num[0] / den[0]
        if np.min(np.abs(p[:, None] - p[None, :]) + np.eye(p.size) * 1e300) < 1e-9 * np.max(np.abs(p)):
            raise NanoposError("LinearRig needs distinct poles")
        # exact ZOH equivalent of the modal (partial-fraction) form: G = D + sum r_i/(s - p_i);
        # r_i = k prod(p_i - z) / prod_{j != i}(p_i - p_j) is well conditioned even at order 11
        diff = p[:, None] - p[None, :]
        np.fill_diagonal(diff, 1.0)
        self._r = k * np.prod(p[:, None] - z[None, :], axis=1) / np.prod(diff, axis=1) if z.size else \
            k / np.prod(diff, axis=1)
        self._d = k if num.size == den.size else 0.0
        T = 1.0 / fs
        self._a = np.exp(p * T)
        self._b = np.where(np.abs(p) > 0, self._r * (self._a - 1) / np.where(p == 0, 1, p), self._r * T)
        self.fs = float(fs)
        self.noise_rms = float(noise_rms)
        self.quantum = float(quantum)
        self._rng = np.random.default_rng(seed)

    def __call__(self, u: np.ndarray) -> np.ndarray:
        from scipy import signal

        u = np.asarray(u, dtype=float)
        y = self._d * u
        for a, b in zip(self._a, self._b):  # one vectorised filter per pole (not per sample)
            y = y + np.real(signal.lfilter([0.0, b], [1.0, -a], u))
        if self.noise_rms:
            y = y + self._rng.normal(0.0, self.noise_rms, y.size)
        if self.quantum:
            y = self.quantum * np.round(y / self.quantum)
        return y


def _peak(y: np.ndarray) -> float:
    return float(np.max(np.abs(y - np.mean(y))))


def chirp_excitation(design: ChirpDesign, fs: float, prior_gain: Callable[[np.ndarray], np.ndarray] | None):
    """One period of the scheduled chirp and the full periodic input record [V].

    Parameters
    ----------
    design : ChirpDesign
        The experiment design.
    fs : float
        Sample rate in Hz.
    prior_gain : callable or None
        ``prior_gain(f_hz)`` -> |G| [m/V] of a prior model, which schedules the amplitude
        (:func:`~nanopos.identify.excitation.amplitude_schedule`); None: constant
        ``design.u_max``.

    Returns
    -------
    u_period : ndarray, shape (P,)
        One chirp period in V, P = round(period_s * fs).
    u : ndarray, shape ((n_skip + n_periods) * P,)
        The repeated input record in V.
    """
    if prior_gain is None:
        amp = design.u_max
    else:
        amp = exc.amplitude_schedule(prior_gain, design.bound_m, design.u_max, design.margin)
    f_end = min(design.f_max * max(design.overshoot, 1.0), 0.45 * fs)
    _, u1 = exc.chirp_signal(design.f_min, f_end, design.period_s, fs, amp, design.method,
                             taper_s=design.taper_fraction * design.period_s)
    return u1, exc.repeat_periods(u1, design.n_skip + design.n_periods)


def chirp_dac_warning(design: ChirpDesign, prior_gain: Callable[[np.ndarray], np.ndarray] | None, bits: int,
                      range_v: float, where: str = "") -> str | None:
    """Warning when the chirp of ``design`` falls below one DAC step somewhere in its band.

    Parameters
    ----------
    design : ChirpDesign
        The experiment design (band [Hz], bound [m], ``u_max`` [V], margin).
    prior_gain : callable or None
        ``prior_gain(f_hz)`` -> |G| [m/V] scheduling the amplitude (as :func:`chirp_excitation`);
        None: constant ``design.u_max``.
    bits : int
        DAC resolution [bit].
    range_v : float
        DAC range +- [V].
    where : str
        Where the DAC comes from, for the message.

    Returns
    -------
    str or None
        :func:`~nanopos.identify.excitation.dac_step_warning`'s line, or None.
    """
    amp = design.u_max if prior_gain is None else exc.amplitude_schedule(prior_gain, design.bound_m, design.u_max,
                                                                         design.margin)
    return exc.dac_step_warning(amp, design.f_min, design.f_max, bits, range_v, where,
                                None if prior_gain is None else design.bound_m)


def chirp_identification(rig: Callable[[np.ndarray], np.ndarray], fs: float, nb: int, na: int,
                         design: ChirpDesign | None = None,
                         prior_gain: Callable[[np.ndarray], np.ndarray] | None = None,
                         known=None, delay_s: float | str = "estimate", method: str = "sk",
                         per_decade: int = 0, weights="auto", max_reruns: int = 2,
                         progress: Progress | None = None, zoh: bool = True) -> IdentificationResult:
    """Run the §3.2.1 workflow on ``rig`` and fit a B/A model of orders nb/na.

    ``prior_gain(f_hz)`` -> |G| [m/V] schedules the chirp amplitude (None: constant
    ``u_max``).  If the measured peak displacement exceeds ``design.bound_m`` the input is
    scaled down (linear response assumed) and the experiment rerun, up to ``max_reruns``.
    ``delay_s`` [s] is a fixed known delay, or ``"estimate"`` to search it in [0, 10/fs]
    (see :func:`~nanopos.identify.fit.fit_with_delay_search`).  ``per_decade`` > 0 log-bins
    the FRF before fitting (faster, but averaging a curved response over a bin biases the
    poles by a few per cent; default off).  ``weights="auto"`` uses the
    periodic estimator's noise variance (maximum likelihood for output noise).  With ``zoh``
    the rig is taken to drive the plant through a zero-order hold at fs (a DAC), whose sinc
    droop is divided out of the data before fitting.

    Parameters
    ----------
    rig : callable
        ``rig(u)`` -> y: input record [V] to output record [m] of the same shape.
    fs : float
        Sample rate in Hz.
    nb : int
        Numerator degree of the model (including the known factor's).
    na : int
        Denominator degree of the model (including the known factor's).
    design : ChirpDesign, optional
        Experiment design; default ``ChirpDesign()``.
    prior_gain : callable, optional
        ``prior_gain(f_hz)`` -> |G| [m/V]; schedules the chirp amplitude (None: constant
        ``u_max``).
    known : tuple of array_like, optional
        (num, den) s-polynomials of a fixed factor (e.g. :func:`~nanopos.identify.fit.nmp_pair`).
    delay_s : float or "estimate"
        Fixed delay in s, or ``"estimate"`` (default) to search it in [0, 10/fs].
    method : {"sk", "aaa", "best"}
        Fitter of :func:`~nanopos.identify.fit.fit_tf`.
    per_decade : int
        Log-bin the FRF to this many points per decade before fitting; 0 (default): off.
    weights : str or array_like
        Fit weighting (see :func:`~nanopos.identify.fit.fit_sk`); default ``"auto"``.
    max_reruns : int
        Largest number of rescaled reruns when the peak exceeds ``design.bound_m``.
    progress : callable, optional
        ``progress(message, fraction)`` is called as the run advances.
    zoh : bool
        The rig drives the plant through a zero-order hold at ``fs``; its droop is divided out.

    Returns
    -------
    IdentificationResult
        The records, estimate, fit and its report.

    Raises
    ------
    NanoposError
        If the rig returns a record of another shape, the peak stays above the bound after
        ``max_reruns`` rescales, or ``delay_s`` is a string other than ``"estimate"``.
    """
    design = design or ChirpDesign()
    say = progress or (lambda msg, frac: None)
    u1, u = chirp_excitation(design, fs, prior_gain)
    n_period = u1.size
    hold_fs = fs if zoh else None
    notes = []
    for attempt in range(max_reruns + 1):
        say(f"running chirp experiment ({u.size / fs:.0f} s of data)", 0.1 + 0.1 * attempt)
        y = np.asarray(rig(u), dtype=float)
        if y.shape != u.shape:
            raise NanoposError(f"rig returned {y.shape} samples for an input of {u.shape}")
        peak = _peak(y)
        if peak <= design.bound_m:
            break
        u, k = exc.scale_to_bound(u, y, design.bound_m, 0.9)
        notes.append(f"peak {peak * 1e6:.2f} um exceeded the {design.bound_m * 1e6:g} um bound; input scaled by {k:.3f}")
    else:
        raise NanoposError(f"the stage stays above the {design.bound_m * 1e6:g} um bound after {max_reruns} rescales")
    say("estimating the frequency response", 0.5)
    frf = periodic_estimate(u, y, fs, n_period, design.n_skip)
    frf = frf.band(design.f_min, design.f_max)
    frf_fit = log_bin(frf, per_decade) if per_decade else frf
    say("fitting the transfer function", 0.7)
    if isinstance(delay_s, str):
        if delay_s != "estimate":
            raise NanoposError(f"delay must be a number of seconds or 'estimate', got '{delay_s}'")
        fit = fit_with_delay_search(frf_fit, nb, na, 10.0 / fs, method=method, known=known, weights=weights,
                                    hold_fs=hold_fs)
    else:
        fit = fit_tf(frf_fit, nb, na, method=method, known=known, delay_s=float(delay_s), weights=weights,
                     hold_fs=hold_fs)
    rep = fit_report(frf, fit)
    say("done", 1.0)
    return IdentificationResult(frf, frf_fit, fit, rep, fs, u, y, peak, design, notes)


# --------------------------------------------------------------------------- thesis model structure

TWIN_SYSTEMS = ("single-axis", "xy")


def twin_setup(system: str) -> dict:
    """Thesis model structure and prior for ``system``: orders, known factor, prior model.

    single-axis: Eq. (3.1), orders 2/5, no fixed factor; xy (Y axis): Eq. (5.2), orders 9/11
    with the fixed NMP pair (s - 7500)/(s + 7500).  The prior (the thesis model itself) is
    only used to schedule the chirp amplitude, never as a fit target.
    """
    from nanopos.plant import linear

    if system == "single-axis":
        # u_max: 80 % of the 25 V drive limit divided by the 5 V/V amplifier gain (§3.2, App. B)
        return {"nb": 2, "na": 5, "known": None, "prior": linear.single_axis_plant(),
                "equation": "Eq. (3.1)", "u_max": 4.0}
    if system == "xy":
        # u_max: at 4 V (4 A at 1 A/V) the twin's coil drive peaks at 33 V / 25 W, above its
        # 25 V / 20 W limits; 2 V keeps it near half of both
        return {"nb": 9, "na": 11, "known": nmp_pair(7500.0), "prior": linear.xy_plant(),
                "equation": "Eq. (5.2)", "u_max": 2.0}
    raise NanoposError(f"unknown twin '{system}'; choose from {', '.join(TWIN_SYSTEMS)}")


# --------------------------------------------------------------------------- closed loop


def closed_loop_identification(run_closed: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], fs: float,
                               nb: int, na: int, prior_plant, prior_controller, f_min: float = 1.0,
                               f_max: float = 1000.0, period_s: float = 2.0, n_periods: int = 10,
                               n_skip: int = 1, bound_m: float = 7e-6, u_max: float = 4.0, n_lines: int = 400,
                               known=None, delay_s: float | str = "estimate", method: str = "sk",
                               progress: Progress | None = None) -> IdentificationResult:
    """Identify the plant while the loop is closed (three-point method, P = H_ry / H_ru).

    The reference is a periodic Schroeder multisine on ``n_lines`` log-spaced FFT lines with
    line amplitudes proportional to 1/|C S| of the prior loop (so the controller output is
    spread evenly over frequency instead of peaking where C is large), scaled so that the
    reference peak is ``bound_m`` [m] and the predicted command peak at most ``u_max`` [V].
    ``run_closed(r)`` -> (u [V], y [m]) runs the loop.  See :func:`chirp_identification`
    for the fit arguments.

    Parameters
    ----------
    run_closed : callable
        ``run_closed(r)`` -> (u, y): runs the closed loop on the reference r [m] and returns the
        command u [V] and the position y [m].
    fs : float
        Sample rate in Hz.
    nb : int
        Numerator degree of the model (including the known factor's).
    na : int
        Denominator degree of the model (including the known factor's).
    prior_plant : callable
        ``prior_plant(s)`` -> P(s) [m/V] of a prior plant model at complex s [rad/s].
    prior_controller : callable
        ``prior_controller(s)`` -> C(s) [V/m] of the controller at complex s [rad/s].
    f_min : float
        Lowest excited frequency in Hz (default 1).
    f_max : float
        Highest excited frequency in Hz (default 1000).
    period_s : float
        Length of one multisine period in s (default 2).
    n_periods : int
        Number of averaged periods (default 10).
    n_skip : int
        Transient periods skipped (default 1).
    bound_m : float
        Peak of the reference in m (default 7e-6).
    u_max : float
        Largest predicted command peak in V (default 4).
    n_lines : int
        Number of excited log-spaced FFT lines (default 400).
    known : tuple of array_like, optional
        (num, den) s-polynomials of a fixed factor.
    delay_s : float or str
        Fixed delay in s, or ``"estimate"`` (default) to search it in [0, 10/fs]; any other
        string is refused.
    method : {"sk", "aaa", "best"}
        Fitter of :func:`~nanopos.identify.fit.fit_tf`.
    progress : callable, optional
        ``progress(message, fraction)`` is called as the run advances.

    Returns
    -------
    IdentificationResult
        The records, the three-point estimate (``frf`` and ``frf_fit`` alike), the fit and its
        report; ``design`` is None.
    """
    from nanopos.identify.frf import three_point_estimate

    if isinstance(delay_s, str) and delay_s != "estimate":      # before the (long) experiment runs
        raise NanoposError(f"delay must be a number of seconds or 'estimate', got '{delay_s}'")
    say = progress or (lambda msg, frac: None)
    n = int(round(period_s * fs))
    lines = exc.multisine_lines(f_min, f_max, fs, n, grid="log", n_lines=n_lines)
    s = 2j * np.pi * lines * fs / n
    P, C = np.asarray(prior_plant(s)), np.asarray(prior_controller(s))
    cs = np.abs(C / (1 + P * C))
    amp = 1.0 / np.maximum(cs, 1e-12)
    r1 = exc.schroeder_multisine(lines, n, amp / amp.max())
    r1 *= bound_m / np.max(np.abs(r1))
    spec = np.zeros(n // 2 + 1, complex)
    spec[lines] = np.fft.rfft(r1)[lines] * (C / (1 + P * C))
    u_pred = np.max(np.abs(np.fft.irfft(spec, n)))
    if u_pred > u_max:
        r1 *= u_max / u_pred
    r = exc.repeat_periods(r1, n_skip + n_periods)
    say(f"running closed-loop multisine ({r.size / fs:.0f} s of data)", 0.2)
    u, y = run_closed(r)
    u, y = np.asarray(u, dtype=float), np.asarray(y, dtype=float)
    say("estimating the frequency response (three-point)", 0.5)
    frf = three_point_estimate(r, u, y, fs, n_period=n, n_skip=n_skip).band(f_min, f_max)
    say("fitting the transfer function", 0.7)
    if isinstance(delay_s, str):
        fit = fit_with_delay_search(frf, nb, na, 10.0 / fs, method=method, known=known, weights="auto",
                                    hold_fs=fs)
    else:
        fit = fit_tf(frf, nb, na, method=method, known=known, delay_s=float(delay_s), weights="auto", hold_fs=fs)
    say("done", 1.0)
    return IdentificationResult(frf, frf, fit, fit_report(frf, fit), fs, u, y, _peak(y), None,
                                [f"closed loop, three-point method, {n_periods} periods of {n} samples"])

