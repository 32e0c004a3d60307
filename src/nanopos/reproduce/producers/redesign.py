"""Controllers redesigned for the thesis' targets on the twins' measured FRFs, beside Eq. (3.2) / (5.3).

Issue 12, item 6.  For each stage the plant FRF is measured on the twin as
``nanopos identify --on-twin STAGE --f-max 3900`` measures it (periodic log chirp scheduled on the
thesis model, 2 s periods, 4 averaged + 1 transient, stage within 10 um, 10 kHz, seed 0; the band
reaches 3.9 kHz so that the phase crossovers lie inside the data), and
:func:`nanopos.control.shaping.shape` tunes a controller to the thesis' stated targets on that
FRF's sampled loop (Tustin controller, no extra delay, as the twin runs it):

* single axis (§3.3): gain crossover 240 Hz, phase margin 43 deg, gain margin >= 9 dB;
* XY, Y axis (§5.2): gain crossover 70 Hz, phase margin 37 deg (no gain margin is asked: the
  thesis states none as a design target).

The designed controller and the thesis' own (Eq. 3.2, C_yy of Eq. 5.3) are then compared on the
same FRF (margins, |S| peak), on the twin (full fidelity, seed 0, no feedforward: the feedback
loops alone) - tracking (the 4 mm / 2 Hz sine of §3.5.1; a 5 mm / 1 Hz circle on XY) and hold
noise - and by the ILC convergence criterion max|Q(1 - LT)| (Eq. 3.10) with the thesis' ILC
settings (single axis: L = 0.5 z^6, 5th-order zero-phase Butterworth Q at 500 Hz; XY: 0.5 x ZPETC
of the loop's model T with Eq. (5.2) as the plant, as §5.3, and a 7th-order Q at 200 Hz), T taken
on the measured FRF's closed loop.

The thesis prints no number for a redesign, so nothing here is a catalogued claim: the numbers
go into the figure captions and ``ctx.extra["redesign"]`` (and :func:`comparison`); see
docs/thesis-notes.md ("Controllers redesigned for the thesis' targets").  Everything is computed
from the twins and the stated targets; nothing is tuned to a thesis number.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from nanopos.errors import NanoposError

CHAPTERS = ("ch3", "ch5")
ORDER = 65
SEED = 0
F_MAX_HZ = 3900.0          # top of the identification band [Hz] (--f-max 3900)


@dataclass(frozen=True)
class Stage:
    """One thesis stage: its twin, the axis its FRF and controller belong to, and its targets.

    Attributes
    ----------
    key : str
        Short key (``"single_axis"``, ``"xy"``).
    system : str
        Name of the twin's system.
    chapter : str
        Report chapter (``"ch3"``, ``"ch5"``).
    axis : int
        Axis index of the FRF and the controller.
    crossover_hz : float
        Target gain crossover in Hz.
    phase_margin_deg : float
        Target phase margin in deg.
    min_gain_margin_db : float or None
        Smallest gain margin asked for in dB (None: none).
    thesis_controller : str
        Equation of the thesis' controller (e.g. ``"Eq. (3.2)"``).
    title : str
        Title used in the figures.
    """

    key: str
    system: str
    chapter: str
    axis: int
    crossover_hz: float
    phase_margin_deg: float
    min_gain_margin_db: float | None
    thesis_controller: str
    title: str


STAGES = (
    Stage("single_axis", "single-axis", "ch3", 0, 240.0, 43.0, 9.0, "Eq. (3.2)", "Single axis"),
    Stage("xy", "xy", "ch5", 1, 70.0, 37.0, None, "Eq. (5.3)", "XY (Y axis)"),
)
FIGURES = {s.key: (f"redesign_loop_{s.key}", f"redesign_performance_{s.key}") for s in STAGES}


# --------------------------------------------------------------------------- computing
def measure_frf(stage: Stage, seed: int = SEED):
    """(FrfData [m/V], peak displacement [m]) measured on the twin as ``nanopos identify --on-twin`` does.

    The same excitation, rig, rescale rule and periodic estimator as
    :func:`nanopos.identify.experiment.chirp_identification`, without its transfer-function fit
    (the loop is shaped on the FRF itself).

    Parameters
    ----------
    stage : Stage
        The stage.
    seed : int
        Seed of the twin (default :data:`SEED`).

    Returns
    -------
    data : FrfData
        The measured FRF [m/V] with its sample rate and number of averaged periods.
    peak : float
        Peak displacement of the record in m.

    Raises
    ------
    NanoposError
        If the stage stays above the chirp's displacement bound after the rescales.
    """
    from nanopos.control import frf_loop as fl
    from nanopos.identify import excitation as exc
    from nanopos.identify import experiment as ex
    from nanopos.identify.frf import periodic_estimate
    from nanopos.sim import identification as ti

    setup = ex.twin_setup(stage.system)
    d = ex.ChirpDesign(f_max=F_MAX_HZ, u_max=setup["u_max"])
    rig, fs = ti.open_loop_rig(stage.system, seed)
    u1, u = ex.chirp_excitation(d, fs, lambda f: np.abs(setup["prior"](2j * np.pi * np.asarray(f))))
    for _ in range(3):                       # the pilot-based rescale of chirp_identification (2 reruns)
        y = np.asarray(rig(u), float)
        peak = float(np.max(np.abs(y - np.mean(y))))
        if peak <= d.bound_m:
            break
        u, _k = exc.scale_to_bound(u, y, d.bound_m, 0.9)
    else:
        raise NanoposError(f"{stage.title}: the stage stays above the {d.bound_m * 1e6:g} um chirp bound")
    frf = periodic_estimate(u, y, fs, u1.size, d.n_skip).band(d.f_min, d.f_max)
    return fl.FrfData(frf, fs, d.n_periods), peak


def _loop_numbers(a: dict) -> dict:
    keys = ("phase_margin_deg", "gain_crossover_hz", "gain_margin_db", "phase_crossover_hz", "s_peak_db",
            "t_peak_db", "closed_loop_bandwidth_hz", "disk_gain_margin_db", "disk_phase_margin_deg")
    out = {k: float(a[k]) for k in keys if k in a and a[k] is not None}
    out["gain_crossovers_hz"] = [float(x) for x in a.get("gain_crossovers_hz", [])]
    out["closed_loop_stable"] = a.get("closed_loop_stable")
    return out


def ilc_criterion(stage: Stage, loop, C) -> dict:
    """max|Q(1 - LT)| (Eq. 3.10) with the thesis' ILC settings, T = L/(1+L) on the FRF's lines.

    Parameters
    ----------
    stage : Stage
        The stage (selects the ILC settings).
    loop : FrfLoop
        The sampled loop on the measured FRF (:class:`nanopos.control.frf_loop.FrfLoop`).
    C : control.StateSpace
        The controller [V/m] (XY: used for the loop model T of the ZPETC learning filter).

    Returns
    -------
    dict
        ``max`` [-], ``f_at_max_hz``, ``exit_hz``, ``monotonic``, ``settings`` (text) and
        ``q_at_band_top`` (|Q| at the top FRF line).
    """
    from nanopos.control.ilc import analysis as A
    from nanopos.control.ilc import experiments as X
    from nanopos.control.ilc import filters as F
    from nanopos.control.ilc import rig as R
    from nanopos.plant import compose

    fs, dp, f, T = loop.fs_hz, X.design_parameters(), loop.f_hz, loop.T
    if stage.key == "single_axis":
        sa, q = dp["single_axis"], dp["text_q"]
        L, Q = F.phase_lead(sa["gain"], sa["lead_samples"], fs), F.butterworth_q(q["q_order"], q["q_cutoff_hz"], fs)
        what = f"L = {sa['gain']:g} z^{sa['lead_samples']}, Q {q['q_order']}th-order {q['q_cutoff_hz']:g} Hz"
    else:
        xy = dp["xy"]
        Tm, _ = R.closed_loop(compose.identified_plant(stage.system, stage.axis), C, fs)
        L, Q = F.zpetc(Tm, xy["gain"]), F.butterworth_q(xy["q_order"], xy["q_cutoff_hz"], fs)
        what = f"L = {xy['gain']:g} ZPETC(T of Eq. (5.2) with C), Q {xy['q_order']}th-order {xy['q_cutoff_hz']:g} Hz"

    def t_frf(x):
        return np.interp(x, f, T.real) + 1j * np.interp(x, f, T.imag)

    c = A.convergence_criterion(t_frf, L, Q, f_hz=f)
    return {"max": c.max_value, "f_at_max_hz": c.f_at_max_hz, "exit_hz": c.exit_hz, "monotonic": c.monotonic,
            "settings": what, "q_at_band_top": float(abs(A.response(Q, np.array([f[-1]]))[0]))}


def _twin(stage: Stage, C):
    from nanopos.sim import SingleAxisTwin, XYTwin

    cls = SingleAxisTwin if stage.key == "single_axis" else XYTwin
    return cls(seed=SEED, controller=C)   # C None: the thesis' controller (the twin's default)


def tracking_experiment(stage: Stage):
    """The 4 mm / 2 Hz sine of §3.5.1 (single axis) or a 5 mm / 1 Hz circle (XY)."""
    from nanopos import params
    from nanopos.sim import experiments as E

    if stage.key == "single_axis":
        p = params.bundled("ilc")
        return E.Sine(p.value("sa_sine_amplitude"), p.value("sa_sine_frequency"))
    return E.Circle(5e-3, 1.0)


def tracking_prediction(stage: Stage, loop) -> float:
    """The linear loop's steady tracking error [m] from the FRF: RMS of S·r for the sine, and the
    radius shrink R·|1 - |T|| for the circle (its phase lag moves along the contour).

    Parameters
    ----------
    stage : Stage
        The stage (selects the experiment).
    loop : FrfLoop
        The sampled loop on the measured FRF (:class:`nanopos.control.frf_loop.FrfLoop`).

    Returns
    -------
    float
        Predicted tracking error in m.
    """
    exp = tracking_experiment(stage)
    f = exp.frequency
    L = complex(np.interp(f, loop.f_hz, loop.L.real) + 1j * np.interp(f, loop.f_hz, loop.L.imag))
    if stage.key == "single_axis":
        return abs(1 / (1 + L)) * exp.amplitude / math.sqrt(2)
    return exp.diameter / 2 * abs(1 - abs(L / (1 + L)))


def twin_runs(stage: Stage, C) -> dict:
    """Tracking and hold noise of controller ``C`` (None: the thesis') on a fresh full-fidelity twin each.

    Parameters
    ----------
    stage : Stage
        The stage.
    C : control.StateSpace or None
        The controller [V/m]; None: the twin's default (the thesis').

    Returns
    -------
    dict
        ``tracking`` (experiment and RMS/peak errors in m), ``hold_noise_rms_m``,
        ``hold_true_noise_rms_m`` [m] and ``warnings`` (messages raised during the runs).
    """
    from nanopos.sim import experiments as E

    exp = tracking_experiment(stage)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        m = exp.run(_twin(stage, C)).metrics
        if stage.key == "single_axis":
            track = {"experiment": f"sine {exp.amplitude * 1e3:g} mm / {exp.frequency:g} Hz",
                     "rms_error_m": m["rms_error_m"], "peak_error_m": m["peak_error_m"]}
        else:
            track = {"experiment": f"circle {exp.diameter * 1e3:g} mm / {exp.frequency:g} Hz",
                     "rms_error_m": m["contour_rms_m"], "peak_error_m": m["contour_peak_m"],
                     "rms_error_y_m": m["rms_error_y_m"]}
        h = E.Hold().run(_twin(stage, C)).metrics
    return {"tracking": track, "hold_noise_rms_m": h["noise_rms_m"], "hold_true_noise_rms_m": h["true_noise_rms_m"],
            "warnings": sorted({str(w.message) for w in caught})}


def stage_comparison(stage: Stage, seed: int = SEED) -> tuple[dict, dict]:
    """(numbers, curves) of one stage: the designed loop and the thesis' on the same measured FRF.

    Parameters
    ----------
    stage : Stage
        The stage.
    seed : int
        Seed of the FRF measurement (default :data:`SEED`).

    Returns
    -------
    numbers : dict
        JSON-ready numbers (targets, FRF, controller, and per ``"designed"`` / ``"thesis"`` the
        loop, ILC and twin numbers), units in the keys.
    curves : dict
        ``f_hz`` [Hz] and the complex loop responses ``designed`` and ``thesis``.
    """
    from nanopos.control import frf_loop as fl
    from nanopos.control import shaping as sh
    from nanopos.plant import compose

    data, peak = measure_frf(stage, seed)
    res = sh.shape(data, stage.crossover_hz, stage.phase_margin_deg, min_gain_margin_db=stage.min_gain_margin_db)
    Cd, Ct = res.controller.ss(), compose.controller(stage.system, stage.axis, form="ss")
    loops = {"designed": res.loop, "thesis": fl.frf_loop(data, Ct)}
    out = {"targets": {"crossover_hz": stage.crossover_hz, "phase_margin_deg": stage.phase_margin_deg,
                       "min_gain_margin_db": stage.min_gain_margin_db},
           "frf": {"f_min_hz": float(data.frf.f_hz[0]), "f_max_hz": float(data.frf.f_hz[-1]),
                   "lines": int(data.frf.f_hz.size), "peak_displacement_m": float(peak), "seed": seed},
           "controller": {"describe": res.controller.describe(), "met": res.met, "violations": list(res.violations),
                          "design": sh.design_table(res)},
           "thesis_controller": stage.thesis_controller}
    for name, C in (("designed", Cd), ("thesis", Ct)):
        a = res.achieved if name == "designed" else fl.analyze_frf(loops[name])
        out[name] = {"loop": _loop_numbers(a), "ilc": ilc_criterion(stage, loops[name], C),
                     "twin": twin_runs(stage, Cd if name == "designed" else None)}
        out[name]["twin"]["tracking"]["frf_prediction_m"] = tracking_prediction(stage, loops[name])
    curves = {"f_hz": data.frf.f_hz, "designed": loops["designed"].L, "thesis": loops["thesis"].L}
    return out, curves


def _compute(seed: int = SEED, stages=STAGES) -> tuple[dict, dict]:
    nums, curves = {}, {}
    for s in stages:
        nums[s.key], curves[s.key] = stage_comparison(s, seed)
    return nums, curves


def comparison(seed: int = SEED) -> dict:
    """The numbers of both stages (JSON-ready), as the producer puts them in ``ctx.extra["redesign"]``."""
    return _compute(seed)[0]


# --------------------------------------------------------------------------- drawing
def _phase_deg(L: np.ndarray) -> np.ndarray:
    ph = -np.mod(-np.degrees(np.angle(L)), 360.0)      # wrapped to (-360, 0], broken at the wraps
    ph[1:][np.abs(np.diff(ph)) > 180] = np.nan
    return ph


def loop_comparison_figure(stage: Stage, nums: dict, curves: dict):
    """Bode of L, |S| and Nyquist near -1 of the designed and the thesis' loop on the same FRF.

    Parameters
    ----------
    stage : Stage
        The stage.
    nums : dict
        Its numbers (:func:`stage_comparison`).
    curves : dict
        Its curves (:func:`stage_comparison`).

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    from matplotlib.figure import Figure

    f = curves["f_hz"]
    fig = Figure(figsize=(11.0, 7.0))
    gs = fig.add_gridspec(2, 2)
    am, ap, an_, ast = (fig.add_subplot(gs[i, j]) for i, j in ((0, 0), (1, 0), (0, 1), (1, 1)))
    for name, color, label in (("designed", "C0", "designed (nanopos control shape)"),
                               ("thesis", "C1", f"{stage.thesis_controller}")):
        L, m = curves[name], nums[name]["loop"]
        lab = (f"{label}: PM {m['phase_margin_deg']:.1f}° @ {m['gain_crossover_hz']:.1f} Hz, "
               f"GM {m['gain_margin_db']:.1f} dB")
        am.semilogx(f, 20 * np.log10(np.abs(L)), color=color, lw=1.0, label=lab)
        ap.semilogx(f, _phase_deg(L), color=color, lw=1.0)
        ast.semilogx(f, 20 * np.log10(np.abs(1 / (1 + L))), color=color, lw=1.0,
                     label=f"{label}: peak {m['s_peak_db']:.1f} dB")
        an_.plot(L.real, L.imag, color=color, lw=1.0)
        an_.plot(L.real, -L.imag, color=color, lw=0.6, ls="--", alpha=0.5)
        for ax in (am, ap):
            ax.axvline(m["gain_crossover_hz"], color=color, ls=":", lw=0.8)
    t = np.linspace(0, 2 * np.pi, 200)
    an_.plot(np.cos(t), np.sin(t), color="0.7", lw=0.6)
    an_.plot([-1], [0], "r+", ms=10, mew=2)
    an_.set(xlim=(-3, 2), ylim=(-2.5, 2.5), aspect="equal", xlabel="Re L", ylabel="Im L", title="Nyquist (near -1)")
    am.axhline(0, color="k", lw=0.6)
    ap.axhline(-180 + stage.phase_margin_deg, color="0.5", lw=0.6, ls="--")
    am.set_ylabel("|L| [dB]")
    ap.set(ylabel="phase of L [deg]", ylim=(-360, 0), yticks=np.arange(-360, 1, 90), xlabel="frequency [Hz]")
    ast.set(ylabel="|S| [dB]", xlabel="frequency [Hz]", ylim=(-60, 20))
    am.legend(fontsize=7, loc="lower left")
    ast.legend(fontsize=7, loc="lower right")
    for ax in (am, ap, ast, an_):
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"{stage.title}: loop designed for {stage.crossover_hz:g} Hz / {stage.phase_margin_deg:g}° vs "
                 f"{stage.thesis_controller}, on the twin's measured FRF", fontsize=10)
    fig.tight_layout()
    return fig


