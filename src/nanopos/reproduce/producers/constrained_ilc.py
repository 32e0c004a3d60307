"""Constrained ILC on the single-axis twin: the band-limited triangle at a speed where the thesis' law trips a limit.

Beyond the thesis (issue 13 item 2): a figure and ``ctx.extra["constrained_ilc"]`` numbers, no
catalogued claim.  Setting: :class:`~nanopos.sim.SingleAxisTwin` (full fidelity, F(s) on, seed 0) under
the loop gain reconciled to the 240 Hz crossover (as the other ILC producers), the §3.5.2 triangle
designed for a 4 mm peak with a ±2 mm linear region at 10 Hz (1000 samples), trials as
``IlcRun(trial_mode="settle", settle_periods=3)`` runs them: the new ILC input is switched in at the
period boundary, three settle periods, then the recorded period (the loop settles in about 220 ms).

Four runs of :data:`ITERATIONS` iterations, each on a fresh twin, every sample of every record (the
faded-in first period and every settle period included) checked against every limit of the system
(:func:`system_limits`, :func:`margins`):

* ``plain`` - Eq. (3.9), λ = 0.5, γ = 6, Q 7th-order 400 Hz (Appendix A);
* ``qp`` - :class:`~nanopos.control.ilc.constrained.ConstrainedIlc` with the system's limits
  (:func:`~nanopos.control.ilc.constrained.constraints_from_system`, margin :data:`MARGIN`), fed the
  measured command and current;
* ``constrained`` - the same QP, with the step towards its solution shortened (:func:`~nanopos.control.ilc.constrained.switch_fraction`)
  so that the first period after the switch stays inside the limits too;
* ``plain_ramped`` - Eq. (3.9) with the change ramped in over the first settle period (raised
  cosine) instead of switched: shows whether the learned steady state itself is inside the limits.

Why the third: the plain law trips at the switch, not in steady state.  The input change
Δu = u⁺ - u_k is switched in as a step at the period boundary (measured: 23 µm for Eq. (3.9) and
44 µm for the QP at iteration 1, the velocity-lag error of the linear region times the learning
gain), which the controller's high-frequency gain turns into a command spike up to the DAC range.
The learned steady state needs only about 4.06 V of the 5 V the supply allows (25 V over the
amplifier's 5 V/V), so the QP's periodic (steady-state) limit rows are not active and the QP alone
trips the same way.  The first period after the switch is, for the linear loop, the measured
period k plus the response from rest to Δu: v = v_k + M_rest Δu (M: ILC input -> command, its first
N impulse-response samples from ``PathModel.impulse(..., periodic=False)``), and likewise the
current and position; :func:`~nanopos.control.ilc.constrained.switch_fraction` takes the largest α in [0, 1] with u_k + αΔu inside every
limit there.  Since v_k and the QP's solution are inside the steady-state limits, every α in [0, 1]
keeps the steady state inside them (convexity).  The margin covers what the linear model misses
(measured: the switch period's peak command within 0.06 V of the model for spikes up to 4.6 V).

Runtime (2-core machine, loaded): 4.1 s in the full ``nanopos reproduce``, 10-19 s alone (imports and
the loop-gain reconciliation, shared with the other producers in the full run; the four runs 1.2-2.3 s each).
"""

from __future__ import annotations

import functools
import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from nanopos.control.ilc.constrained import switch_fraction

CHAPTERS = ("ch3",)
ORDER = 67
FS = 10_000.0
AMPLITUDE_M = 4e-3          # peak of the §3.5.2 triangle; its linear region is ±AMPLITUDE_M/2
FREQUENCY_HZ = 10.0
ITERATIONS = 15
SETTLE_PERIODS = 3
MARGIN = 0.97               # fraction of every limit the constrained law plans to (model error, noise)


