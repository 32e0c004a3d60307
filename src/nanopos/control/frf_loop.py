"""Loop analysis directly on a measured frequency response (issue 12, item 2).

On a real rig the loop is checked on the measured plant FRF P(f) times the controller
model C, without fitting a plant first: L = P·C·z^-d, S = 1/(1+L), T = L/(1+L), the margins,
the Nyquist curve and the waterbed check, all at the measured frequencies.  A plant FRF
measured on a sampled rig (DAC command to sensor sample, what ``nanopos identify``
estimates) already contains the zero-order hold, so with a loop rate the controller is
evaluated as its discrete implementation (Tustin by default, ``C_d(e^{j2πf/f_s})``) and the
implementation delay ``d`` samples is a factor ``e^{-j2πf·d/f_s}``; without a loop rate the
controller is evaluated at s = j2πf.

Closed-loop stability is read from the data by counting the crossings of the real axis left
of -1 (:func:`nyquist_crossings`), which is the winding of 1 + L around 0 summed line by line.
The lines only fix that winding if the curve between two adjacent lines is resolved: the
count is withheld (``closed_loop_stable`` None, with the reason) where both arg L and
arg(1 + L) turn by more than ``MAX_LINE_STEP_DEG`` between adjacent lines, or where a peak of |L| >= 1 is
narrower than two line spacings at half power (a lightly damped mode whose half-power width
2ζf is below two lines), see :func:`winding_resolution`.

Where the FRF carries a coherence γ² (Welch estimators) or the variance of the estimate
(periodic estimator), the loop gets a confidence: the relative standard deviation of P,
σ/|P| = sqrt(var)/|P| or sqrt((1 - γ²)/(n γ²)) for n averages (Bendat & Piersol, Random
Data, §9.2.4), turned into a disk around every point of L that holds the true L with a
given probability (circular complex Gaussian error), and from it intervals on the phase
and gain margins and a robust distance of the Nyquist curve to -1.

FRF files are CSV (see :func:`write_frf_csv`): ``#`` comment lines, ``# fs = 10000`` (the
rate the FRF was measured at [Hz]), ``# averages = 4``, then a header row with ``f_hz``,
``re``, ``im`` (or ``mag``, ``phase_deg``) and optionally ``coherence`` and ``variance``.
"""

from __future__ import annotations

import io as _io
from dataclasses import dataclass, field
from pathlib import Path

import control
import numpy as np

from nanopos.control import analysis as an
from nanopos.errors import NanoposError
from nanopos.identify.frf import FRF

#: columns of an FRF CSV (re/im may be replaced by mag/phase_deg; coherence, variance optional)
FRF_COLUMNS = ("f_hz", "re", "im", "coherence", "variance")
MIN_POINTS = 8
#: largest turn of arg(1 + L) between adjacent lines for which the Nyquist count is trusted [deg]
MAX_LINE_STEP_DEG = 90.0
#: a peak of |L| whose neighbours both lie below it times this is narrower than 2 lines at half power
HALF_POWER = 1.0 / np.sqrt(2.0)
MAX_POINTS = 2_000_000
DEFAULT_CONFIDENCE = 0.95


# --------------------------------------------------------------------------- FRF files
@dataclass(frozen=True)
class FrfData:
    """A measured plant frequency response with what is known about how it was measured.

    Attributes
    ----------
    frf : nanopos.identify.frf.FRF
        Frequencies [Hz], complex response [unit], optional coherence and variance.
    fs_hz : float or None
        Sample rate of the measurement [Hz] (the loop rate of the rig); None if unknown.
    averages : int or None
        Number of averaged periods/segments behind the coherence (for its confidence).
    unit : str
        Unit of the response (``m/V``).
    source : str
        Where it came from (file name, estimator).
    """

    frf: FRF
    fs_hz: float | None = None
    averages: int | None = None
    unit: str = "m/V"
    source: str = ""


def _check_frf(frf: FRF, where: str = "FRF") -> None:
    f, h = np.asarray(frf.f_hz, float), np.asarray(frf.response, complex)
    if f.ndim != 1 or h.shape != f.shape:
        raise NanoposError(f"{where}: frequencies and response must be 1-D arrays of equal length")
    if not MIN_POINTS <= f.size <= MAX_POINTS:
        raise NanoposError(f"{where}: {f.size} frequency points; need {MIN_POINTS}..{MAX_POINTS}")
    if not (np.all(np.isfinite(f)) and np.all(np.isfinite(h))):
        raise NanoposError(f"{where}: frequencies and response must be finite (no NaN/inf)")
    if f[0] <= 0 or np.any(np.diff(f) <= 0):
        raise NanoposError(f"{where}: frequencies must be positive and strictly increasing [Hz]")
    if np.any(h == 0):
        raise NanoposError(f"{where}: the response is exactly zero at {f[h == 0][0]:g} Hz; drop that line")
    if frf.coherence is not None:
        c = np.asarray(frf.coherence, float)
        if c.shape != f.shape or not np.all(np.isfinite(c)) or np.any((c < 0) | (c > 1)):
            raise NanoposError(f"{where}: coherence must hold one value in [0, 1] per frequency")
    if frf.variance is not None:
        v = np.asarray(frf.variance, float)
        if v.shape != f.shape or not np.all(np.isfinite(v)) or np.any(v < 0):
            raise NanoposError(f"{where}: variance must hold one finite value >= 0 per frequency")


