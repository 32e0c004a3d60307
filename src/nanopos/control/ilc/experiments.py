"""The thesis' ILC experiments (§3.5, §5.3-5.4): laws, references and the experiment runner.

Everything here works on any rig (an object with ``run_iteration`` and ``fs``, see
:mod:`nanopos.control.ilc.runner`) and returns plain arrays in SI units.  The rigs are
built elsewhere: :func:`linear_rig` here (:class:`~nanopos.control.ilc.rig.LinearLoopRig`,
the sampled P, C, F loop with encoder jitter), the digital twin by
``make_rig`` of the sim layer's ``ilc_experiments`` module (``backend`` twin | linear),
which also holds the twin-specific ``twin_kt_ratio``.  ``loop_gain_factor``
scales the feedback controller (1 = the printed Eqs. (3.2)/(5.3)); it exists to test the
hypothesis, recorded in docs/thesis-notes.md (Iterative learning control section), that the printed single-axis loop gain is higher
than the one the thesis' margins describe.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass

import numpy as np

from nanopos import params
from nanopos.control.ilc import filters as F
from nanopos.control.ilc import rig as R
from nanopos.control.ilc import update as U
from nanopos.control.ilc import waveforms as W
from nanopos.control.ilc.runner import IlcRun
from nanopos.errors import NanoposError, require

FS = 10_000.0


def design_parameters(ps: "params.ParameterSet | None" = None) -> dict:
    """The ILC settings of an ILC parameter set (SI; Hz for cutoffs).

    Parameters
    ----------
    ps : ParameterSet, optional
        ILC parameter set (default: the bundled thesis set ``ilc``).

    Returns
    -------
    dict
        ``single_axis``, ``text_q`` and ``xy`` settings.
    """
    p = params.resolve(ps, "ilc")
    return {
        "single_axis": {"gain": p.value("sa_learning_gain"), "lead_samples": int(p.value("sa_phase_lead")),
                        "q_order": int(p.value("sa_q_order_appendix_a")),
                        "q_cutoff_hz": p.value("sa_q_cutoff_appendix_a")},
        "text_q": {"q_order": int(p.value("sa_q_order_text")), "q_cutoff_hz": p.value("sa_q_cutoff_text")},
        "xy": {"gain": p.value("xy_learning_gain"), "q_order": int(p.value("xy_q_order")),
               "q_cutoff_hz": p.value("xy_q_cutoff")},
    }


def reconciling_loop_gain_factor(quantity: str = "crossover", target: float = 240.0,
                                 ps: "params.ParameterSet | None" = None) -> float:
    """Loop-gain factor k for which k·P(s)C(s) (Eqs. 3.1-3.2) has the thesis' crossover [Hz] or PM [deg].

    Parameters
    ----------
    quantity : str
        "crossover" (240 Hz, §3.3; the hypothesis the loop-analysis producer uses) or
        "phase_margin" (43°).
    target : float
        The crossover [Hz] or phase margin [deg] to reach.
    ps : ParameterSet, optional
        Single-axis parameter set holding ``P`` and ``C`` (default: the bundled thesis set
        ``single_axis``).

    Returns
    -------
    float
        k.  Used only for clearly labelled reconciled values; cached on the loop's coefficients.
    """
    require(quantity in ("crossover", "phase_margin"), "quantity must be crossover or phase_margin")
    ps = params.resolve(ps, "single_axis")
    return _reconciling_loop_gain_factor(quantity, float(target), ps.tf("P"), ps.tf("C"))


@functools.lru_cache(maxsize=32)
def _reconciling_loop_gain_factor(quantity: str, target: float, plant, controller) -> float:
    # keyed on the (frozen, hashable) transfer-function specs, i.e. on the parameter values
    from nanopos.control.analysis import loop_margins, reconciling_gain

    L = plant.as_tf(True) * controller.as_tf(True)
    pick = (lambda m: m.gain_crossover_hz) if quantity == "crossover" else (lambda m: m.phase_margin_deg)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        k = reconciling_gain(lambda k: pick(loop_margins(k * L)), target, 0.3, 1.2, 91)
    if k is None:
        raise NanoposError(f"no loop-gain factor in 0.3..1.2 gives {quantity} = {target}")
    return float(k)


def linear_rig(system: str = "single-axis", seed: int = 0, loop_gain_factor: float = 1.0,
               on_limit: str = "ignore"):
    """The linear rig for :class:`IlcRun`: ``system`` single_axis (P, C, F) | xy (two G_yy, C_yy axes), 4 nm noise.

    ``on_limit="raise"`` stops a run whose stage would leave the system's stroke (as the twin does).

    Parameters
    ----------
    system : str, optional
        ``"single-axis"`` (default) or ``"xy"`` (``"single_axis"`` is accepted too).
    seed : int, optional
        Seed of the encoder noise (axis k of ``xy`` uses ``seed + k``; default 0).
    loop_gain_factor : float, optional
        Factor on the feedback controller (default 1.0, the printed loop).
    on_limit : str, optional
        ``"raise"``: limit the stage to the system's stroke [m]; anything else (default
        ``"ignore"``): no stroke limit.

    Returns
    -------
    LinearLoopRig or MultiAxisRig
        The rig (4 nm RMS noise; for ``xy`` two independent axes).

    Raises
    ------
    NanoposError
        If ``system`` is neither.
    """
    from nanopos.system import load_system

    system = str(system).replace("-", "_")
    require(system in ("single_axis", "xy"), f"system must be single-axis or xy, got '{system}'")
    stroke = load_system(system).limits["stroke"] if on_limit == "raise" else None
    if system == "single_axis":
        return R.LinearLoopRig.single_axis(noise_rms=4e-9, seed=seed, loop_gain_factor=loop_gain_factor,
                                           stroke=stroke)
    return R.MultiAxisRig([R.LinearLoopRig.xy_axis(noise_rms=4e-9, seed=seed + k, loop_gain_factor=loop_gain_factor,
                                                   stroke=stroke) for k in range(2)])


def single_axis_law(kind: str = "classical", gain: float = 0.5, lead_samples: int = 6, q_order: int = 7,
                    q_cutoff_hz: float = 400.0, fs: float = FS):
    """The §3.4 phase-lead ILC: ``kind`` classical (Eq. 3.9) | three-buffer (Eq. 3.13).

    Parameters
    ----------
    kind : str, optional
        ``"classical"`` (default) or ``"three-buffer"``.
    gain : float, optional
        Learning gain of L [-] (default 0.5).
    lead_samples : int, optional
        Phase lead of L in samples (default 6).
    q_order : int, optional
        Order of the Butterworth Q filter (default 7).
    q_cutoff_hz : float, optional
        Cutoff of Q [Hz] (default 400).
    fs : float, optional
        Sample rate [Hz] (default 10 kHz).

    Returns
    -------
    ClassicalIlc or ThreeBufferIlc
        The law.

    Raises
    ------
    NanoposError
        If ``kind`` is neither.
    """
    L = F.phase_lead(gain, lead_samples, fs)
    Q = F.butterworth_q(q_order, q_cutoff_hz, fs)
    if kind == "classical":
        return U.ClassicalIlc(L, Q)
    if kind == "three-buffer":
        return U.ThreeBufferIlc(L, Q)
    raise NanoposError(f"law must be classical or three-buffer, got '{kind}'")


def xy_law(gain: float = 0.5, q_order: int = 7, q_cutoff_hz: float = 200.0, fs: float = FS,
           contour_gain: float | None = None, reference=None):
    """Per-axis ZPETC ILC of §5.3 (Eq. 5.6 structure from T_yy), or CCILC if ``contour_gain``.

    Parameters
    ----------
    gain : float, optional
        Learning gain of the ZPETC L [-] (default 0.5).
    q_order : int, optional
        Order of the Butterworth Q filter (default 7).
    q_cutoff_hz : float, optional
        Cutoff of Q [Hz] (default 200).
    fs : float, optional
        Sample rate [Hz] (default 10 kHz).
    contour_gain : float, optional
        Contour (cross-coupling) gain of the CCILC; None (default): per-axis ILC.
    reference : array_like, shape (N, 2), optional
        The XY reference [m], for the CCILC's contour error.

    Returns
    -------
    PerAxisIlc or CrossCoupledIlc
        The law (the same L and Q on both axes).
    """
    T, _ = R.xy_axis_loop(fs)
    L = F.zpetc(T, gain)
    Q = F.butterworth_q(q_order, q_cutoff_hz, fs)
    laws = [U.ClassicalIlc(L, Q), U.ClassicalIlc(L, Q)]
    if contour_gain is None:
        return U.PerAxisIlc(laws)
    return U.CrossCoupledIlc(laws, reference, contour_gain)


@dataclass
class Experiment:
    """Result of an ILC experiment (SI units).

    Attributes
    ----------
    reference : ndarray, shape (N,) or (N, k)
        Reference y_d [m].
    rms_error : ndarray, shape (J,)
        RMS error per iteration [m].
    first_error : ndarray, shape of ``reference``
        Error of iteration 0 (u = 0 unless ``u0`` was given) [m].
    last_error : ndarray, shape of ``reference``
        Error of the last iteration [m].
    last_output : ndarray, shape of ``reference``
        Measured output of the last iteration [m].
    first_output : ndarray, shape of ``reference``
        Measured output of iteration 0 [m].
    fs : float
        Sample rate of the rig [Hz].
    stop_reason : str
        :attr:`IlcResult.stop_reason <nanopos.control.ilc.runner.IlcResult.stop_reason>` of the run.
    """

    reference: np.ndarray
    rms_error: np.ndarray          # per iteration [m]
    first_error: np.ndarray        # iteration 0 (u = 0) [m]
    last_error: np.ndarray         # last iteration [m]
    last_output: np.ndarray        # last iteration, measured [m]
    first_output: np.ndarray       # iteration 0, measured [m]
    fs: float
    stop_reason: str

    @property
    def command_rms(self) -> float:
        return float(np.sqrt(np.mean(self.reference ** 2)))


def run_experiment(rig, law, reference, iterations: int, warmup_iterations: int = 1, u0=None) -> Experiment:
    """Run ``iterations`` ILC iterations (no stopping rule: a diverging run is reported as it is).

    Trials run back to back, one period after another, as the thesis ran them; the slow-settling
    warning of :class:`IlcRun` about that choice is not repeated for each reproduced experiment.

    Parameters
    ----------
    rig : object
        The rig (``run_iteration`` and ``fs`` [Hz]).
    law : object
        The update law.
    reference : array_like, shape (N,) or (N, k)
        Reference y_d of one period [m].
    iterations : int
        Number of recorded iterations (>= 1).
    warmup_iterations : int, optional
        Unrecorded iterations with u = 0 first (default 1).
    u0 : array_like, shape of ``reference``, optional
        Initial ILC input [m] (default zeros).

    Returns
    -------
    Experiment
        The errors and outputs of the first and last iterations and the RMS error per iteration.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = IlcRun(rig, law, reference, iterations, warmup_iterations=warmup_iterations, diverge_after=None,
                     keep_history=True, u0=u0)
        res = run.run()
    ref = np.asarray(reference, float)
    return Experiment(ref, res.rms_error, res.errors[0], res.errors[-1], res.last_output,
                      ref - res.errors[0], rig.fs, res.stop_reason)