def reference(amplitude_m: float = AMPLITUDE_M, frequency_hz: float = FREQUENCY_HZ):
    """The §3.5.2 band-limited triangle (peak ``amplitude_m``, linear within ±amplitude/2) at ``frequency_hz``.

    Parameters
    ----------
    amplitude_m : float
        Peak of the triangle in m (default :data:`AMPLITUDE_M`, 4 mm).
    frequency_hz : float
        Frequency in Hz (default :data:`FREQUENCY_HZ`, 10 Hz).

    Returns
    -------
    Triangle
        The design of :func:`nanopos.control.ilc.waveforms.band_limited_triangle` at :data:`FS`;
        its ``x`` is one period of the reference in m.
    """
    from nanopos.control.ilc import waveforms as W

    return W.band_limited_triangle(frequency_hz, 0.5 * amplitude_m, None, amplitude_m, FS)


def system_limits() -> dict:
    """The single-axis limits every record is checked against (SI; from the system file).

    ``command_v``: the supply over the amplifier gain (the rail referred to the DAC command, where
    the twin clips); ``dac_v``: the DAC range; ``voltage_v``: the supply; ``current_a``:
    min(current rating, sqrt(P/R)) (the 20 W rating as a per-sample bound, as the QP uses it);
    ``power_w``: the rating, checked per sample (stricter than the twin's run-mean check) and as the
    run mean; ``stroke_m``.
    """
    from nanopos.control.ilc.constrained import constraints_from_system
    from nanopos.system import load_system

    s = load_system("single-axis")
    lim = constraints_from_system("single-axis")
    return {"command_v": lim.command_max_v, "dac_v": float(s.electronics["dac_range"]),
            "voltage_v": float(s.limits["voltage"]), "current_a": lim.current_bound_a(),
            "power_w": float(s.limits["power"]), "stroke_m": float(s.limits["stroke"])}


def record_peaks(rec) -> dict:
    """Peaks of one twin record [V, A, W, m] and its own limit report (counts and exceeded list)."""
    L = rec.limits
    return {"command_v": float(np.max(np.abs(rec.u))), "voltage_v": float(np.max(np.abs(rec.voltage))),
            "current_a": float(np.max(np.abs(rec.current))), "power_w": float(np.max(rec.power)),
            "mean_power_w": float(np.mean(rec.power)), "position_m": float(np.max(np.abs(rec.y_true))),
            "dac_saturated_samples": int(L["dac_saturated_samples"]),
            "supply_saturated_samples": int(L["supply_saturated_samples"]),
            "exceeded": list(L["exceeded"])}


def margins(peaks: dict, lim: dict) -> dict:
    """Margin to each limit, 1 - peak/limit [-] (< 0: exceeded); DAC/supply clipping counts as 0 margin or less.

    Parameters
    ----------
    peaks : dict
        Peaks of one record, :func:`record_peaks` [V, A, W, m].
    lim : dict
        Limits, :func:`system_limits` [V, A, W, m].

    Returns
    -------
    dict
        Margin [-] per limit: ``command``, ``dac``, ``voltage``, ``current``,
        ``power_per_sample``, ``mean_power``, ``stroke``.
    """
    m = {"command": 1 - peaks["command_v"] / lim["command_v"], "dac": 1 - peaks["command_v"] / lim["dac_v"],
         "voltage": 1 - peaks["voltage_v"] / lim["voltage_v"], "current": 1 - peaks["current_a"] / lim["current_a"],
         "power_per_sample": 1 - peaks["power_w"] / lim["power_w"],
         "mean_power": 1 - peaks["mean_power_w"] / lim["power_w"], "stroke": 1 - peaks["position_m"] / lim["stroke_m"]}
    if peaks["supply_saturated_samples"]:
        m["command"] = min(m["command"], -1e-9)
    if peaks["dac_saturated_samples"]:
        m["dac"] = min(m["dac"], -1e-9)
    return m