def write_frf_csv(path: str | Path, frf: FRF, fs_hz: float | None = None, averages: int | None = None,
                  unit: str = "m/V", overwrite: bool = False) -> Path:
    """Write a plant FRF as CSV (``f_hz, re, im[, coherence][, variance]``), atomically.

    Parameters
    ----------
    path : str or Path
        Target file (``.csv``).
    frf : nanopos.identify.frf.FRF
        The estimate (e.g. ``IdentificationResult.frf``).
    fs_hz : float, optional
        Sample rate of the measurement [Hz], written as ``# fs = ...``.
    averages : int, optional
        Averages behind the coherence, written as ``# averages = ...``.
    unit : str
        Unit of the response, written as a comment.
    overwrite : bool
        Replace an existing file.

    Returns
    -------
    Path
        The file written (as :func:`nanopos.fileio.write_text_atomic` returns it).
    """
    from nanopos.fileio import write_text_atomic

    _check_frf(frf)
    p = Path(path)
    if p.suffix.lower() != ".csv":
        raise NanoposError(f"FRF file must end in .csv, got '{p.name}'")
    cols = {"f_hz": frf.f_hz, "re": np.real(frf.response), "im": np.imag(frf.response)}
    if frf.coherence is not None:
        cols["coherence"] = frf.coherence
    if frf.variance is not None:
        cols["variance"] = frf.variance
    buf = _io.StringIO()
    buf.write(f"# nanopos plant FRF [{unit}]" + (f", {frf.method}" if frf.method else "") + "\n")
    if fs_hz is not None:
        buf.write(f"# fs = {float(fs_hz):.17g}\n")
    if averages is not None:
        buf.write(f"# averages = {int(averages)}\n")
    buf.write(",".join(cols) + "\n")
    np.savetxt(buf, np.column_stack([np.asarray(v, float) for v in cols.values()]), delimiter=",", fmt="%.12g")
    return write_text_atomic(p, buf.getvalue(), overwrite=overwrite)


def _response_columns(cols: dict, p: Path) -> np.ndarray:
    if "re" in cols and "im" in cols:
        return cols["re"] + 1j * cols["im"]
    if "mag" in cols and "phase_deg" in cols:
        return cols["mag"] * np.exp(1j * np.radians(cols["phase_deg"]))
    raise NanoposError(f"{p}: an FRF CSV needs columns f_hz and re, im (or mag, phase_deg); "
                       f"got {', '.join(cols) or 'none'}")


def read_frf_csv(path: str | Path, fs_hz: float | None = None) -> FrfData:
    """Read a plant FRF CSV (see the module docstring and :func:`write_frf_csv`).

    Parameters
    ----------
    path : str or Path
        The file.
    fs_hz : float, optional
        Sample rate [Hz]; overrides the file's ``# fs`` line.

    Returns
    -------
    FrfData
        The plant FRF (frequencies [Hz], response in the file's unit, e.g. m/V), with the
        file's sample rate and averages.
    """
    from nanopos.identify.io import _read_csv
    from nanopos.validate import MAX_FILE_BYTES, regular_file

    p = regular_file(path, "FRF CSV file", MAX_FILE_BYTES["csv"])
    cols, meta = _read_csv(p)
    if "f_hz" not in cols:
        raise NanoposError(f"{p}: an FRF CSV needs a column f_hz (frequency [Hz]); got {', '.join(cols)}")
    unknown = set(cols) - set(FRF_COLUMNS) - {"mag", "phase_deg"}
    if unknown:
        raise NanoposError(f"{p}: unknown FRF column(s) {', '.join(sorted(unknown))}; allowed: "
                           f"{', '.join(FRF_COLUMNS)}, mag, phase_deg")
    frf = FRF(cols["f_hz"], _response_columns(cols, p), cols.get("coherence"), cols.get("variance"), f"file {p.name}")
    _check_frf(frf, str(p))
    fs = fs_hz if fs_hz is not None else meta.get("fs")
    if fs is not None and not (np.isfinite(fs) and fs > 2 * frf.f_hz[-1] * (1 - 1e-9)):
        raise NanoposError(f"{p}: sample rate (fs) {fs:g} Hz must be finite and at least twice the highest "
                           f"frequency {frf.f_hz[-1]:g} Hz")
    avg = meta.get("averages")
    if avg is not None and not (avg >= 1 and float(avg).is_integer()):
        raise NanoposError(f"{p}: '# averages' must be a whole number >= 1, got {avg:g}")
    return FrfData(frf, None if fs is None else float(fs), None if avg is None else int(avg), source=str(p))


# --------------------------------------------------------------------------- the loop
def tustin_frequency_hz(f_hz, fs_hz: float) -> np.ndarray:
    """Continuous frequency [Hz] at which a Tustin-discretised filter is evaluated for ``f_hz``.

    C_d(e^{j2πf/f_s}) = C(j·2f_s·tan(πf/f_s)), so a continuous design evaluated at
    ``(f_s/π)·tan(πf/f_s)`` gives the discrete implementation's response exactly.

    Parameters
    ----------
    f_hz : float or array_like
        Frequencies of the discrete implementation [Hz], below f_s/2.
    fs_hz : float
        Loop rate f_s [Hz].

    Returns
    -------
    numpy.ndarray
        Warped continuous frequencies [Hz], same shape as ``f_hz``.
    """
    return fs_hz / np.pi * np.tan(np.pi * np.asarray(f_hz, float) / fs_hz)


