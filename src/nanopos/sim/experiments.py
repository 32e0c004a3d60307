"""Experiments on the twins (objects with ``run(twin)`` returning an :class:`ExperimentResult`).

Hold (§3.3, §5.2), Step (2 mm and 20 nm, §3.3; 1.5 mm and 20 nm over 9 mm, Fig. 5.8), Sine
(4 mm 2 Hz, §3.3), BandLimitedTriangle (4 mm 2 Hz, first three odd harmonics, §3.5.2),
Circle (two axes 90 deg apart, §5.2/5.4), Chirp (identification, §3.2.1).  Periodic
references start with a raised-cosine fade-in (``fade_s``) and the metrics are taken over
the last ``measure_periods`` periods, as a rig is run into steady state before measuring.
All lengths in metres, times in seconds, frequencies in hertz.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from nanopos.errors import NanoposError
from nanopos.sim import metrics as M
from nanopos.sim.twin import SimRecord, check_samples


@dataclass
class ExperimentResult:
    """Record plus metrics (dict of floats, SI units; names end in their unit).

    Parameters
    ----------
    name : str
        Experiment name (e.g. ``'sine'``).
    record : SimRecord
        The simulated record.
    metrics : dict
        Metrics, SI units, names ending in their unit (``rms_error_m`` [m], ...).
    window : slice, optional
        Samples the metrics were taken over; default all.
    inputs : dict, optional
        The experiment inputs (:func:`experiment_inputs`).
    notes : list, optional
        Remarks (e.g. why settling was not reached).
    """

    name: str
    record: SimRecord
    metrics: dict
    window: slice = field(default_factory=lambda: slice(None))
    inputs: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)


# Unit suffix of each experiment input (dataclass field) in :func:`experiment_inputs`; counts
# and indices are dimensionless and keep their name.  A chirp's amplitude is a command [V].
_INPUT_UNITS = {"amplitude": "m", "frequency": "hz", "periods": "", "measure_periods": "", "fade_s": "",
                "duration": "s", "position": "m", "settle": "s", "size": "m", "n_steps": "", "dwell": "s",
                "start": "m", "axis": "", "rise_time": "s", "n_harmonics": "", "f_min": "hz", "f_max": "hz",
                "diameter": "m", "hold": "m", "ramp_s": ""}


def experiment_inputs(exp) -> dict:
    """The inputs of experiment ``exp`` as a flat dict whose keys end in their unit.

    Parameters
    ----------
    exp : dataclass
        One of the experiments of this module (:class:`Sine`, :class:`Step`, ...).

    Returns
    -------
    dict
        ``{"experiment": name, "amplitude_m": 4e-3, "frequency_hz": 2.0, "periods": 4, ...}``:
        lengths [m], times [s], frequencies [Hz], a chirp's amplitude [V]; counts and indices
        without a suffix; tuples (a hold point) as lists.
    """
    import dataclasses

    out: dict = {"experiment": _NAMES.get(type(exp), type(exp).__name__.lower())}
    for f in dataclasses.fields(exp):
        unit = "v" if (isinstance(exp, Chirp) and f.name == "amplitude") else _INPUT_UNITS.get(f.name, "")
        v = getattr(exp, f.name)
        v = [float(x) for x in v] if isinstance(v, (tuple, list)) else v
        out[f"{f.name}_{unit}" if unit else f.name] = v
    return out


def _result(exp, name: str, rec: SimRecord, metrics: dict, window: slice | None = None,
            notes: list | None = None) -> ExperimentResult:
    """An :class:`ExperimentResult` that echoes the inputs of ``exp``."""
    return ExperimentResult(name, rec, metrics, slice(None) if window is None else window,
                            experiment_inputs(exp), list(notes or []))


def steady_periods(frequency: float, fade_s: float = 0.5, measure_periods: int = 1, minimum: int = 4) -> int:
    """Fewest periods of a periodic experiment whose measured period(s) follow the whole fade-in.

    The fade-in takes ``ceil(fade_s * frequency)`` periods; the measured ones come after it, so
    ``measure_periods + ceil(fade_s * frequency)`` periods (at least ``minimum``) give metrics
    without the fade-in warning.

    Parameters
    ----------
    frequency : float
        Frequency [Hz], > 0.
    fade_s : float
        Raised-cosine fade-in [s], >= 0.
    measure_periods : int
        Last periods the metrics are taken over, >= 1.
    minimum : int
        Fewest periods returned (4: the §3.3 default).

    Returns
    -------
    int
        Periods to run.

    Raises
    ------
    NanoposError
        If ``frequency`` is not positive or ``fade_s`` is negative.
    """
    if not (math.isfinite(frequency) and frequency > 0) or not (math.isfinite(fade_s) and fade_s >= 0):
        raise NanoposError(f"frequency must be > 0 [Hz] and fade_s >= 0 [s], got {frequency!r}, {fade_s!r}")
    return max(int(minimum), int(measure_periods) + int(math.ceil(fade_s * frequency - 1e-9)))


def _fade(n: int, n_fade: int, n_measure: int = 0, need_periods: int = 0) -> np.ndarray:
    """Raised-cosine fade-in of ``n_fade`` samples over ``n``; a warning when it reaches into the
    last ``n_measure`` (measured) samples, whose metrics are then not steady state."""
    if n_measure and n_fade > n - n_measure:
        warnings.warn(f"the {n_fade}-sample fade-in reaches into the measured period(s), whose metrics are then "
                      f"not steady state: run at least {need_periods} periods", RuntimeWarning, stacklevel=3)
    w = np.ones(n)
    if n_fade > 0:
        k = np.arange(min(n_fade, n))
        w[:k.size] = 0.5 - 0.5 * np.cos(np.pi * k / n_fade)
    return w


def _check_pos(**kw):
    for k, v in kw.items():
        if not (v > 0 and math.isfinite(v)):
            raise NanoposError(f"{k} must be positive and finite, got {v!r}")


def _n(seconds: float, fs: float, what: str) -> int:
    """Samples [-] in ``seconds`` [s] at ``fs`` [Hz], refusing runs too long to hold in memory."""
    n = float(seconds) * fs
    return check_samples(round(n) if math.isfinite(n) else n, what, fs)


def _axes(twin) -> int:
    return getattr(twin, "nch", 1)


def _tracking_metrics(rec: SimRecord, w: slice, fs: float, f0: float | None, steady: slice | None = None) -> dict:
    e = rec.error[w]
    # window_mean_power_w: mean coil power over the measured window, summed over the axes; the
    # twin's limit report holds the whole-run mean of the most loaded axis (run_mean_power_w)
    out = {"rms_error_m": M.rms(e), "peak_error_m": M.peak(e),
           "window_mean_power_w": float(np.mean(np.sum(np.atleast_2d(rec.power[w].T).T.reshape(len(e), -1), axis=1))),
           "peak_power_w": rec.limits.get("peak_power_w", 0.0), "peak_voltage_v": rec.limits.get("peak_voltage_v", 0.0)}
    # THD of the output over the steady part (after the fade-in) when it holds >= 10 periods,
    # so that the window's lobes of neighbouring harmonics do not overlap
    ws = steady or w
    if f0 is not None and np.ndim(rec.y) == 1 and (ws.stop - ws.start) / fs * f0 >= 10:
        out["output_thd_db"] = M.output_thd_db(rec.y[ws], fs, f0)
    return out


@dataclass
class Hold:
    """Position hold at ``position`` [m] for ``duration`` [s]; metrics after ``settle`` [s].

    Parameters
    ----------
    duration : float, optional
        Hold time [s], > 0.
    position : float, optional
        Held position [m] (both axes of an XY twin).
    settle : float, optional
        Time before the metrics window [s], >= 0 and < ``duration``.
    """

    duration: float = 2.0
    position: float = 0.0
    settle: float = 0.5

    def run(self, twin) -> ExperimentResult:
        """Run the hold on ``twin``.

        Parameters
        ----------
        twin : object
            A digital twin (sample rate ``fs`` [Hz]; single-axis, or XY with ``nch`` = 2).

        Returns
        -------
        ExperimentResult
            The record, the metrics (``noise_rms_m``, ``noise_pp_m`` at 1 kHz, ``true_noise_rms_m``
            [m], ``window_mean_power_w`` [W]) and the echoed inputs.

        Raises
        ------
        NanoposError
            If ``duration`` is not positive, ``settle`` is negative or not shorter than the
            duration, ``position`` is not finite, or the run is too long.
        """
        _check_pos(duration=self.duration)
        if not (self.settle >= 0 and math.isfinite(self.settle)):
            raise NanoposError(f"settle must be >= 0 and finite [s], got {self.settle!r}")
        if not math.isfinite(self.position):
            raise NanoposError(f"position must be finite [m], got {self.position!r}")
        fs = twin.fs
        n = _n(self.duration, fs, "the hold")
        ns = int(round(self.settle * fs))
        if ns >= n:
            raise NanoposError("settle time must be shorter than the duration")
        shape = (n,) if _axes(twin) == 1 else (n, 2)
        r = np.full(shape, self.position)
        rec = twin.run_closed_loop(r)
        w = slice(ns, n)
        e = rec.y[w] - np.mean(rec.y[w], axis=0)
        step = max(1, int(round(fs / 1000.0)))  # 1 kHz measurement bandwidth (§3.2)
        m = {"noise_rms_m": M.rms_ac(e), "noise_pp_m": M.peak_to_peak(e[::step]),
             "true_noise_rms_m": M.rms_ac(rec.y_true[w]),
             "window_mean_power_w": float(np.mean(np.sum(np.atleast_2d(rec.power[w].T).T, axis=1)))}
        return _result(self, "hold", rec, m, w)


@dataclass
class Step:
    """Steps of ``size`` [m] every ``dwell`` [s], ``n_steps`` of them, from ``start`` [m].

    ``rise_time`` [s] shapes each step as a raised-cosine ramp (the thesis does not say how
    its 2 mm steps were commanded; a raw 2 mm step needs about 50 V and saturates the DAC,
    which the twin reports).  0 gives ideal steps.

    Parameters
    ----------
    size : float, optional
        Step size [m], non-zero.
    n_steps : int, optional
        Number of steps, >= 1.
    dwell : float, optional
        Time at each level [s], > 0.
    start : float, optional
        First level [m].
    axis : int, optional
        Stepped axis of an XY twin (0: X, 1: Y).
    rise_time : float, optional
        Raised-cosine ramp time [s], >= 0 and shorter than ``dwell``.
    """

    size: float = 2e-3
    n_steps: int = 2
    dwell: float = 0.5
    start: float = 0.0
    axis: int = 1
    rise_time: float = 0.05

    def run(self, twin) -> ExperimentResult:
        """Run the steps on ``twin``.

        Parameters
        ----------
        twin : object
            A digital twin (sample rate ``fs`` [Hz]; single-axis, or XY with ``nch`` = 2).

        Returns
        -------
        ExperimentResult
            The record, the metrics (``settling_time_s`` [s], ``settling_band_m``,
            ``measurement_noise_rms_m``, ``steady_state_rms_m``, ``overshoot_m`` [m],
            ``peak_power_w`` [W]; see :func:`step_metrics`) and the echoed inputs.

        Raises
        ------
        NanoposError
            If ``dwell`` is not positive, ``size`` is zero or not finite, ``n_steps`` is not an
            integer >= 1, ``start`` or ``rise_time`` is invalid, ``rise_time`` is not shorter than
            the dwell, or the run is too long.
        """
        _check_pos(dwell=self.dwell)
        if not (math.isfinite(self.size) and self.size != 0):
            raise NanoposError(f"step size must be non-zero and finite [m], got {self.size!r}")
        if not (isinstance(self.n_steps, (int, np.integer)) and self.n_steps >= 1):
            raise NanoposError(f"n_steps must be an integer >= 1, got {self.n_steps!r}")
        if not (math.isfinite(self.start) and math.isfinite(self.rise_time) and self.rise_time >= 0):
            raise NanoposError("start [m] must be finite and rise_time [s] finite and >= 0")
        fs = twin.fs
        nd = _n(self.dwell, fs, "a step dwell")
        _n((self.n_steps + 1) * self.dwell, fs, f"{self.n_steps} steps of {self.dwell:g} s")
        levels = self.start + self.size * np.arange(self.n_steps + 1)
        r1 = np.repeat(levels, nd)
        nr = int(round(self.rise_time * fs))
        if nr > 1:
            if nr >= nd:
                raise NanoposError("rise_time must be shorter than the dwell")
            kern = np.diff(0.5 - 0.5 * np.cos(np.pi * np.arange(nr + 1) / nr))
            r1 = levels[0] + np.cumsum(np.convolve(np.diff(np.concatenate([[levels[0]], r1])), kern)[:r1.size])
        if _axes(twin) == 1:
            r = r1
        else:
            r = np.zeros((r1.size, 2))
            r[:, self.axis] = r1
        rec = twin.run_closed_loop(r)
        y = rec.y if _axes(twin) == 1 else rec.y[:, self.axis]
        # measurement noise: the measured position at rest, over the second half of the first
        # dwell (before any step), about its mean
        noise = M.rms_ac(y[nd // 2:nd])
        segs = [y[j * nd:(j + 1) * nd] - levels[j - 1] for j in range(1, self.n_steps + 1)]
        st = [step_metrics(seg, fs, self.size, noise) for seg in segs]
        tail = np.concatenate([y[j * nd + nd // 2:(j + 1) * nd] - levels[j] for j in range(self.n_steps + 1)])
        times = [s_["settling_time_s"] for s_ in st]
        m = {"settling_time_s": float(max(times)) if all(math.isfinite(x) for x in times) else math.nan,
             "settling_band_m": st[0]["settling_band_m"], "measurement_noise_rms_m": noise,
             "steady_state_rms_m": M.rms_ac(tail),
             "overshoot_m": (float(max(s_["overshoot_m"] for s_ in st))
                             if all(math.isfinite(s_["overshoot_m"]) for s_ in st) else math.nan),
             "peak_power_w": rec.limits["peak_power_w"]}
        notes = sorted({s_["note"] for s_ in st if s_["note"]})
        return _result(self, "step", rec, m, None, notes)


def step_metrics(response, fs: float, size: float, noise_rms: float = 0.0) -> dict:
    """Settling time and overshoot of one step response, by :func:`control.step_info`.

    The settling band is ``max(2 % of |size|, 10 nm, 4 * noise_rms)``: a band narrower than
    the measurement noise would be left by noise alone and report the whole record as the
    settling time.  Where that band is wider than half the step, the step is not resolved
    against the noise and the settling time is reported as not reached (NaN) with a note;
    likewise where the response is still outside the band at the end of the record.

    Parameters
    ----------
    response : array_like
        Measured response [m] to the step, relative to the level before it (from about 0
        to about ``size``), sampled at ``fs`` from the start of the step.
    fs : float
        Sample rate [Hz].
    size : float
        Commanded step [m] (non-zero).
    noise_rms : float
        RMS measurement noise [m] at rest (0: noise-free).

    Returns
    -------
    dict
        ``settling_time_s`` [s] (NaN: not reached), ``settling_band_m`` [m] (half width),
        ``overshoot_m`` [m] (beyond ``size``, >= 0; NaN where the step is not resolved against
        the noise) and ``note`` (why settling was not reached, else ``""``).
    """
    import control

    yr = np.asarray(response, float)
    size = float(size)
    band = max(0.02 * abs(size), 10e-9, 4.0 * float(noise_rms))
    out = {"settling_time_s": math.nan, "settling_band_m": band, "overshoot_m": 0.0, "note": ""}
    if yr.size < 2 or size == 0:
        out["note"] = "the step record is too short"
        return out
    if not np.any(np.sign(size) * (yr - 0.9 * size) >= 0):      # step_info needs the 90 % rise
        out["note"] = "the response never reached 90 % of the step"
        out["overshoot_m"] = 0.0
        return out
    # positional (time points, their number, final value): the keyword names changed in 0.10.2
    info = control.step_info(yr, np.arange(yr.size) / fs, None, size, SettlingTimeThreshold=band / abs(size))
    out["overshoot_m"] = float(info["Overshoot"]) / 100.0 * abs(size)
    if band > 0.5 * abs(size):          # the noise, not the loop, sets both numbers: not reported
        out["overshoot_m"] = math.nan
        out["note"] = (f"settling and overshoot not resolved: the band of 4x the measurement noise "
                       f"({band * 1e9:.3g} nm) is wider than half the {abs(size) * 1e9:.3g} nm step")
    elif not math.isfinite(info["SettlingTime"]):
        out["note"] = f"settling not reached: still outside +-{band * 1e9:.3g} nm at the end of the dwell"
    else:
        out["settling_time_s"] = float(info["SettlingTime"])
    return out


@dataclass
class _Periodic:
    amplitude: float = 4e-3
    frequency: float = 2.0
    periods: int = 4
    measure_periods: int = 1
    fade_s: float = 0.5

    def waveform(self, t: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def reference(self, fs: float) -> np.ndarray:
        """The reference samples [m] (with fade-in) at ``fs`` [Hz]."""
        _check_pos(amplitude=self.amplitude, frequency=self.frequency)
        if not (isinstance(self.periods, (int, np.integer)) and self.periods >= 1):
            raise NanoposError(f"periods must be an integer >= 1, got {self.periods!r}")
        if self.measure_periods > self.periods:
            raise NanoposError("measure_periods must not exceed periods")
        if self.frequency >= fs / 2:
            raise NanoposError(f"frequency {self.frequency:g} Hz must be below the Nyquist frequency {fs / 2:g} Hz")
        n = _n(self.periods / self.frequency, fs, f"{self.periods} periods at {self.frequency:g} Hz")
        t = np.arange(n) / fs
        nm = int(round(self.measure_periods * fs / self.frequency))
        need = self.measure_periods + int(math.ceil(self.fade_s * self.frequency))
        return self.waveform(t) * _fade(n, int(round(self.fade_s * fs)), nm, need)

    def run(self, twin) -> ExperimentResult:
        fs = twin.fs
        r = self.reference(fs)
        if _axes(twin) == 2:
            rr = np.zeros((r.size, 2))
            rr[:, 1] = r
            r = rr
        rec = twin.run_closed_loop(r)
        n = r.shape[0]
        nm = int(round(self.measure_periods * fs / self.frequency))
        w = slice(n - nm, n)
        n_steady = int(math.ceil(self.fade_s * self.frequency)) * int(round(fs / self.frequency))
        rec_m = _tracking_metrics(rec, w, fs, self.frequency, slice(min(n_steady, n), n))
        return _result(self, _NAMES.get(type(self), type(self).__name__.lower()), rec, rec_m, w)


@dataclass
class Sine(_Periodic):
    """A sinusoid of ``amplitude`` [m] and ``frequency`` [Hz] (4 mm, 2 Hz in §3.3).

    Run on an XY twin, the sine is commanded on Y (X held at 0).

    Parameters
    ----------
    amplitude : float, optional
        Amplitude [m], > 0.
    frequency : float, optional
        Frequency [Hz], > 0 and below Nyquist.
    periods : int, optional
        Periods run, >= 1.
    measure_periods : int, optional
        Last periods the metrics are taken over, <= ``periods``.
    fade_s : float, optional
        Raised-cosine fade-in [s].
    """

    def waveform(self, t):
        """amplitude·sin(2π·frequency·t) [m].

        Parameters
        ----------
        t : numpy.ndarray
            Times [s].

        Returns
        -------
        numpy.ndarray
            Reference [m] without fade-in.
        """
        return self.amplitude * np.sin(2 * np.pi * self.frequency * t)


@dataclass
class BandLimitedTriangle(_Periodic):
    """Triangle of ``amplitude`` [m] truncated to its first ``n_harmonics`` odd harmonics (§3.5.2).

    The Fourier series (8/pi^2) sum (-1)^k sin((2k+1) w t)/(2k+1)^2 of the unit triangle,
    scaled so that the peak of the truncated wave equals ``amplitude``.

    Parameters
    ----------
    n_harmonics : int, optional
        Number of odd harmonics kept, >= 1 (default 3).

    Other Parameters
    ----------------
    amplitude : float, optional
        Amplitude [m], > 0 (default 4e-3; common to the periodic experiments, as :class:`Sine`).
    frequency : float, optional
        Frequency [Hz], > 0 and below Nyquist (default 2).
    periods : int, optional
        Periods run, >= 1 (default 4).
    measure_periods : int, optional
        Last periods the metrics are taken over, <= ``periods`` (default 1).
    fade_s : float, optional
        Raised-cosine fade-in [s] (default 0.5).
    """

    n_harmonics: int = 3

    def waveform(self, t):
        """The truncated triangle [m], peak ``amplitude``.

        Parameters
        ----------
        t : numpy.ndarray
            Times [s].

        Returns
        -------
        numpy.ndarray
            Reference [m] without fade-in.

        Raises
        ------
        NanoposError
            If ``n_harmonics`` < 1.
        """
        if self.n_harmonics < 1:
            raise NanoposError("n_harmonics must be >= 1")
        w = 2 * np.pi * self.frequency
        k = np.arange(self.n_harmonics)
        wave = lambda tt: np.sum(((-1.0) ** k / (2 * k + 1) ** 2)[:, None]
                                 * np.sin(np.outer(2 * k + 1, w * np.atleast_1d(tt))), axis=0)
        pk = float(np.max(np.abs(wave(np.linspace(0, 1 / self.frequency, 4001)))))
        return self.amplitude * wave(t) / pk


@dataclass
class Chirp:
    """Open-loop linear chirp of ``amplitude`` [V] from f_min to f_max [Hz] over ``duration`` [s].

    Parameters
    ----------
    amplitude : float, optional
        Command amplitude [V], > 0.
    f_min : float, optional
        Start frequency [Hz], > 0.
    f_max : float, optional
        End frequency [Hz], f_min < f_max < Nyquist.
    duration : float, optional
        Sweep time [s], > 0.
    """

    amplitude: float = 0.005
    f_min: float = 1.0
    f_max: float = 1000.0
    duration: float = 4.0

    def run(self, twin) -> ExperimentResult:
        """Run the chirp open loop on ``twin`` (on X of an XY twin).

        Parameters
        ----------
        twin : object
            A digital twin (sample rate ``fs`` [Hz]; single-axis, or XY with ``nch`` = 2).

        Returns
        -------
        ExperimentResult
            The record, the metrics (``peak_displacement_m`` [m], ``peak_power_w`` [W]) and the
            echoed inputs.

        Raises
        ------
        NanoposError
            If a parameter is not positive, f_min < f_max < Nyquist does not hold, or the run is
            too long.
        """
        from scipy import signal

        _check_pos(amplitude=self.amplitude, duration=self.duration, f_min=self.f_min, f_max=self.f_max)
        fs = twin.fs
        if not self.f_min < self.f_max < fs / 2:
            raise NanoposError(f"need f_min < f_max < {fs / 2:g} Hz (Nyquist), got {self.f_min:g} and {self.f_max:g} Hz")
        t = np.arange(_n(self.duration, fs, "the chirp")) / fs
        u = self.amplitude * signal.chirp(t, self.f_min, self.duration, self.f_max)
        if _axes(twin) == 2:
            u = np.column_stack([u, np.zeros_like(u)])
        rec = twin.run_open_loop(u, record=True)
        m = {"peak_displacement_m": M.peak(rec.y_true), "peak_power_w": rec.limits["peak_power_w"]}
        return _result(self, "chirp", rec, m)


@dataclass
class Circle:
    """Circle of ``diameter`` [m] at ``frequency`` [Hz]: X = R cos, Y = R sin (90 deg apart).

    Parameters
    ----------
    diameter : float, optional
        Diameter 2R [m], > 0.
    frequency : float, optional
        Frequency [Hz], > 0 and below Nyquist.
    periods : int, optional
        Periods run.
    measure_periods : int, optional
        Last periods the metrics are taken over, 1 <= measure_periods <= periods.
    fade_s : float, optional
        Raised-cosine fade-in [s].
    """

    diameter: float = 5e-3
    frequency: float = 1.0
    periods: int = 3
    measure_periods: int = 1
    fade_s: float = 0.5

    def run(self, twin) -> ExperimentResult:
        """Run the circle on the XY ``twin``.

        Parameters
        ----------
        twin : object
            A digital twin (sample rate ``fs`` [Hz]; single-axis, or XY with ``nch`` = 2).

        Returns
        -------
        ExperimentResult
            The record, the metrics (``contour_rms_m``, ``contour_peak_m``, ``rms_error_x_m``,
            ``rms_error_y_m`` [m], ``peak_power_w`` [W]) and the echoed inputs.

        Raises
        ------
        NanoposError
            If the twin is not XY, the diameter or frequency is not positive, the periods are
            invalid, the frequency is not below Nyquist, or the run is too long.
        """
        if _axes(twin) != 2:
            raise NanoposError("a circle needs the XY twin")
        _check_pos(diameter=self.diameter, frequency=self.frequency)
        if not (isinstance(self.periods, (int, np.integer)) and self.periods >= self.measure_periods >= 1):
            raise NanoposError(f"periods must be an integer >= measure_periods >= 1, got {self.periods!r}")
        fs = twin.fs
        if self.frequency >= fs / 2:
            raise NanoposError(f"frequency {self.frequency:g} Hz must be below the Nyquist frequency {fs / 2:g} Hz")
        n = _n(self.periods / self.frequency, fs, f"{self.periods} periods at {self.frequency:g} Hz")
        t = np.arange(n) / fs
        R = self.diameter / 2
        nm = int(round(self.measure_periods * fs / self.frequency))
        need = self.measure_periods + int(math.ceil(self.fade_s * self.frequency))
        fade = _fade(n, int(round(self.fade_s * fs)), nm, need)
        r = np.column_stack([R * np.cos(2 * np.pi * self.frequency * t) * fade,
                             R * np.sin(2 * np.pi * self.frequency * t) * fade])
        rec = twin.run_closed_loop(r)
        w = slice(n - nm, n)
        ce = M.contour_error(rec.y[w], center=(0.0, 0.0), radius=R)
        m = {"contour_rms_m": M.rms(ce), "contour_peak_m": M.peak(ce),
             "rms_error_x_m": M.rms(rec.error[w, 0]), "rms_error_y_m": M.rms(rec.error[w, 1]),
             "peak_power_w": rec.limits["peak_power_w"]}
        return _result(self, "circle", rec, m, w)


@dataclass
class CrossAxis(_Periodic):
    """Cross-axis coupling: a sine of ``amplitude`` [m], ``frequency`` [Hz] on X only, Y held.

    The stage first moves smoothly (``ramp_s`` [s], then as long again to settle) from rest to
    ``hold`` (X0, Y0) [m]; then X = X0 + sine (with fade-in), Y = Y0.  Metrics over the last
    ``measure_periods``: ``cross_rms_m`` / ``cross_peak_m``, the Y error about its mean (what X
    motion puts into Y), ``cross_static_m`` its mean, and ``rms_error_x_m``.

    Parameters
    ----------
    amplitude : float, optional
        X sine amplitude [m], > 0 (default 1e-3).
    frequency : float, optional
        Frequency [Hz], > 0 and below Nyquist (default 1).
    periods : int, optional
        Periods run, >= 1 (default 3).
    hold : tuple of float, optional
        Held point (X0, Y0) [m].
    ramp_s : float, optional
        Ramp time to ``hold`` [s], > 0 when ``hold`` is not the origin.

    Other Parameters
    ----------------
    measure_periods : int, optional
        Last periods the metrics are taken over, <= ``periods`` (default 1; common to the
        periodic experiments, as :class:`Sine`).
    fade_s : float, optional
        Raised-cosine fade-in [s] (default 0.5).
    """

    amplitude: float = 1e-3
    frequency: float = 1.0
    periods: int = 3
    hold: tuple = (0.0, 0.0)
    ramp_s: float = 1.0

    def waveform(self, t):
        """amplitude·sin(2π·frequency·t) [m] (added to X0).

        Parameters
        ----------
        t : numpy.ndarray
            Times [s].

        Returns
        -------
        numpy.ndarray
            X reference about X0 [m] without fade-in.
        """
        return self.amplitude * np.sin(2 * np.pi * self.frequency * t)

    def run(self, twin) -> ExperimentResult:
        """Run the cross-axis experiment on the XY ``twin``.

        Parameters
        ----------
        twin : object
            A digital twin (sample rate ``fs`` [Hz]; single-axis, or XY with ``nch`` = 2).

        Returns
        -------
        ExperimentResult
            The record, the metrics (``cross_rms_m``, ``cross_peak_m``, ``cross_static_m``,
            ``rms_error_x_m`` [m], ``peak_power_w`` [W]) and the echoed inputs.

        Raises
        ------
        NanoposError
            If the twin is not XY, ``hold`` is not a finite (X, Y) point, ``ramp_s`` is not
            positive for a hold off the origin, the sine parameters are invalid, or the run is
            too long.
        """
        if _axes(twin) != 2:
            raise NanoposError("a cross-axis experiment needs the XY twin")
        h = np.asarray(self.hold, float).reshape(-1)
        if h.shape != (2,) or not np.all(np.isfinite(h)):
            raise NanoposError(f"hold must be a finite (X, Y) point [m], got {self.hold!r}")
        fs = twin.fs
        if np.any(h != 0):
            _check_pos(ramp_s=self.ramp_s)
            n = _n(2 * self.ramp_s, fs, f"a {self.ramp_s:g} s ramp")
            s = np.clip(np.arange(n) / (self.ramp_s * fs), 0.0, 1.0)
            twin.run_closed_loop(np.outer(s * s * (3 - 2 * s), h))
        x = self.reference(fs)
        rec = twin.run_closed_loop(np.column_stack([h[0] + x, np.full(x.size, h[1])]))
        nm = int(round(self.measure_periods * fs / self.frequency))
        w = slice(x.size - nm, x.size)
        ey = rec.error[w, 1]
        m = {"cross_rms_m": M.rms(ey - ey.mean()), "cross_peak_m": float(np.max(np.abs(ey - ey.mean()))),
             "cross_static_m": float(ey.mean()), "rms_error_x_m": M.rms(rec.error[w, 0]),
             "peak_power_w": rec.limits["peak_power_w"]}
        return _result(self, "cross_axis", rec, m, w)


EXPERIMENTS = {"hold": Hold, "step": Step, "sine": Sine, "triangle": BandLimitedTriangle,
               "circle": Circle, "chirp": Chirp, "cross_axis": CrossAxis}
_NAMES = {Hold: "hold", Step: "step", Sine: "sine", BandLimitedTriangle: "bandlimitedtriangle", Circle: "circle",
          Chirp: "chirp", CrossAxis: "cross_axis"}