@functools.lru_cache(maxsize=4)
def _paths(loop_gain_factor: float):
    """The single axis' :class:`~nanopos.control.ilc.constrained.PathModel` (one per loop gain: its
    impulse responses are cached on it)."""
    from nanopos.control.ilc.constrained import system_paths

    with warnings.catch_warnings():   # scipy's note on the Lyapunov solve of the state scaling (the loop's pole pair)
        warnings.filterwarnings("ignore", message=".*eigenvalue pair whose sum is very close", category=RuntimeWarning)
        return system_paths("single-axis", loop_gain_factor)


@dataclass
class ScanRun:
    """One ILC run on the twin: RMS error per iteration [m] and the check of every record.

    Attributes
    ----------
    name : str
        The law: ``"plain"``, ``"qp"`` or ``"constrained"``.
    rms_m : list of float
        RMS tracking error of each recorded period in m.
    records : list of dict
        Per record: ``iteration`` (-1: the faded-in first period), ``kind`` (``"fade-in"``,
        ``"switch"``: the first period with a new input, ``"settle"``, ``"recorded"``) and
        ``peaks`` (:func:`record_peaks`).
    trip_iteration : int or None
        Iteration of the first record outside a limit (None: none).
    trip : dict or None
        The first record outside a limit: iteration, record kind, worst sample, which limits.
    alpha : list of float
        Step fraction per update (1 for ``"qp"``; constrained: from ``switch_fraction``).
    qp_active : list of list of str
        QP limit families active per update.
    boundary_step_m : list of float
        Per update: u_next(0) - u(N-1) in m, the step of the input at the switch.
    traces : dict of str to ndarray
        With ``keep=True``, every record's samples, shape (K, N): ``command_v`` [V],
        ``current_a`` [A], ``voltage_v`` [V], ``power_w`` [W], ``position_m`` [m] (true position).
    tripped_trace : dict or None
        ``command_v`` [V] and ``current_a`` [A] of the first record outside a limit.
    """

    name: str
    rms_m: list = field(default_factory=list)
    #: per record: iteration (-1: the faded-in first period), kind ("fade-in"; "switch": the first period
    #: with a new input; "settle"; "recorded"), peaks (:func:`record_peaks`)
    records: list = field(default_factory=list)
    trip_iteration: int | None = None
    #: the first record outside a limit: iteration, record kind, worst sample, which limits
    trip: dict | None = None
    alpha: list = field(default_factory=list)      # step fraction per update (constrained)
    qp_active: list = field(default_factory=list)  # QP limit families active per update
    #: per update: u_next(0) - u(N-1) [m], the step of the input at the switch
    boundary_step_m: list = field(default_factory=list)
    #: with keep=True, every record's samples, (K, N): command_v [V], current_a [A], voltage_v [V],
    #: power_w [W], position_m [m] (true position)
    traces: dict = field(default_factory=dict)
    tripped_trace: dict | None = None              # command/current of the first record outside a limit

    def worst_margins(self, lim: dict) -> dict:
        """Smallest margin to each limit over every record [-]."""
        out: dict = {}
        for r in self.records:
            for k, v in margins(r["peaks"], lim).items():
                out[k] = min(out.get(k, math.inf), v)
        return out