def controller_response(C, f_hz, fs_hz: float | None = None, method: str = "tustin") -> np.ndarray:
    """Complex response of a controller at ``f_hz`` [Hz] as it is implemented.

    Parameters
    ----------
    C : control.LTI
        SISO controller, continuous (discretised at ``fs_hz`` by ``method``) or discrete.
    f_hz : array_like
        Frequencies [Hz] (below the Nyquist frequency when ``fs_hz`` is given).
    fs_hz : float, optional
        Loop rate [Hz]; None evaluates a continuous C at s = j2πf.
    method : str
        Discretisation of a continuous C: "tustin" (exact, by frequency warping) or any
        other ``control.sample_system`` method.

    Returns
    -------
    numpy.ndarray
        Complex C at ``f_hz`` [V/m for a position controller], same shape as ``f_hz``.
    """
    an._check_siso(C, "controller")
    f = np.asarray(f_hz, float)
    if control.isdtime(C, strict=True):
        if fs_hz is not None and abs(1.0 / C.dt - fs_hz) > 1e-9 * fs_hz:
            raise NanoposError(f"controller is sampled at {1 / C.dt:g} Hz, the loop runs at {fs_hz:g} Hz")
        return an.freqresp(C, f)
    if fs_hz is None:
        return an.freqresp(C, f)
    if np.any(f >= fs_hz / 2):
        raise NanoposError(f"frequencies reach {f.max():g} Hz, at or above the Nyquist frequency {fs_hz / 2:g} Hz")
    if method == "tustin":
        return an.freqresp(C, tustin_frequency_hz(f, fs_hz))
    return an.freqresp(control.sample_system(an.conditioned_ss(C), 1.0 / fs_hz, method), f)


@dataclass(frozen=True)
class FrfLoop:
    """A loop L = P·C·z^-d on the measured frequencies (see :func:`frf_loop`).

    Attributes
    ----------
    f_hz : numpy.ndarray
        Frequencies [Hz].
    plant, controller, delay : numpy.ndarray
        P(f) [m/V], C(f) as implemented [V/m], and the delay factor e^{-j2πf·d/f_s} [-].
    coherence, variance : numpy.ndarray or None
        Of the plant estimate.
    fs_hz : float or None
        Loop rate [Hz] (None: continuous controller).
    delay_samples : float
        Implementation delay [samples].
    averages : int or None
        Averages behind the coherence.
    """

    f_hz: np.ndarray
    plant: np.ndarray
    controller: np.ndarray
    delay: np.ndarray
    coherence: np.ndarray | None = None
    variance: np.ndarray | None = None
    fs_hz: float | None = None
    delay_samples: float = 0.0
    averages: int | None = None

    @property
    def L(self) -> np.ndarray:
        """Open loop P·C·z^-d [-]."""
        return self.plant * self.controller * self.delay

    @property
    def S(self) -> np.ndarray:
        """Sensitivity 1/(1+L)."""
        return 1.0 / (1.0 + self.L)

    @property
    def T(self) -> np.ndarray:
        """Complementary sensitivity L/(1+L)."""
        return self.L / (1.0 + self.L)

    def frd(self) -> control.FrequencyResponseData:
        """L as python-control frequency response data (omega in rad/s, spline-interpolated).

        Returns
        -------
        control.FrequencyResponseData
            L [-] at 2π·f_hz [rad/s], ``smooth=True``.
        """
        return control.FrequencyResponseData(self.L, 2 * np.pi * self.f_hz, smooth=True)


def frf_loop(plant, C, fs_hz: float | None = None, delay_samples: float = 0.0, method: str = "tustin",
             averages: int | None = None) -> FrfLoop:
    """Close a controller model around a measured plant FRF.

    Parameters
    ----------
    plant : FrfData or nanopos.identify.frf.FRF
        Measured plant response [m/V] (sampled: DAC command to sensor sample).
    C : control.LTI
        Controller [V/m]: continuous (discretised at the loop rate by ``method``) or discrete.
    fs_hz : float, optional
        Loop rate [Hz]; default the FRF's own sample rate; None for both: continuous C.
    delay_samples : float
        Implementation delay [samples] (needs a loop rate).
    method : str
        Discretisation of a continuous C (default "tustin", as the twin runs it).
    averages : int, optional
        Averages behind the coherence (default the FRF file's).

    Returns
    -------
    FrfLoop
        The loop L = P·C·z^-d (dimensionless) on the FRF's frequencies.
    """
    data = plant if isinstance(plant, FrfData) else FrfData(plant)
    frf = data.frf
    _check_frf(frf)
    fs = data.fs_hz if fs_hz is None else float(fs_hz)
    if fs is not None and not (np.isfinite(fs) and fs > 0):
        raise NanoposError(f"loop rate must be a positive number of Hz, got {fs!r}")
    if not (np.isfinite(delay_samples) and delay_samples >= 0):
        raise NanoposError(f"delay must be >= 0 samples, got {delay_samples!r}")
    if delay_samples and fs is None:
        raise NanoposError("a delay in samples needs the loop rate (fs)")
    f = np.asarray(frf.f_hz, float)
    Cf = controller_response(C, f, fs, method)
    d = np.exp(-2j * np.pi * f * delay_samples / fs) if delay_samples else np.ones_like(f, dtype=complex)
    return FrfLoop(f, np.asarray(frf.response, complex), Cf, d, frf.coherence, frf.variance, fs,
                   float(delay_samples), data.averages if averages is None else averages)