def performance_figure(stage: Stage, nums: dict):
    """Bars: tracking RMS [um], hold noise RMS [nm], ILC criterion [-], designed vs thesis controller.

    Parameters
    ----------
    stage : Stage
        The stage.
    nums : dict
        Its numbers (:func:`stage_comparison`).

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    from matplotlib.figure import Figure

    names = ("designed", "thesis")
    labels = ("designed", stage.thesis_controller)
    track = "contour error RMS [µm]" if stage.key == "xy" else "tracking error RMS [µm]"
    panels = ((track, [nums[n]["twin"]["tracking"]["rms_error_m"] * 1e6 for n in names],
               nums["designed"]["twin"]["tracking"]["experiment"]),
              ("hold noise RMS [nm]", [nums[n]["twin"]["hold_noise_rms_m"] * 1e9 for n in names], "hold at 0"),
              ("max|Q(1 − LT)| [-]", [nums[n]["ilc"]["max"] for n in names], "ILC criterion (Eq. 3.10)"))
    fig = Figure(figsize=(9.0, 3.2))
    axes = fig.subplots(1, 3)
    for ax, (ylabel, vals, title) in zip(axes, panels):
        bars = ax.bar(labels, vals, color=("C0", "C1"))
        for b, v in zip(bars, vals):
            ax.annotate(f"{v:.3g}", (b.get_x() + b.get_width() / 2, v), ha="center", va="bottom", fontsize=8)
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=9)
        ax.set_ylim(0, 1.2 * max(vals))
        ax.grid(True, axis="y", alpha=0.3)
    axes[2].set_ylim(0, max(1.15, 1.2 * max(panels[2][1])))
    axes[2].axhline(1.0, color="r", lw=0.8, ls="--", label="monotonic below 1")
    axes[2].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{stage.title}: twin (full fidelity, seed {SEED}) and ILC criterion on the measured FRF",
                 fontsize=10)
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- captions
def _margins_text(m: dict) -> str:
    return (f"PM {m['phase_margin_deg']:.1f}° at {m['gain_crossover_hz']:.1f} Hz, GM {m['gain_margin_db']:.1f} dB at "
            f"{m['phase_crossover_hz']:.0f} Hz, |S| peak {m['s_peak_db']:.1f} dB")


def loop_caption(stage: Stage, nums: dict) -> str:
    """Caption of :func:`loop_comparison_figure`.

    Parameters
    ----------
    stage : Stage
        The stage.
    nums : dict
        Its numbers (:func:`stage_comparison`).

    Returns
    -------
    str
        The caption.
    """
    d, t, fr = nums["designed"], nums["thesis"], nums["frf"]
    gm = f", GM ≥ {stage.min_gain_margin_db:g} dB" if stage.min_gain_margin_db is not None else ""
    met = "met" if nums["controller"]["met"] else "NOT met: " + "; ".join(nums["controller"]["violations"])
    return (f"{stage.title}: plant FRF measured on the twin as `nanopos identify --on-twin {stage.system} "
            f"--f-max {F_MAX_HZ:g}` does (periodic log chirp, 4 averages, seed {fr['seed']}, "
            f"{fr['f_min_hz']:g}–{fr['f_max_hz']:g} Hz, peak {fr['peak_displacement_m'] * 1e6:.2f} µm); controller "
            f"tuned by nanopos control shape for the thesis' targets ({stage.crossover_hz:g} Hz, "
            f"{stage.phase_margin_deg:g}°{gm}; {met}): {nums['controller']['describe']}. On the FRF's sampled loop "
            f"(Tustin, 10 kHz): designed {_margins_text(d['loop'])}; {stage.thesis_controller} on the same FRF "
            f"{_margins_text(t['loop'])}. A redesign, not a thesis claim (the thesis prints no number "
            "for it; see docs/thesis-notes.md).")


def performance_caption(stage: Stage, nums: dict) -> str:
    """Caption of :func:`performance_figure`.

    Parameters
    ----------
    stage : Stage
        The stage.
    nums : dict
        Its numbers (:func:`stage_comparison`).

    Returns
    -------
    str
        The caption.
    """
    d, t = nums["designed"], nums["thesis"]

    def one(x: dict) -> str:
        tr = x["twin"]["tracking"]
        return (f"tracking RMS {tr['rms_error_m'] * 1e6:.2f} µm (peak {tr['peak_error_m'] * 1e6:.2f} µm; "
                f"linear prediction from the FRF {tr['frf_prediction_m'] * 1e6:.2f} µm), "
                f"hold noise {x['twin']['hold_noise_rms_m'] * 1e9:.2f} nm RMS, max|Q(1−LT)| {x['ilc']['max']:.3f} "
                f"at {x['ilc']['f_at_max_hz']:.0f} Hz")
    what = "contour error" if stage.key == "xy" else "error"
    return (f"{stage.title} on the twin (full fidelity, seed {SEED}, feedback only): "
            f"{d['twin']['tracking']['experiment']} ({what} over the last period) and a 2 s hold. Designed: {one(d)}; "
            f"{stage.thesis_controller}: {one(t)}. ILC criterion (Eq. 3.10) with the thesis' settings "
            f"({d['ilc']['settings']}) and T = L/(1+L) on the measured FRF's lines (|Q| = "
            f"{d['ilc']['q_at_band_top']:.1e} at the band top); < 1: monotonic convergence. "
            "A redesign, not a thesis claim.")


def render(ctx, nums: dict, curves: dict) -> None:
    """The figures of the stages whose chapter is wanted (numbers from :func:`comparison`).

    Parameters
    ----------
    ctx : ProducerContext
        The report context the figures go to.
    nums : dict
        Numbers per stage key.
    curves : dict
        Curves per stage key.
    """
    for s in STAGES:
        if s.key not in nums or not ctx.wants(s.chapter):
            continue
        loop_name, perf_name = FIGURES[s.key]
        ctx.figure(s.chapter, loop_name, loop_comparison_figure(s, nums[s.key], curves[s.key]),
                   loop_caption(s, nums[s.key]))
        ctx.figure(s.chapter, perf_name, performance_figure(s, nums[s.key]), performance_caption(s, nums[s.key]))


def produce(ctx) -> None:
    stages = tuple(s for s in STAGES if ctx.wants(s.chapter))
    if not stages:
        return
    nums, curves = _compute(SEED, stages)
    ctx.extra["redesign"] = nums
    render(ctx, nums, curves)