def run_scan(name: str, ref: np.ndarray, iterations: int = ITERATIONS, settle: int = SETTLE_PERIODS,
             ramp: bool = False, keep: bool = False, margin: float = MARGIN, seed: int = 0) -> ScanRun:
    """Run law ``name`` (``plain``, ``qp``, ``constrained``) on a fresh single-axis twin (module docstring).

    Each iteration: ``settle`` periods with the new input (the first one ramps the change in with a
    raised cosine when ``ramp``), then the recorded period; the twin runs with ``on_limit="ignore"``
    (it clips at the DAC range and the supply rail) and every record's limit report and samples are
    checked here, so a run goes on past its first trip (``trip_iteration``: where a twin with
    ``on_limit="raise"`` would have stopped it).

    Parameters
    ----------
    name : str
        The law: ``"plain"`` (Eq. (3.9)), ``"qp"`` or ``"constrained"``.
    ref : ndarray, shape (N,)
        One period of the reference in m.
    iterations : int
        Number of ILC iterations (default :data:`ITERATIONS`).
    settle : int
        Settle periods before each recorded period (default :data:`SETTLE_PERIODS`).
    ramp : bool
        Ramp the input change in over the first settle period (raised cosine).
    keep : bool
        Keep every record's samples in :attr:`ScanRun.traces`.
    margin : float
        Fraction of every limit the QP plans to (default :data:`MARGIN`; ``qp``/``constrained``).
    seed : int
        Seed of the twin.

    Returns
    -------
    ScanRun
        The run.

    Raises
    ------
    ValueError
        If ``name`` is not a known law.
    """
    from nanopos.control.ilc import experiments as X
    from nanopos.control.ilc.constrained import ConstrainedIlc, constraints_from_system
    from nanopos.sim.ilc_experiments import make_rig

    kfc = X.reconciling_loop_gain_factor()
    rig = make_rig("single-axis", "twin", seed, kfc, on_limit="ignore")
    lim = system_limits()
    run = ScanRun(name)
    n = ref.size
    if name == "plain":
        law = X.single_axis_law("classical")
    elif name in ("qp", "constrained"):
        qlim = constraints_from_system("single-axis", margin=margin)
        paths = _paths(kfc)
        law = ConstrainedIlc(paths, qlim, reference=ref)
    else:
        raise ValueError(f"law must be plain, qp or constrained, got {name!r}")
    kept = {"command_v": [], "current_a": [], "voltage_v": [], "power_w": [], "position_m": []}

    def check(rec, j, kind):
        pk = record_peaks(rec)
        run.records.append({"iteration": j, "kind": kind, "peaks": pk})
        if keep:
            for key, x in zip(kept, (rec.u, rec.current, rec.voltage, rec.power, rec.y_true)):
                kept[key].append(np.array(x, float))
        bad = [k for k, v in margins(pk, lim).items() if v < 0]
        if (bad or pk["exceeded"]) and run.trip is None:
            over = np.maximum(np.abs(rec.u) / lim["command_v"], np.abs(rec.current) / lim["current_a"])
            run.trip = {"iteration": j, "record": kind, "worst_sample": int(np.argmax(over)),
                        "limits": bad, "twin_report": pk["exceeded"], "peak_command_v": pk["command_v"]}
            run.trip_iteration = j
            run.tripped_trace = {"command_v": np.array(rec.u, float), "current_a": np.array(rec.current, float)}

    w = 0.5 * (1 - np.cos(np.pi * np.arange(n) / n))
    check(rig.run_closed_loop(ref * w, np.zeros(n)), -1, "fade-in")        # as IlcRun(fade_in=True)
    ramp_w = 0.5 * (1 - np.cos(np.pi * (np.arange(n) + 1) / n))
    u, u_prev = np.zeros(n), np.zeros(n)
    for j in range(iterations):
        for s in range(settle):
            v = u_prev + ramp_w * (u - u_prev) if (ramp and s == 0) else u
            check(rig.run_closed_loop(ref, v), j, "switch" if s == 0 else "settle")
        rec = rig.run_closed_loop(ref, u)
        check(rec, j, "recorded" if settle else "switch, recorded")
        e = ref - rec.y
        run.rms_m.append(float(np.sqrt(np.mean(e ** 2))))
        if j == iterations - 1:
            break
        u_prev = u
        if name == "plain":
            u = law.update([u], [e])
        else:
            res = law.step(u, e, command_v=rec.u, current_a=rec.current)
            run.qp_active.append(sorted(k for k, a in res.active.items() if a))
            a = (switch_fraction(u, res.u_next, paths, qlim, command_v=rec.u, current_a=rec.current, position_m=rec.y)
                 if name == "constrained" else 1.0)
            run.alpha.append(a)
            u = u + a * (res.u_next - u)
        run.boundary_step_m.append(float(u[0] - u_prev[-1]))
    if keep:
        run.traces = {key: np.array(x) for key, x in kept.items()}
    return run