# --------------------------------------------------------------------------- margins and checks
def frf_margins(loop: FrfLoop) -> an.LoopMargins:
    """Margins of the loop on its data (:func:`nanopos.control.analysis.loop_margins` of its FRD).

    Only crossings inside the measured band are found; ``closed_loop_stable`` is None
    (see :func:`nyquist_crossings` for a stability check from the data).

    Parameters
    ----------
    loop : FrfLoop
        The loop on its measured frequencies.

    Returns
    -------
    LoopMargins
        Gain [dB] and phase [deg] margins and their crossover frequencies [Hz].
    """
    return an.loop_margins(loop.frd())


def frf_disk_margin(loop: FrfLoop, skew: float = 0.0) -> dict[str, float]:
    """Disk margin of the loop over its measured frequencies.

    python-control's ``disk_margins`` (SISO) formulas on the data: α = 1/max |S + (σ - 1)/2|,
    the disk's real-axis gains γ_min, γ_max, DGM = 20·log10 min(1/γ_min, γ_max) and
    DPM = acos((1 + γ_min·γ_max)/(γ_min + γ_max)), worst case over frequency.  The keys are
    those of :func:`nanopos.control.analysis.disk_margin`.

    Parameters
    ----------
    loop : FrfLoop
        The loop on its measured frequencies.
    skew : float
        Disk skew σ, in [-1, 1].

    Returns
    -------
    dict
        ``alpha`` [-], ``gain_margin_db`` [dB], ``phase_margin_deg`` [deg] and
        ``gain_range_db`` (decrease, increase) [dB].

    Raises
    ------
    NanoposError
        If ``skew`` is not in [-1, 1].
    """
    if not (np.isfinite(skew) and -1 <= skew <= 1):
        raise NanoposError(f"disk skew must be in [-1, 1], got {skew!r}")
    dm = 1.0 / np.abs(loop.S + 0.5 * (skew - 1))
    with np.errstate(divide="ignore", invalid="ignore"):
        g_min = (1 - 0.5 * dm * (1 - skew)) / (1 + 0.5 * dm * (1 + skew))
        g_max = (1 + 0.5 * dm * (1 - skew)) / (1 - 0.5 * dm * (1 + skew))
        dgm = 20 * np.log10(np.minimum(1 / g_min, g_max))
        dgm = np.where(np.isnan(dgm), np.inf, dgm)
        c = (1 + g_min * g_max) / (g_min + g_max)
        dpm = np.where(np.abs(c) >= 1, np.inf, np.degrees(np.arccos(np.clip(c, -1, 1))))
        dpm = np.where(np.isinf(g_max), 90.0, dpm)
    a = float(dm.min())
    with np.errstate(divide="ignore", invalid="ignore"):
        lo_g = (1 - 0.5 * a * (1 - skew)) / (1 + 0.5 * a * (1 + skew))
        hi_g = (1 + 0.5 * a * (1 - skew)) / (1 - 0.5 * a * (1 + skew))
        rng = (float(20 * np.log10(lo_g)) if lo_g > 0 else float("-inf"),
               float(20 * np.log10(hi_g)) if hi_g > 0 else float("inf"))
    return {"alpha": a, "gain_margin_db": float(dgm.min()), "phase_margin_deg": float(dpm.min()), "gain_range_db": rng}


def nyquist_crossings(loop: FrfLoop) -> tuple[int, np.ndarray]:
    """Signed crossings of the real axis left of -1 by L over the measured band.

    A crossing with Im L going from negative to positive as f increases counts +1 (it
    encircles -1 clockwise, with its mirror image), the other way -1.  For a loop without
    open-loop poles in the right half plane (outside the unit circle) and at most one
    integrator, the closed loop has 2·net unstable poles, provided the data reach from
    where |L| >> 1 to beyond the last gain crossover.

    Parameters
    ----------
    loop : FrfLoop
        The loop on its measured frequencies.

    Returns
    -------
    (int, numpy.ndarray)
        Net count, and the frequencies [Hz] of the crossings.
    """
    L = loop.L
    im = np.imag(L)
    idx = np.where(np.sign(im[:-1]) * np.sign(im[1:]) < 0)[0]
    net, where = 0, []
    for i in idx:
        t = im[i] / (im[i] - im[i + 1])
        re = np.real(L[i]) + t * (np.real(L[i + 1]) - np.real(L[i]))
        if re < -1:
            net += 1 if im[i] < 0 else -1
            where.append(float(np.exp(np.log(loop.f_hz[i]) + t * np.log(loop.f_hz[i + 1] / loop.f_hz[i]))))
    return net, np.array(where)