def sine_reference(amplitude: float = 4e-3, frequency_hz: float = 2.0, fs: float = FS) -> np.ndarray:
    """One period of the §3.5.1 command (4 mm, 2 Hz).

    Parameters
    ----------
    amplitude : float, optional
        Amplitude [m] (default 4e-3).
    frequency_hz : float, optional
        Frequency [Hz] (default 2); fs / frequency_hz must be whole.
    fs : float, optional
        Sample rate [Hz] (default 10 kHz).

    Returns
    -------
    numpy.ndarray, shape (N,)
        A·sin(2πft) [m], N = fs / frequency_hz.
    """
    return W.sine(amplitude, frequency_hz, W.samples_per_period(frequency_hz, fs), fs)


def xy_sine_reference(amplitude: float = 1e-3, frequency_hz: float = 1.0, fs: float = FS) -> np.ndarray:
    """(N, 2) reference of §5.3: Y sine (1 mm, 1 Hz), X at rest.

    Parameters
    ----------
    amplitude : float, optional
        Amplitude of the Y sine [m] (default 1e-3).
    frequency_hz : float, optional
        Frequency [Hz] (default 1); fs / frequency_hz must be whole.
    fs : float, optional
        Sample rate [Hz] (default 10 kHz).

    Returns
    -------
    numpy.ndarray, shape (N, 2)
        Columns X (zeros) and Y [m], N = fs / frequency_hz.
    """
    y = W.sine(amplitude, frequency_hz, W.samples_per_period(frequency_hz, fs), fs)
    return np.column_stack([np.zeros_like(y), y])