def study(iterations: int = ITERATIONS, amplitude_m: float = AMPLITUDE_M, frequency_hz: float = FREQUENCY_HZ) -> dict:
    """All runs of the report figure, and their numbers (JSON-ready, units in the keys).

    Parameters
    ----------
    iterations : int
        Number of ILC iterations of each run (default :data:`ITERATIONS`).
    amplitude_m : float
        Peak of the triangle in m (default :data:`AMPLITUDE_M`).
    frequency_hz : float
        Frequency of the triangle in Hz (default :data:`FREQUENCY_HZ`).

    Returns
    -------
    dict
        ``scan`` (the setting), ``limits`` (:func:`system_limits`), ``runs`` (numbers per run),
        ``runtime_s`` [s] and ``_runs`` (the :class:`ScanRun` objects, not JSON-ready).
    """
    from nanopos.control.ilc import experiments as X
    from nanopos.control.ilc import waveforms as W

    t0 = time.perf_counter()
    tri = reference(amplitude_m, frequency_hz)
    ref = tri.x
    lim = system_limits()
    runs = {"plain": run_scan("plain", ref, iterations),
            "qp": run_scan("qp", ref, iterations),
            "constrained": run_scan("constrained", ref, iterations, keep=True),
            "plain_ramped": run_scan("plain", ref, iterations, ramp=True)}
    out = {"scan": {"amplitude_m": amplitude_m, "linear_range_m": 0.5 * amplitude_m, "frequency_hz": frequency_hz,
                    "samples_per_period": int(ref.size),
                    "linear_speed_m_per_s": W.linear_region_speed(ref, FS, 0.5 * amplitude_m),
                    "loop_gain_factor": X.reconciling_loop_gain_factor(), "settle_periods": SETTLE_PERIODS,
                    "iterations": iterations, "margin": MARGIN},
           "limits": dict(lim),
           "runs": {}}
    for key, r in runs.items():
        wm = r.worst_margins(lim)
        worst = min(wm, key=wm.get)
        out["runs"][key] = {
            "rms_error_m": r.rms_m, "trip_iteration": r.trip_iteration, "trip": r.trip,
            "records_checked": len(r.records), "samples_checked": len(r.records) * int(ref.size),
            "records_outside_a_limit": sum(1 for x in r.records if min(margins(x["peaks"], lim).values()) < 0
                                           or x["peaks"]["exceeded"]),
            "peak_command_v": max(x["peaks"]["command_v"] for x in r.records),
            "peak_command_recorded_periods_v": max(x["peaks"]["command_v"] for x in r.records
                                                   if x["kind"].startswith("recorded")),
            "peak_command_switch_periods_v": max((x["peaks"]["command_v"] for x in r.records
                                                  if x["kind"].startswith("switch")), default=None),
            "input_step_at_switch_m": r.boundary_step_m,
            "peak_voltage_v": max(x["peaks"]["voltage_v"] for x in r.records),
            "peak_current_a": max(x["peaks"]["current_a"] for x in r.records),
            "peak_power_w": max(x["peaks"]["power_w"] for x in r.records),
            "peak_mean_power_w": max(x["peaks"]["mean_power_w"] for x in r.records),
            "peak_position_m": max(x["peaks"]["position_m"] for x in r.records),
            "worst_margin_fraction": wm[worst], "worst_margin_limit": worst, "margin_fraction_by_limit": wm,
            "step_fraction": r.alpha, "qp_active_limits": r.qp_active}
    out["runtime_s"] = time.perf_counter() - t0
    out["_runs"] = runs                   # the ScanRun objects, for the figure (dropped before ctx.extra)
    return out