@dataclass(frozen=True)
class WindingResolution:
    """Whether adjacent lines resolve the Nyquist curve around -1 (see :func:`winding_resolution`).

    Attributes
    ----------
    reliable : bool
        True if no step is steeper than the limit and no |L| >= 1 peak is narrower than 2 lines.
    max_step_deg : float
        Largest min(|Δ arg L|, |Δ arg(1 + L)|) between adjacent lines [deg] (180 where L or
        1 + L is 0 at a line).
    max_step_hz : tuple of float
        The two lines [Hz] of that step.
    steep_steps : int
        Number of steps above the limit.
    narrow_peaks_hz : tuple of float
        Lines [Hz] of the peaks of |L| >= 1 narrower than two line spacings at half power.
    reason : str
        One sentence on why the count is unreliable and what to do; empty when reliable.
    """

    reliable: bool
    max_step_deg: float
    max_step_hz: tuple[float, float]
    steep_steps: int = 0
    narrow_peaks_hz: tuple[float, ...] = field(default=())
    reason: str = ""


def _line_steps_deg(L: np.ndarray) -> np.ndarray:
    """min(|Δ arg L|, |Δ arg(1 + L)|) between adjacent lines [deg]; 180 where L or 1 + L is 0 at a line."""
    with np.errstate(divide="ignore", invalid="ignore"):
        own = np.abs(np.degrees(np.angle(L[1:] / L[:-1])))
        around = np.abs(np.degrees(np.angle((1 + L[1:]) / (1 + L[:-1]))))
    return np.minimum(np.where(np.isfinite(own), own, 180.0), np.where(np.isfinite(around), around, 180.0))


#: turn of arg L across a narrow |L| peak [deg] above which the peak is a mode the lines cut
#: (a single outlier line, e.g. mains pickup, raises |L| without turning the phase)
PEAK_TURN_DEG = 45.0


def _narrow_peaks(L: np.ndarray) -> np.ndarray:
    """Indices of interior peaks of |L| >= 1 with both neighbours below HALF_POWER times the peak and
    arg L turning by more than PEAK_TURN_DEG from the line before it to the line after it."""
    m = np.abs(L)
    k = np.arange(1, m.size - 1)
    narrow = (m[k] >= 1) & (m[k - 1] < HALF_POWER * m[k]) & (m[k + 1] < HALF_POWER * m[k])
    with np.errstate(all="ignore"):
        turn = np.degrees(np.abs(np.angle(L[k + 1] / L[k - 1])))
    return k[narrow & (turn > PEAK_TURN_DEG)]


def _resolution_reason(f: np.ndarray, step: np.ndarray, steep: np.ndarray, peaks: np.ndarray,
                       max_step_deg: float) -> str:
    parts, where = [], []
    if steep.size:
        i = int(steep[np.argmax(step[steep])])
        more = f" ({steep.size} such steps)" if steep.size > 1 else ""
        parts.append(f"L and 1+L turn by {step[i]:.0f} deg or more between the adjacent lines {f[i]:.5g} and "
                     f"{f[i + 1]:.5g} Hz, more than {max_step_deg:g} deg{more}")
        where.append(i)
    if peaks.size:
        hz = ", ".join(f"{f[k]:.5g}" for k in peaks[:4]) + (" ..." if peaks.size > 4 else "")
        parts.append(f"the |L| peak at {hz} Hz is narrower than 2 line spacings at half power (a lightly "
                     "damped mode with half-power width 2*zeta*f below 2 lines)")
        where.append(int(peaks[0]))
    i = min(where[0], f.size - 2)
    df = float(f[i + 1] - f[i])
    uniform = bool(np.allclose(np.diff(f), df, rtol=1e-6, atol=0.0))
    period = f", a {1 / df:.4g} s excitation period" if uniform else ""
    return ("Nyquist count unreliable: " + "; ".join(parts) + f"; the lines ({df:.4g} Hz apart there{period}) "
            "do not resolve the curve around -1: use a longer excitation period (lines at most half a mode's "
            "half-power width apart) or analyse a fitted model")