def circle_rms_radial_error(rig, diameter: float, frequency_hz: float, law=None, iterations: int = 0,
                            warmup_s: float = 2.0) -> tuple[float, np.ndarray, np.ndarray, np.ndarray | None]:
    """RMS radial (contour) error [m] of a circle (§5.4): feedback only, or after ILC iterations.

    Returns (rms, reference (N,2), measured (N,2) of the last period, rms per iteration or None).

    The circle is sampled at the rig's rate ``rig.fs`` [Hz] (10 kHz for a rig that does not say).

    Parameters
    ----------
    rig : object
        An XY rig (``run_iteration`` on (N, 2) arrays [m]).
    diameter : float
        Circle diameter [m].
    frequency_hz : float
        Laps per second [Hz]; rig.fs / frequency_hz must be whole.
    law : object, optional
        The ILC law; None (default) or ``iterations == 0``: feedback only.
    iterations : int, optional
        ILC iterations (default 0).
    warmup_s : float, optional
        Feedback only: the warm-up, the last ``warmup_s`` [s] of the period (at most one period)
        run before the measured one (default 2.0).

    Returns
    -------
    rms : float
        RMS radial error of the last period [m].
    reference : numpy.ndarray, shape (N, 2)
        The circle [m].
    measured : numpy.ndarray, shape (N, 2)
        Measured positions of the last period [m].
    rms_per_iteration : numpy.ndarray, shape (J,), or None
        RMS error per ILC iteration [m]; None for feedback only.
    """
    fs = float(getattr(rig, "fs", FS))
    ref = W.circle(diameter, frequency_hz, fs)
    if law is None or iterations == 0:
        zero = np.zeros_like(ref)
        # warm-up: the end of the period (at most ``warmup_s``) so that the state runs into the period start
        m = min(ref.shape[0], int(round(warmup_s * fs)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rig.run_iteration(ref[-m:], zero[-m:])
            y = rig.run_iteration(ref, zero)
        rad = U.radial_error(np.zeros(2), y, diameter / 2)
        return float(np.sqrt(np.mean(rad ** 2))), ref, y, None
    ex = run_experiment(rig, law, ref, iterations, 1)
    rad = U.radial_error(np.zeros(2), ex.last_output, diameter / 2)
    return float(np.sqrt(np.mean(rad ** 2))), ref, ex.last_output, ex.rms_error


# ---------------------------------------------------------------------------- baseline
def kt_feedforward(reference, kt_ratio, P, C, fs: float = FS) -> np.ndarray:
    """Model-based nonlinear feedforward inverting K_t(x) (§3.6 baseline), as a serial input [m].

    With the force-stroke non-uniformity ρ(x) = K_t(x)/K_t0, the plant sees the command u
    scaled by ρ: an input disturbance d = (ρ(y_d) - 1)·u_nom with u_nom = P⁻¹·y_d [V] the
    nominal command.  Adding Δr = -C⁻¹·d to the loop reference cancels it to first order
    (T·Δr = -P·S·d).  Periodic: evaluated by FFT at the harmonics of one period.
    ``kt_ratio``: callable x [m] -> ρ [-]; ``P`` [m/V], ``C`` [V/m]: continuous LTI, SI.

    Parameters
    ----------
    reference : array_like, shape (N,)
        One period of the reference y_d [m].
    kt_ratio : callable
        x [m] -> ρ(x) = K_t(x)/K_t0 [-], applied to the reference samples.
    P : callable
        Continuous plant P(s), command [V] -> position [m] (m/V), evaluated at s = 2πjf.
    C : callable
        Continuous feedback controller C(s), error [m] -> command [V] (V/m).
    fs : float, optional
        Sample rate [Hz] (default 10 kHz).

    Returns
    -------
    numpy.ndarray, shape (N,)
        Serial input Δr [m] (added to the loop reference; zero mean).
    """
    r = np.asarray(reference, float)
    n = r.size
    f = np.fft.rfftfreq(n, 1.0 / fs)
    s = 2j * np.pi * f
    Pj = np.asarray(P(s), complex)
    Cj = np.asarray(C(s[1:]), complex)
    Rf = np.fft.rfft(r)
    Uf = np.zeros_like(Rf)
    Uf[1:] = Rf[1:] / Pj[1:]
    Uf[0] = Rf[0] / Pj[0] if np.isfinite(Pj[0]) and Pj[0] != 0 else 0.0
    u_nom = np.fft.irfft(Uf, n=n)
    d = (np.asarray(kt_ratio(r), float) - 1.0) * u_nom
    Df = np.fft.rfft(d)
    Xf = np.zeros_like(Df)
    Xf[1:] = -Df[1:] / Cj
    return np.fft.irfft(Xf, n=n)
