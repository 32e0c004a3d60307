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
    """Record plus metrics (dict of floats, SI units; names end in their unit)."""

    name: str
    record: SimRecord
    metrics: dict
    window: slice = field(default_factory=lambda: slice(None))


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
    out = {"rms_error_m": M.rms(e), "peak_error_m": M.peak(e),
           "mean_power_w": float(np.mean(np.sum(np.atleast_2d(rec.power[w].T).T.reshape(len(e), -1), axis=1))),
           "peak_power_w": rec.limits.get("peak_power_w", 0.0), "peak_voltage_v": rec.limits.get("peak_voltage_v", 0.0)}
    # THD of the output over the steady part (after the fade-in) when it holds >= 10 periods,
    # so that the window's lobes of neighbouring harmonics do not overlap
    ws = steady or w
    if f0 is not None and np.ndim(rec.y) == 1 and (ws.stop - ws.start) / fs * f0 >= 10:
        out["output_thd_db"] = M.output_thd_db(rec.y[ws], fs, f0)
    return out


@dataclass
class Hold:
    """Position hold at ``position`` [m] for ``duration`` [s]; metrics after ``settle`` [s]."""

    duration: float = 2.0
    position: float = 0.0
    settle: float = 0.5

    def run(self, twin) -> ExperimentResult:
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
             "true_noise_rms_m": M.rms_ac(rec.y_true[w]), "mean_power_w": float(np.mean(rec.power[w]))}
        return ExperimentResult("hold", rec, m, w)


@dataclass
class Step:
    """Steps of ``size`` [m] every ``dwell`` [s], ``n_steps`` of them, from ``start`` [m].

    ``rise_time`` [s] shapes each step as a raised-cosine ramp (the thesis does not say how
    its 2 mm steps were commanded; a raw 2 mm step needs about 50 V and saturates the DAC,
    which the twin reports).  0 gives ideal steps.
    """

    size: float = 2e-3
    n_steps: int = 2
    dwell: float = 0.5
    start: float = 0.0
    axis: int = 1
    rise_time: float = 0.05

    def run(self, twin) -> ExperimentResult:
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
        settle = []
        for j in range(1, self.n_steps + 1):
            seg = y[j * nd:(j + 1) * nd] - levels[j]
            band = max(0.02 * abs(self.size), 10e-9)
            out = np.nonzero(np.abs(seg) > band)[0]
            settle.append((out[-1] + 1) / fs if out.size else 0.0)
        tail = np.concatenate([y[j * nd + nd // 2:(j + 1) * nd] - levels[j] for j in range(self.n_steps + 1)])
        m = {"settling_time_s": float(max(settle)), "steady_state_rms_m": M.rms_ac(tail),
             "overshoot_m": float(max(np.max(np.sign(self.size) * (y[j * nd:(j + 1) * nd] - levels[j]))
                                      for j in range(1, self.n_steps + 1))),
             "peak_power_w": rec.limits["peak_power_w"]}
        return ExperimentResult("step", rec, m)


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
        return ExperimentResult(type(self).__name__.lower(), rec, rec_m, w)


@dataclass
class Sine(_Periodic):
    """A sinusoid of ``amplitude`` [m] and ``frequency`` [Hz] (4 mm, 2 Hz in §3.3)."""

    def waveform(self, t):
        return self.amplitude * np.sin(2 * np.pi * self.frequency * t)


@dataclass
class BandLimitedTriangle(_Periodic):
    """Triangle of ``amplitude`` [m] truncated to its first ``n_harmonics`` odd harmonics (§3.5.2).

    The Fourier series (8/pi^2) sum (-1)^k sin((2k+1) w t)/(2k+1)^2 of the unit triangle,
    scaled so that the peak of the truncated wave equals ``amplitude``.
    """

    n_harmonics: int = 3

    def waveform(self, t):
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
    """Open-loop linear chirp of ``amplitude`` [V] from f_min to f_max [Hz] over ``duration`` [s]."""

    amplitude: float = 0.005
    f_min: float = 1.0
    f_max: float = 1000.0
    duration: float = 4.0

    def run(self, twin) -> ExperimentResult:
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
        return ExperimentResult("chirp", rec, m)


@dataclass
class Circle:
    """Circle of ``diameter`` [m] at ``frequency`` [Hz]: X = R cos, Y = R sin (90 deg apart)."""

    diameter: float = 5e-3
    frequency: float = 1.0
    periods: int = 3
    measure_periods: int = 1
    fade_s: float = 0.5

    def run(self, twin) -> ExperimentResult:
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
        return ExperimentResult("circle", rec, m, w)


EXPERIMENTS = {"hold": Hold, "step": Step, "sine": Sine, "triangle": BandLimitedTriangle,
               "circle": Circle, "chirp": Chirp}