def winding_resolution(f_hz, L, max_step_deg: float = MAX_LINE_STEP_DEG) -> WindingResolution:
    """Do the lines resolve the winding of L around -1 that :func:`nyquist_crossings` counts?

    The count is the sum over adjacent lines of the step of arg(1 + L), each taken in
    (-180°, 180°]; the true step may differ by a multiple of 360° (an encirclement more or
    less) if the curve is not resolved between the lines, and the data cannot tell.  A step
    is suspect where the curve itself turns fast (|Δ arg L| large: between the lines it is
    not the chord) and that turn counts around -1 (|Δ arg(1 + L)| large; where |L| << 1 it
    does not).  The count is trusted only if min(|Δ arg L|, |Δ arg(1 + L)|) is at most
    ``max_step_deg`` for every pair of adjacent lines (90°: for one lightly damped mode where
    |L| >> 1 the step is 2·atan(Δf/(2ζf)) at most, so 90° is a line spacing Δf equal to the
    half-power width 2ζf; a resolved curve passing close to -1 turns 1 + L fast but not L)
    and no peak of |L| >= 1 has both neighbours below 1/√2 of it while arg L turns by more
    than :data:`PEAK_TURN_DEG` across it (its half-power width, whatever the line placement, is
    below two spacings; a lone outlier line turns no phase).

    Parameters
    ----------
    f_hz : array_like
        Increasing frequencies [Hz] of the lines.
    L : array_like
        Loop response at ``f_hz`` (dimensionless).
    max_step_deg : float
        Largest trusted step [deg], in (0, 180).

    Returns
    -------
    WindingResolution
        Verdict, the largest step and where, the narrow peaks and the reason.

    Raises
    ------
    NanoposError
        If ``max_step_deg`` is not in (0, 180), or fewer than two lines are given.
    """
    if not (np.isfinite(max_step_deg) and 0 < max_step_deg < 180):
        raise NanoposError(f"largest trusted line step must be in (0, 180) deg, got {max_step_deg!r}")
    f, L = np.asarray(f_hz, float), np.asarray(L, complex)
    if f.ndim != 1 or f.shape != L.shape or f.size < 2:
        raise NanoposError(f"winding_resolution needs two or more lines, f_hz and L of one length, got "
                           f"{f.shape} and {L.shape}")
    step = _line_steps_deg(L)
    i = int(np.argmax(step))
    steep, peaks = np.where(step > max_step_deg)[0], _narrow_peaks(L)
    ok = not (steep.size or peaks.size)
    reason = "" if ok else _resolution_reason(f, step, steep, peaks, max_step_deg)
    return WindingResolution(ok, float(step[i]), (float(f[i]), float(f[i + 1])), int(steep.size),
                             tuple(float(f[k]) for k in peaks), reason)


def nyquist_verdict(loop: FrfLoop) -> tuple[bool | None, str]:
    """Closed-loop stability from the data (:func:`nyquist_crossings`) and, if undecided, why.

    Undecided when |L| is still above 1 at the highest measured frequency or below 1 at
    the lowest (a crossover may lie outside the data), or when the lines do not resolve
    the curve around -1 (:func:`winding_resolution`).

    Parameters
    ----------
    loop : FrfLoop
        The loop on its measured frequencies.

    Returns
    -------
    (bool or None, str)
        True if the net crossing count is 0, False if not, None if undecided; and the
        reason it is undecided (empty when decided).
    """
    L, f = loop.L, loop.f_hz
    mag = np.abs(L)
    if mag[-1] >= 1:
        return None, (f"undecided: |L| is still above 1 at the highest measured frequency {f[-1]:.5g} Hz "
                      "(a gain crossover may lie above the data)")
    if mag[0] <= 1:
        return None, f"undecided: |L| is at or below 1 at the lowest measured frequency {f[0]:.5g} Hz"
    res = winding_resolution(f, L)
    if not res.reliable:
        return None, res.reason
    return nyquist_crossings(loop)[0] == 0, ""


def nyquist_stable(loop: FrfLoop) -> bool | None:
    """Closed-loop stability judged from the data (None if undecided; see :func:`nyquist_verdict`).

    Parameters
    ----------
    loop : FrfLoop
        The loop on its measured frequencies.

    Returns
    -------
    bool or None
        True if the net crossing count is 0, False if not, None if undecided (a crossover
        may lie outside the data, or the lines do not resolve the curve around -1).
    """
    return nyquist_verdict(loop)[0]


def frf_waterbed(loop: FrfLoop, f1_hz: float, fc_hz: float, k: float) -> an.WaterbedCheck:
    """Waterbed bound of Eq. (3.6)-(3.8) on the data (:func:`~nanopos.control.analysis.waterbed_check`).

    Parameters
    ----------
    loop : FrfLoop
        The loop on its measured frequencies.
    f1_hz : float
        Upper end f1 of the low-frequency band [Hz].
    fc_hz : float
        Start fc of the high-frequency band [Hz].
    k : float
        Roll-off exponent k > 0 of Eq. (3.7).

    Returns
    -------
    WaterbedCheck
        The bound [dB] and the actual peak of |S| [dB] with α, ε, k.

    Raises
    ------
    NanoposError
        If f1 < fc do not both lie inside the data band, or a premise of Eq. (3.8) fails.
    """
    f = loop.f_hz
    if not (f[0] <= f1_hz < fc_hz < f[-1]):
        raise NanoposError(f"waterbed check needs {f[0]:g} Hz <= f1 < fc < {f[-1]:g} Hz (the data band), "
                           f"got f1 = {f1_hz:g} Hz, fc = {fc_hz:g} Hz")
    return an.waterbed_check(loop.frd(), f1_hz, fc_hz, k, f_hz=f)


def _first_crossing(f: np.ndarray, v: np.ndarray, level: float, up: bool) -> float:
    """First frequency where ``v`` crosses ``level`` (from below if ``up``), log-f interpolated; nan if none."""
    d = v - level
    idx = np.where((d[:-1] < 0) & (d[1:] >= 0))[0] if up else np.where((d[:-1] > 0) & (d[1:] <= 0))[0]
    if not idx.size:
        return float("nan")
    i = int(idx[0])
    t = d[i] / (d[i] - d[i + 1])
    return float(np.exp(np.log(f[i]) + t * np.log(f[i + 1] / f[i])))