def figure(st: dict):
    """The report figure (:func:`nanopos.plot.ilc_limits`)."""
    from nanopos import plot as nplot

    runs = st["_runs"]
    lim = st["limits"]
    curves = {"Eq. (3.9) phase lead (thesis)": runs["plain"],
              "ConstrainedIlc QP, system limits": runs["qp"],
              "QP + switch-transient step limit": runs["constrained"]}
    data = {lab: {"rms_m": r.rms_m, "trip_iteration": r.trip_iteration,
                  "peak_command_v": [x["peaks"]["command_v"] for x in r.records]} for lab, r in curves.items()}
    c = runs["constrained"]
    trip = runs["plain"].tripped_trace
    return nplot.ilc_limits(data, c.traces, {"command_v": lim["command_v"], "dac_v": lim["dac_v"],
                                             "current_a": lim["current_a"]}, FS,
                            tripped=trip, tripped_label=f"Eq. (3.9), iteration {runs['plain'].trip_iteration} "
                                                        f"({runs['plain'].trip['record']} period)" if trip else "",
                            run_label="QP + switch-transient step limit, every record")


def caption(st: dict) -> str:
    sc, R, lim = st["scan"], st["runs"], st["limits"]
    p, q, c, pr = R["plain"], R["qp"], R["constrained"], R["plain_ramped"]

    def trip_txt(r):
        if r["trip_iteration"] is None:
            return "no limit exceeded"
        t = r["trip"]
        return (f"first exceeds a limit at iteration {t['iteration']} ({t['record']} period, worst at sample "
                f"{t['worst_sample']}: {'; '.join(t['twin_report']) or ', '.join(t['limits'])})")

    def rms_txt(r):
        v = r["rms_error_m"]
        return f"{v[0] * 1e9:.0f} -> {v[1] * 1e9:.0f} -> {v[-1] * 1e9:.1f} nm"

    idle = not any(q["qp_active_limits"])
    return (f"Constrained ILC on SingleAxisTwin (full, F on, loop gain x {sc['loop_gain_factor']:.3f}), the §3.5.2 "
            f"band-limited triangle at {sc['amplitude_m'] * 1e3:g} mm peak, {sc['frequency_hz']:g} Hz "
            f"({sc['linear_speed_m_per_s'] * 1e3:.0f} mm/s in the ±{sc['linear_range_m'] * 1e3:g} mm linear region); "
            f"each new input switched in at the period boundary, {sc['settle_periods']} settle periods, then the "
            f"recorded one; every sample of every twin record checked. Limits: command {lim['command_v']:g} V (the "
            f"{lim['voltage_v']:g} V supply over the amplifier gain), DAC ±{lim['dac_v']:g} V, current "
            f"{lim['current_a']:.3f} A ({lim['power_w']:g} W on every sample), stroke {lim['stroke_m'] * 1e3:g} mm; "
            f"the QP plans to {sc['margin']:g} of each. RMS error, iteration 0 -> 1 -> {sc['iterations'] - 1}: "
            f"Eq. (3.9) {rms_txt(p)}, {trip_txt(p)}; its recorded (settled) periods peak at "
            f"{p['peak_command_recorded_periods_v']:.2f} V. ConstrainedIlc QP alone {rms_txt(q)}, {trip_txt(q)}"
            + (" (no QP limit active: the steady state is inside them; the trip is the switch transient)"
               if idle else "")
            + f". QP + switch-transient step limit {rms_txt(c)}, {trip_txt(c)} on {c['samples_checked']} samples of "
            f"{c['records_checked']} records, worst margin {c['worst_margin_fraction'] * 100:.1f} % "
            f"({c['worst_margin_limit']}), peak command {c['peak_command_v']:.2f} V, current "
            f"{c['peak_current_a']:.3f} A. Eq. (3.9) with the change ramped in over the first settle period: "
            f"{trip_txt(pr)}, peak command {pr['peak_command_v']:.2f} V, {rms_txt(pr)}. Runs go on past a trip with "
            "the twin clipping at the DAC range and the supply (dashed). Computed; not a thesis claim.")


def produce(ctx) -> None:
    if not ctx.wants("ch3"):
        return
    st = study()
    fig = figure(st)
    ctx.extra["constrained_ilc"] = {k: v for k, v in st.items() if not k.startswith("_")}
    ctx.figure("ch3", "constrained_ilc_triangle", fig, caption(st))