def frf_bandwidths(loop: FrfLoop, drop_db: float = -3.0) -> dict[str, float]:
    """Closed-loop and sensitivity bandwidths [Hz] on the data (nan where not in the band).

    ``closed_loop_bandwidth_hz``: first frequency where |T| falls ``drop_db`` below its
    value at the lowest measured frequency; ``sensitivity_bandwidth_hz``: first frequency
    where |S| crosses ``drop_db`` from below (§3.3).

    Parameters
    ----------
    loop : FrfLoop
        The loop on its measured frequencies.
    drop_db : float
        Level [dB] (negative).

    Returns
    -------
    dict
        ``closed_loop_bandwidth_hz`` and ``sensitivity_bandwidth_hz`` [Hz].
    """
    f = loop.f_hz
    T, S = 20 * np.log10(np.abs(loop.T)), 20 * np.log10(np.abs(loop.S))
    return {"closed_loop_bandwidth_hz": _first_crossing(f, T, T[0] + drop_db, up=False),
            "sensitivity_bandwidth_hz": _first_crossing(f, S, drop_db, up=True)}


# --------------------------------------------------------------------------- confidence
def relative_uncertainty(loop: FrfLoop) -> np.ndarray | None:
    """Relative standard deviation σ/|P| of the plant estimate per frequency, None if unknown.

    From the variance of the estimate where given, else from the coherence with n
    averages (``loop.averages``, 1 if unknown, which overstates the error):
    σ²/|P|² = (1 - γ²)/(n·γ²).

    Parameters
    ----------
    loop : FrfLoop
        The loop on its measured frequencies.

    Returns
    -------
    numpy.ndarray or None
        σ/|P| [-] per frequency, or None without variance and coherence.
    """
    if loop.variance is not None:
        return np.sqrt(np.asarray(loop.variance, float)) / np.abs(loop.plant)
    if loop.coherence is None:
        return None
    g = np.clip(np.asarray(loop.coherence, float), 1e-12, 1.0)
    return np.sqrt((1.0 - g) / ((loop.averages or 1) * g))


@dataclass(frozen=True)
class FrfConfidence:
    """What the plant's measurement error means for the loop, at probability ``level``.

    Attributes
    ----------
    level : float
        Probability that the true L lies in each disk.
    radius : numpy.ndarray
        Disk radius around each L(f) [-] (``k·σ/|P|·|L|`` with k = sqrt(-ln(1 - level))).
    phase_margin_deg, gain_margin_db : tuple of float
        (low, high) intervals of the nominal margins from the relative radius at their
        crossovers (phase ±asin(r), gain ∓20·log10(1 ± r)); (nan, nan) where undefined.
    robust_distance : float
        min over f of |1 + L| - radius, linear and dimensionless (distances in the Nyquist
        plane, in units of L; not dB): the modulus margin min |1 + L| = 1/max |S| less the
        disk radius.  > 0 means no L within the disks reaches -1; < 0 means some disk
        covers -1.
    min_coherence_near_crossover : float
        Lowest coherence within ±20 % of the gain crossover (nan without coherence).
    notes : tuple of str
        Warnings about the estimate (low coherence near the crossover, unknown number of
        averages); empty when there are none.
    robust_distance_hz : float
        Frequency [Hz] where ``robust_distance`` occurs.
    """

    level: float
    radius: np.ndarray
    phase_margin_deg: tuple[float, float]
    gain_margin_db: tuple[float, float]
    robust_distance: float
    min_coherence_near_crossover: float = float("nan")
    notes: tuple[str, ...] = field(default=())
    robust_distance_hz: float = float("nan")


def _interp_log(f: np.ndarray, v: np.ndarray, x: float) -> float:
    return float(np.interp(np.log(x), np.log(f), v)) if np.isfinite(x) and f[0] <= x <= f[-1] else float("nan")


def frf_confidence(loop: FrfLoop, margins: an.LoopMargins | None = None,
                   level: float = DEFAULT_CONFIDENCE) -> FrfConfidence | None:
    """Coherence/variance-weighted confidence of the loop's margins (None without either).

    Parameters
    ----------
    loop : FrfLoop
        The FRF loop; its plant variance or coherence sets the disks.
    margins : LoopMargins, optional
        Of the loop (computed if not given).
    level : float
        Probability in (0, 1) for the disks (default ``DEFAULT_CONFIDENCE``).

    Returns
    -------
    FrfConfidence or None
        The disks, margin intervals and notes; None when the loop has neither variance nor
        coherence.

    Raises
    ------
    NanoposError
        If ``level`` is not in (0, 1).
    """
    if not 0 < level < 1:
        raise NanoposError(f"confidence level must be in (0, 1), got {level!r}")
    rel = relative_uncertainty(loop)
    if rel is None:
        return None
    m = margins or frf_margins(loop)
    r = rel * np.sqrt(-np.log(1 - level))
    radius = r * np.abs(loop.L)
    f = loop.f_hz
    rc, rp = _interp_log(f, r, m.gain_crossover_hz), _interp_log(f, r, m.phase_crossover_hz)
    pm = (m.phase_margin_deg - np.degrees(np.arcsin(min(rc, 1.0))),
          m.phase_margin_deg + np.degrees(np.arcsin(min(rc, 1.0)))) if np.isfinite(rc) else (np.nan, np.nan)
    gm = (m.gain_margin_db + 20 * np.log10(max(1 - rp, 1e-12)) if np.isfinite(rp) else np.nan,
          m.gain_margin_db + 20 * np.log10(1 + rp) if np.isfinite(rp) else np.nan)
    coh = float("nan")
    notes = []
    if loop.coherence is not None and np.isfinite(m.gain_crossover_hz):
        near = (f >= 0.8 * m.gain_crossover_hz) & (f <= 1.2 * m.gain_crossover_hz)
        if near.any():
            coh = float(np.min(loop.coherence[near]))
            if coh < 0.8:
                notes.append(f"coherence drops to {coh:.2f} near the gain crossover: the margins there are uncertain")
    if loop.variance is None and loop.averages is None:
        notes.append("number of averages unknown: the coherence is read as one average (conservative)")
    gap = np.abs(1 + loop.L) - radius
    i = int(np.argmin(gap))
    return FrfConfidence(level, radius, tuple(float(x) for x in pm), tuple(float(x) for x in gm), float(gap[i]), coh,
                         tuple(notes), float(f[i]))


# --------------------------------------------------------------------------- summary
def band_notes(loop: FrfLoop, m: an.LoopMargins) -> list[str]:
    """Warnings about what the measured band cannot show.

    Parameters
    ----------
    loop : FrfLoop
        The loop on its measured frequencies.
    m : LoopMargins
        Its margins (:func:`frf_margins`).

    Returns
    -------
    list of str
        One sentence per warning; empty if none.
    """
    notes = []
    mag = np.abs(loop.L)
    if mag[-1] >= 1:
        notes.append(f"|L| = {20 * np.log10(mag[-1]):.1f} dB at the highest measured frequency "
                     f"{loop.f_hz[-1]:g} Hz: a gain crossover may lie above the data")
    if not np.isfinite(m.gain_margin_db):
        notes.append(f"no phase crossover in {loop.f_hz[0]:g}-{loop.f_hz[-1]:g} Hz: the gain margin is "
                     "unknown outside the data")
    if loop.fs_hz is None:
        notes.append("no loop rate: the controller was evaluated in continuous time (no discretisation)")
    return notes


def analyze_frf(loop: FrfLoop, level: float = DEFAULT_CONFIDENCE) -> dict:
    """Margins, peaks, bandwidths, stability and confidence of a loop on FRF data (units in keys).

    Parameters
    ----------
    loop : FrfLoop
        The loop on its measured frequencies.
    level : float
        Probability in (0, 1) for the confidence disks (:func:`frf_confidence`).

    Returns
    -------
    dict
        JSON-ready summary (see :func:`nanopos.control.shaping.loop_summary` for the keys),
        with ``closed_loop_stable`` (None if undecided), ``stability_note`` (why undecided,
        empty if decided), ``nyquist_max_line_step_deg`` [deg] / ``nyquist_max_line_step_hz``
        [Hz] and ``nyquist_narrow_peaks_hz`` [Hz] (:func:`winding_resolution`), and the
        ``confidence`` (``robust_distance``: linear, dimensionless; ``robust_distance_hz``).

    Raises
    ------
    NanoposError
        If ``level`` is not in (0, 1).
    """
    from nanopos.control.shaping import margins_dict

    m = frf_margins(loop)
    S, T = np.abs(loop.S), np.abs(loop.T)
    out = margins_dict(m)
    out.update({"s_peak_db": float(20 * np.log10(S.max())), "s_peak_hz": float(loop.f_hz[np.argmax(S)]),
                "t_peak_db": float(20 * np.log10(T.max())), "t_peak_hz": float(loop.f_hz[np.argmax(T)])})
    out.update(frf_bandwidths(loop))
    dm = frf_disk_margin(loop)
    out.update({"disk_margin_alpha": dm["alpha"], "disk_gain_margin_db": dm["gain_margin_db"],
                "disk_phase_margin_deg": dm["phase_margin_deg"]})
    net, _ = nyquist_crossings(loop)
    stable, why = nyquist_verdict(loop)
    res = winding_resolution(loop.f_hz, loop.L)
    out.update({"closed_loop_stable": stable, "stability_from": "Nyquist crossings of the data "
                "(open-loop stable plant assumed)", "stability_note": why, "nyquist_net_crossings": net,
                "nyquist_max_line_step_deg": res.max_step_deg, "nyquist_max_line_step_hz": list(res.max_step_hz),
                "nyquist_narrow_peaks_hz": list(res.narrow_peaks_hz),
                "f_band_hz": [float(loop.f_hz[0]), float(loop.f_hz[-1])], "loop_rate_hz": loop.fs_hz,
                "delay_samples": loop.delay_samples})
    conf = frf_confidence(loop, m, level)
    notes = band_notes(loop, m)
    if conf is not None:
        out["confidence"] = {"level": conf.level, "phase_margin_deg": list(conf.phase_margin_deg),
                             "gain_margin_db": list(conf.gain_margin_db), "robust_distance": conf.robust_distance,
                             "robust_distance_hz": conf.robust_distance_hz,
                             "min_coherence_near_crossover": conf.min_coherence_near_crossover}
        notes += list(conf.notes)
    out["notes"] = notes
    return out
