"""What-ifs on the twin: from a changed design parameter to the converged ILC error, and sweeps of them.

A *what-if* is one system description with some values changed (the dotted keys of
:meth:`nanopos.system.System.with_values`, e.g. ``{"axis.x.flexure.thickness": 0.6e-3}``).
:func:`what_if` rebuilds everything that depends on them - the physics plant, the sampled loop
(ZOH plant, Tustin controller, the system's computation delay), its margins, the ILC learning
filter designed for that loop (ZPETC or phase lead, with a zero-phase Butterworth Q) - and runs
ILC on the system's :class:`~nanopos.sim.twin.StageTwin` for a fixed periodic reference, so the
number it returns (the RMS tracking error after ``iterations`` iterations) is the converged error
the changed design would reach on the twin.  The controller is the system's own (not retuned).

:func:`sweep` runs a grid of what-ifs (the Cartesian product of ``grid``) on a dask.distributed
cluster - a :class:`~dask.distributed.LocalCluster` by default, or an existing scheduler
(``scheduler="tcp://host:8786"``; its workers need nanopos installed and the system's files at
the same paths) - with an optional rich progress bar, and writes the results to one HDF5 file
atomically (:func:`nanopos.fileio.atomic_path`).  :func:`plot_sweep` draws them (a matplotlib
``Figure``, no pyplot).  Units: SI; frequencies in Hz; names end in their unit.

>>> from nanopos.sim.sweep import what_if, sweep
>>> r = what_if("examples/voice_coil_stage/stage.toml", {"axis.x.flexure.thickness": 0.6e-3})  # doctest: +SKIP
>>> r["final_rms_m"], r["phase_margin_deg"]                                                     # doctest: +SKIP
>>> res = sweep("stage.toml", {"axis.x.flexure.thickness": [0.4e-3, 0.5e-3, 0.6e-3],
...                            "axis.x.actuator.force_constant": [5.0, 7.5]}, out_h5="sweep.h5")  # doctest: +SKIP
"""

from __future__ import annotations

import datetime as _dt
import itertools
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from nanopos.errors import NanoposError, require
from nanopos.distributed import dask_client
from nanopos.progress import progress_bar
from nanopos.fileio import atomic_path, default_permissions, write_hdf5_guarded

FORMAT = "nanopos-sweep/1"
#: bounds of a sweep grid (keys, values per key, what-ifs in all)
MAX_KEYS = 4
MAX_VALUES_PER_KEY = 1000
MAX_POINTS = 5000
MAX_ITERATIONS = 500
MAX_PERIOD_SAMPLES = 200_000
LEARNING = ("zpetc", "phase-lead")
WAVEFORMS = ("sine", "triangle")
PLANTS = ("physics", "auto", "identified")
#: scalar results of :func:`what_if` stored as one dataset each
SCALARS = ("final_rms_m", "initial_rms_m", "best_rms_m", "predicted_rms_m", "criterion_max",
           "phase_margin_deg", "gain_margin_db", "crossover_hz", "first_mode_hz", "dc_gain_m_per_v",
           "peak_power_w", "mean_power_w", "peak_current_a", "iterations", "seconds", "cpu_seconds")
#: a run whose last RMS error exceeds this factor times its best is reported as diverged
DIVERGED_FACTOR = 3.0


# ----------------------------------------------------------------------------- the loop model
def loop_model(system, axis: int | str = 0, plant: str = "physics"):
    """(L(z), T(z)) of one axis: P by ZOH, C by Tustin, the system's computation delay, unity feedback.

    This is the loop the twin runs (:class:`~nanopos.sim.twin.StageTwin` applies
    ``loop.delay_samples``); :func:`nanopos.control.ilc.rig.system_loop` leaves the delay out.

    Parameters
    ----------
    system : System, bundled name or system file
        The stage.
    axis : int or str, default 0
        Axis index or name.
    plant : {"physics", "auto", "identified"}
        Which plant (see :func:`nanopos.plant.compose.axis_plant`); default ``"physics"``.

    Returns
    -------
    Ld : control.StateSpace or control.TransferFunction
        Sampled loop gain L(z) = P_zoh(z) C(z) (with the delay) [-], sample time 1/rate.
    T : control.StateSpace or control.TransferFunction
        Complementary sensitivity T(z) = L / (1 + L) [-].
    """
    from nanopos.control import analysis as CA
    from nanopos.plant import compose
    from nanopos.system import load_system
    import control

    s = load_system(system)
    P = compose.axis_plant(s, axis, plant)
    C = compose.controller(s, axis, form="ss")
    Ld = CA.sampled_loop(P, C, s.rate_hz, "tustin", int(s.loop["delay_samples"]))
    return Ld, control.feedback(Ld, 1)


def _first_mode_hz(s, axis) -> float:
    """Lowest natural frequency [Hz] of the axis' undamped suspension (M, K of compose.mechanics)."""
    from nanopos.plant import compose

    M, _, K, _, _ = compose.mechanics(s, axis)
    w2 = np.linalg.eigvals(np.linalg.solve(M, K)).real
    w2 = w2[w2 > 0]
    return float(np.sqrt(w2.min()) / (2 * np.pi)) if w2.size else 0.0


def _check_settings(iterations, frequency_hz, amplitude, learning, gain, lead_samples, q_order, q_cutoff_hz,
                    plant, fs=None) -> None:
    require(isinstance(iterations, (int, np.integer)) and not isinstance(iterations, bool)
            and 1 <= iterations <= MAX_ITERATIONS, f"iterations must be an integer in 1..{MAX_ITERATIONS}, "
                                                   f"got {iterations!r}")
    for name, v in (("frequency_hz", frequency_hz), ("gain", gain), ("q_cutoff_hz", q_cutoff_hz)):
        require(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0,
                f"{name} must be a positive number, got {v!r}")
    require(amplitude is None or (isinstance(amplitude, (int, float)) and math.isfinite(amplitude) and amplitude > 0),
            f"amplitude must be a positive number of metres (or None: half the stroke), got {amplitude!r}")
    require(learning in LEARNING, f"learning must be one of {', '.join(LEARNING)}, got {learning!r}")
    require(isinstance(lead_samples, (int, np.integer)) and 0 <= lead_samples <= 1000,
            f"lead_samples must be an integer in 0..1000, got {lead_samples!r}")
    require(isinstance(q_order, (int, np.integer)) and 1 <= q_order <= 20, f"q_order must be 1..20, got {q_order!r}")
    require(plant in PLANTS, f"plant must be one of {', '.join(PLANTS)}, got {plant!r}")
    if fs is not None:
        require(frequency_hz < fs / 2 and q_cutoff_hz < fs / 2,
                f"frequency_hz and q_cutoff_hz must lie below the Nyquist frequency {fs / 2:g} Hz")
        n = round(fs / frequency_hz)
        require(2 <= n <= MAX_PERIOD_SAMPLES, f"one reference period at {frequency_hz:g} Hz is {n} samples at "
                                              f"{fs:g} Hz; allowed 2..{MAX_PERIOD_SAMPLES}")


def reference_period(waveform: str, amplitude: float, n: int) -> np.ndarray:
    """One period of the what-if reference [m], ``n`` samples: a sine, or a triangle (all its
    harmonics, so that the converged error depends on the loop above the Q filter's cutoff).

    Parameters
    ----------
    waveform : {"sine", "triangle"}
        Shape; both start at 0 rising and peak at ``amplitude`` a quarter period in.
    amplitude : float
        Peak [m].
    n : int
        Samples per period.

    Returns
    -------
    numpy.ndarray, shape (n,)
        The period [m].

    Raises
    ------
    NanoposError
        If ``waveform`` is unknown.
    """
    require(waveform in WAVEFORMS, f"waveform must be one of {', '.join(WAVEFORMS)}, got {waveform!r}")
    ph = np.arange(n) / n
    if waveform == "sine":
        return amplitude * np.sin(2 * np.pi * ph)
    return amplitude * (1.0 - 4.0 * np.abs(((ph + 0.25) % 1.0) - 0.5))


class _RecordingRig:
    """The twin as an ILC rig that remembers the actuator-limit reports of its iterations."""

    def __init__(self, twin, axis: int):
        self.twin = twin
        self.fs = twin.fs
        self.axis = axis
        self.exceeded: list[str] = []
        self.peak_power = 0.0
        self.mean_power = 0.0
        self.peak_current = 0.0

    def run_iteration(self, reference, ilc_input):
        rec = self.twin.run_closed_loop(reference, ilc_input)
        lim = rec.limits
        for p in lim.get("exceeded", []):
            if p not in self.exceeded:
                self.exceeded.append(p)
        self.peak_power = max(self.peak_power, float(lim.get("peak_power_w", 0.0)))
        self.mean_power = max(self.mean_power, float(lim.get("run_mean_power_w", 0.0)))
        self.peak_current = max(self.peak_current, float(lim.get("peak_current_a", 0.0)))
        return rec.y


def what_if(system, overrides: Mapping[str, float] | None = None, *, axis: int | str = 0, iterations: int = 15,
            frequency_hz: float = 10.0, amplitude: float | None = None, waveform: str = "sine",
            learning: str = "zpetc",
            gain: float = 0.6, lead_samples: int = 3, q_order: int = 4, q_cutoff_hz: float = 150.0,
            seed: int = 0, noise: bool = True, plant: str = "physics", margins: bool = True) -> dict:
    """The converged ILC error on the twin of ``system`` with ``overrides`` applied.

    Parameters
    ----------
    system : System, bundled name or system file
        The stage; ``overrides`` (dotted keys -> SI values) are applied with ``with_values``.
    overrides : Mapping of str to float, optional
        Dotted keys -> values in the keys' SI units (e.g. ``{"axis.x.flexure.thickness":
        0.6e-3}``); None or empty: the system as it is.
    axis : int or str
        The axis that tracks the reference (others hold zero); default 0.
    iterations : int
        ILC iterations after one warm-up period (a fade-in period precedes it); 1..
        :data:`MAX_ITERATIONS`, default 15.
    frequency_hz, amplitude : float
        Sine reference [Hz, m]; one period per iteration (rounded to whole samples);
        ``amplitude`` None: half the system's stroke.  Defaults 10 Hz and None; the frequency
        must lie below Nyquist and give 2..:data:`MAX_PERIOD_SAMPLES` samples per period.
    waveform : "sine" | "triangle"
        Reference shape (:func:`reference_period`); a sine converges to the noise floor on most
        designs, a triangle's corners leave an error set by the loop above Q's cutoff.
    learning : "zpetc" | "phase-lead"
        L(z): ZPETC of the sampled closed loop of the *changed* design (gain λ = ``gain``), or
        λ z^γ (``gain``, ``lead_samples``).  Q: zero-phase Butterworth (``q_order``, ``q_cutoff_hz``).
    gain : float
        Learning gain λ [-], > 0 (default 0.6).
    lead_samples : int
        Phase lead γ [samples] of ``"phase-lead"``, 0..1000 (default 3).
    q_order : int
        Order of the Butterworth Q filter, 1..20 (default 4).
    q_cutoff_hz : float
        Cutoff of the Q filter [Hz], below Nyquist (default 150).
    seed, noise : int, bool
        The twin's noise streams: seed (default 0) and whether they are on (default True).
    plant : {"physics", "auto", "identified"}
        "physics" (default: a design what-if needs the plant composed from the physics),
        "auto" or "identified" (an identified model does not follow design changes).
    margins : bool
        Compute loop margins (about 0.1 s); default True.

    Returns
    -------
    dict
        ``status`` ("ok", "unstable", "diverged", "saturated", "error"), ``message``,
        ``final_rms_m`` (RMS error of the last iteration, the driven axis), ``initial_rms_m``
        (first iteration, no learning yet), ``best_rms_m``, ``predicted_rms_m`` (the model's
        converged error (1-Q)/(1-Q(1-LT)) e_0, Eq. 3.12), ``criterion_max`` (max |Q(1-LT)|,
        monotonic convergence below 1), ``rms_history_m``, ``phase_margin_deg``,
        ``gain_margin_db``, ``crossover_hz``, ``first_mode_hz``, ``dc_gain_m_per_v``,
        ``peak_power_w``, ``mean_power_w``, ``peak_current_a``, ``limits_exceeded`` (the twin's
        actuator-limit reports; the run is not stopped by them), ``iterations``, ``seconds``
        (wall) and ``cpu_seconds`` (this process).  "diverged": the last error is above
        :data:`DIVERGED_FACTOR` times the best one (or not finite).
        Bad inputs (unknown key, value out of range) raise :class:`NanoposError`; a design
        whose loop is unstable returns status "unstable".  Also ``overrides`` and ``system``
        (the system's name).

    Raises
    ------
    NanoposError
        If a key or value of ``overrides`` or a setting is refused (a value the physics
        refuses later gives status "error" instead).
    """
    import control

    from nanopos.control import analysis as CA
    from nanopos.control.ilc import analysis as IA
    from nanopos.control.ilc import filters as F
    from nanopos.control.ilc import update as U
    from nanopos.control.ilc.runner import IlcRun
    from nanopos.plant import compose
    from nanopos.sim.twin import StageTwin
    from nanopos.system import load_system

    t0, c0 = time.perf_counter(), time.process_time()
    overrides = dict(overrides or {})
    s = load_system(system)
    s = s.with_values(overrides) if overrides else s
    ax = s.axis(axis)
    j_ax = [a.name for a in s.axes].index(ax.name)
    fs = s.rate_hz
    _check_settings(iterations, frequency_hz, amplitude, learning, gain, lead_samples, q_order, q_cutoff_hz,
                    plant, fs)
    require(waveform in WAVEFORMS, f"waveform must be one of {', '.join(WAVEFORMS)}, got {waveform!r}")
    out: dict[str, Any] = {"overrides": overrides, "system": s.name, "status": "ok", "message": "",
                           "limits_exceeded": [], "rms_history_m": []}
    out.update({k: float("nan") for k in SCALARS})
    try:
        out["first_mode_hz"] = _first_mode_hz(s, j_ax)
        Ld, T = loop_model(s, j_ax, plant)
        out["dc_gain_m_per_v"] = float(np.real(control.dcgain(compose.axis_plant(s, j_ax, plant))))
        if not CA.is_closed_loop_stable(Ld):
            out["status"], out["message"] = "unstable", "the sampled feedback loop is unstable with these values"
            return _finish(out, t0, c0)
        if margins:
            grid = np.logspace(-1, np.log10(0.499 * fs), 6000)
            m = CA.loop_margins(Ld, grid)
            out.update(phase_margin_deg=m.phase_margin_deg, gain_margin_db=m.gain_margin_db,
                       crossover_hz=m.gain_crossover_hz)
        L = F.zpetc(T, gain) if learning == "zpetc" else F.phase_lead(gain, int(lead_samples), fs)
        Q = F.butterworth_q(int(q_order), q_cutoff_hz, fs)
        out["criterion_max"] = IA.convergence_criterion(T, L, Q, n=4000).max_value
        n = int(round(fs / frequency_hz))
        amp = 0.5 * s.limits["stroke"] if amplitude is None else float(amplitude)
        r1 = reference_period(waveform, amp, n)
        ref = r1 if s.n_axes == 1 else np.column_stack([r1 if k == j_ax else np.zeros(n) for k in range(s.n_axes)])
        twin = StageTwin(s, seed, plant=plant, noise=noise, on_limit="ignore")
        rig = _RecordingRig(twin, j_ax)
        # no early stop on a few rising iterations: at the noise floor the RMS error wanders
        res = IlcRun(rig, U.ClassicalIlc(L, Q), ref, int(iterations), warmup_iterations=1, fade_in=True,
                     diverge_after=None, keep_history=True).run()
        hist = [float(np.sqrt(np.mean(np.square(e if e.ndim == 1 else e[:, j_ax])))) for e in res.errors]
        e0 = res.errors[0] if res.errors[0].ndim == 1 else res.errors[0][:, j_ax]
        out["predicted_rms_m"] = float(np.sqrt(np.mean(IA.converged_error(e0, T, L, Q) ** 2)))
        out.update(rms_history_m=hist, final_rms_m=hist[-1], initial_rms_m=hist[0], best_rms_m=min(hist),
                   iterations=len(hist), peak_power_w=rig.peak_power, mean_power_w=rig.mean_power,
                   peak_current_a=rig.peak_current, limits_exceeded=list(rig.exceeded))
        if not res.completed:
            out["status"], out["message"] = res.stop_reason, res.message
        elif not np.isfinite(hist[-1]) or hist[-1] > DIVERGED_FACTOR * min(hist):
            out["status"] = "diverged"
            out["message"] = (f"the RMS error rose from its best {min(hist):.3g} m to {hist[-1]:.3g} m; "
                              f"max|Q(1-LT)| = {out['criterion_max']:.3g}")
    except NanoposError as exc:              # valid values the physics refuses (e.g. beyond the BCM range)
        out["status"], out["message"] = "error", str(exc)
    return _finish(out, t0, c0)


def _finish(out: dict, t0: float, c0: float) -> dict:
    out["seconds"] = time.perf_counter() - t0
    out["cpu_seconds"] = time.process_time() - c0
    return out


# ----------------------------------------------------------------------------- sweeps
@dataclass
class SweepResult:
    """Results of :func:`sweep`: one row per what-if (``values[i]`` are the ``keys``' values).

    Attributes
    ----------
    keys : list of str
        The swept dotted keys, in grid order.
    grid : dict of str to list of float
        The values of each key (SI units of the key).
    values : numpy.ndarray, shape (P, k)
        The keys' values of each of the P what-ifs (k keys).
    results : list of dict
        The :func:`what_if` result of each what-if, in the order of ``values``.
    system : str
        Name of the system.
    settings : dict
        The what-if settings passed to :func:`sweep` and ``system_path``.
    wall_s : float
        Wall time of the sweep [s].
    workers : int
        Number of dask workers (0: run in this process).
    path : Path or None
        The results file; None if not written.
    """

    keys: list[str]
    grid: dict[str, list[float]]
    values: np.ndarray                  # (P, k)
    results: list[dict]
    system: str
    settings: dict = field(default_factory=dict)
    wall_s: float = 0.0
    workers: int = 0
    path: Path | None = None

    def array(self, name: str) -> np.ndarray:
        """One scalar result of every what-if as an array (P,) (NaN where not computed)."""
        require(name in SCALARS, f"unknown result '{name}'; known: {', '.join(SCALARS)}")
        return np.array([float(r.get(name, np.nan)) for r in self.results])

    @property
    def status(self) -> list[str]:
        return [str(r.get("status", "")) for r in self.results]

    def best(self, name: str = "final_rms_m") -> dict:
        """The what-if with the smallest ``name`` among those with status "ok"."""
        a = self.array(name)
        ok = np.array([s == "ok" for s in self.status]) & np.isfinite(a)
        require(bool(ok.any()), "no what-if of this sweep finished with status 'ok'")
        i = int(np.nanargmin(np.where(ok, a, np.nan)))
        return self.results[i]


def _check_grid(grid) -> tuple[list[str], list[list[float]]]:
    require(isinstance(grid, Mapping) and len(grid) >= 1,
            "grid must be a non-empty dict of dotted key -> list of values, e.g. "
            "{'axis.x.flexure.thickness': [0.4e-3, 0.5e-3]}")
    require(len(grid) <= MAX_KEYS, f"a sweep grid takes at most {MAX_KEYS} keys, got {len(grid)}")
    keys, lists = [], []
    total = 1
    for k, vals in grid.items():
        require(isinstance(k, str) and k.count(".") >= 1, f"grid key must be a dotted system key, got {k!r}")
        require(isinstance(vals, (list, tuple, np.ndarray)) and 1 <= len(vals) <= MAX_VALUES_PER_KEY,
                f"grid[{k!r}] must be a list of 1..{MAX_VALUES_PER_KEY} numbers, got "
                f"{type(vals).__name__} of {len(vals) if hasattr(vals, '__len__') else '?'}")
        vv = []
        for v in vals:
            require(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
                    and math.isfinite(float(v)), f"grid[{k!r}] must hold finite numbers, got {v!r}")
            vv.append(float(v))
        keys.append(k)
        lists.append(vv)
        total *= len(vv)
    require(total <= MAX_POINTS, f"the grid has {total} what-ifs; at most {MAX_POINTS} per sweep "
                                 "(split it, or use fewer values)")
    return keys, lists


def _resolve_system(system):
    from nanopos.system import System, load_system

    if isinstance(system, System):
        return system
    s = str(system)
    if Path(s).suffix:                 # a file: absolute paths so workers find its mechanism/model files
        return load_system(Path(s).resolve())
    return load_system(s)


def sweep(system, grid: Mapping[str, Sequence[float]], *, scheduler: str | None = None, workers: int = 2,
          out_h5: str | Path | None = None, overwrite: bool = False, progress: bool = False, client=None,
          connect_timeout: str = "10s", **what_if_kw) -> SweepResult:
    """Run the what-ifs of the Cartesian product of ``grid`` on dask.distributed.

    ``grid``: dotted key -> values (SI), at most :data:`MAX_KEYS` keys and :data:`MAX_POINTS`
    what-ifs; every combination is validated against the system before anything runs.
    ``workers``: local cluster size (one thread per worker process); ``0`` runs in this process
    without dask.  ``scheduler``: address of an existing dask scheduler instead.  ``client``: an
    existing :class:`dask.distributed.Client` (not closed here).  ``out_h5``: results file
    (``.h5``/``.hdf5``, written atomically; an existing one is refused unless ``overwrite``).
    ``progress``: a rich progress bar.  ``what_if_kw``: passed to :func:`what_if`.

    Parameters
    ----------
    system : System, bundled name or system file
        The stage (a file is resolved to an absolute path so that workers find its files).
    grid : Mapping of str to sequence of float
        Dotted key -> 1..:data:`MAX_VALUES_PER_KEY` finite values (SI units of the key).
    scheduler : str or None, default None
        Address of an existing dask scheduler.
    workers : int, default 2
        Local cluster size, 0..256; 0 runs in this process without dask.
    out_h5 : str or Path or None, default None
        Results file (``.h5``/``.hdf5``); None: not written.
    overwrite : bool, default False
        Replace an existing ``out_h5``.
    progress : bool, default False
        Show a rich progress bar.
    client : dask.distributed.Client, optional
        An existing client (not closed here).
    connect_timeout : str, default "10s"
        Timeout for connecting to ``scheduler``.
    **what_if_kw
        Settings of :func:`what_if` (``axis``, ``iterations``, ``frequency_hz``, ``amplitude``,
        ``waveform``, ``learning``, ``gain``, ``lead_samples``, ``q_order``, ``q_cutoff_hz``,
        ``seed``, ``noise``, ``plant``, ``margins``).

    Returns
    -------
    SweepResult
        One row per what-if; a failed what-if is a row with status "error".

    Raises
    ------
    NanoposError
        If the grid, a combination of values, a setting, ``workers`` or ``out_h5`` is refused,
        or the scheduler cannot be reached.
    """
    keys, lists = _check_grid(grid)
    require(isinstance(workers, (int, np.integer)) and 0 <= workers <= 256,
            f"workers must be an integer in 0..256, got {workers!r}")
    if out_h5 is not None:
        out_h5 = Path(out_h5)
        require(out_h5.suffix in (".h5", ".hdf5"), f"results file must end in .h5 or .hdf5, got '{out_h5.name}'")
        require(not out_h5.is_dir(), f"{out_h5} is a folder; give a results file name ending in .h5")
        require(overwrite or not out_h5.exists(), f"{out_h5} exists; pass overwrite=True (--force) to replace it")
    unknown = set(what_if_kw) - {"axis", "iterations", "frequency_hz", "amplitude", "waveform", "learning", "gain",
                                 "lead_samples", "q_order", "q_cutoff_hz", "seed", "noise", "plant", "margins"}
    require(not unknown, f"unknown what-if setting(s) {', '.join(sorted(unknown))}")
    s = _resolve_system(system)
    combos = [dict(zip(keys, c)) for c in itertools.product(*lists)]
    for c in combos:                       # one-line error naming the bad key/value, before any work
        s.with_values(c)
    d = {"iterations": 15, "frequency_hz": 10.0, "amplitude": None, "learning": "zpetc", "gain": 0.6,
         "lead_samples": 3, "q_order": 4, "q_cutoff_hz": 150.0, "plant": "physics"}
    d.update({k: v for k, v in what_if_kw.items() if k in d})
    _check_settings(d["iterations"], d["frequency_hz"], d["amplitude"], d["learning"], d["gain"],
                    d["lead_samples"], d["q_order"], d["q_cutoff_hz"], d["plant"], s.rate_hz)
    require(what_if_kw.get("waveform", "sine") in WAVEFORMS,
            f"waveform must be one of {', '.join(WAVEFORMS)}, got {what_if_kw.get('waveform')!r}")
    t0 = time.perf_counter()
    with progress_bar("what-ifs", len(combos), progress) as advance:
        if workers == 0 and scheduler is None and client is None:
            results = []
            for c in combos:
                results.append(_safe_what_if(s, c, what_if_kw))
                advance()
            n_workers = 0
        else:
            results, n_workers = _run_dask(s, combos, what_if_kw, workers, scheduler, client, advance,
                                           connect_timeout)
    res = SweepResult(keys, {k: v for k, v in zip(keys, lists)}, np.array([[c[k] for k in keys] for c in combos]),
                      results, s.name, {k: v for k, v in what_if_kw.items()}, time.perf_counter() - t0, n_workers,
                      out_h5)
    res.settings["system_path"] = s.path
    if out_h5 is not None:
        save_sweep(res, out_h5)
    return res


def _safe_what_if(s, combo, kw) -> dict:
    """what_if that reports failures as a result row instead of raising (one bad point keeps the sweep)."""
    try:
        return what_if(s, combo, **kw)
    except Exception as exc:  # noqa: BLE001 - recorded per what-if
        out = {"overrides": dict(combo), "system": s.name, "status": "error",
               "message": f"{type(exc).__name__}: {exc}", "limits_exceeded": [], "rms_history_m": []}
        out.update({k: float("nan") for k in SCALARS})
        return out


def _run_dask(s, combos, kw, workers, scheduler, client, advance, connect_timeout):
    from dask.distributed import as_completed

    with dask_client(scheduler, workers, True, client, connect_timeout) as client:
        n_workers = len(client.scheduler_info().get("workers", {}))
        sfut = client.scatter(s, broadcast=True)
        futs = [client.submit(_safe_what_if, sfut, c, kw, pure=False) for c in combos]
        index = {f.key: j for j, f in enumerate(futs)}
        results: list[dict | None] = [None] * len(futs)
        for f in as_completed(futs):
            j = index[f.key]
            try:
                results[j] = f.result()
            except Exception as exc:  # noqa: BLE001 - a worker lost, a pickling error ...
                results[j] = {"overrides": combos[j], "system": s.name, "status": "error",
                              "message": f"{type(exc).__name__}: {exc}", "limits_exceeded": [],
                              "rms_history_m": [], **{k: float("nan") for k in SCALARS}}
            advance()
        return results, n_workers


# ----------------------------------------------------------------------------- files
def save_sweep(res: SweepResult, path: str | Path) -> Path:
    """Write a :class:`SweepResult` to HDF5 atomically (temporary file beside it, then rename).

    An existing file at ``path`` is replaced.

    Parameters
    ----------
    res : SweepResult
        The results.
    path : str or Path
        The HDF5 file.

    Returns
    -------
    Path
        ``path``.
    """
    import h5py

    path = Path(path)
    n_it = max([len(r.get("rms_history_m", [])) for r in res.results] + [1])
    hist = np.full((len(res.results), n_it), np.nan)
    for i, r in enumerate(res.results):
        h = r.get("rms_history_m", [])
        hist[i, :len(h)] = h

    def fill(h) -> None:
        h.attrs["format"] = FORMAT
        h.attrs["system"] = res.system
        h.attrs["keys"] = json.dumps(res.keys)
        h.attrs["grid"] = json.dumps(res.grid)
        h.attrs["settings"] = json.dumps(res.settings, default=str)
        h.attrs["wall_s"] = float(res.wall_s)
        h.attrs["workers"] = int(res.workers)
        h.attrs["created"] = _dt.datetime.now(_dt.timezone.utc).isoformat()
        h.create_dataset("values", data=np.asarray(res.values, float).reshape(len(res.results), len(res.keys)))
        for name in SCALARS:
            h.create_dataset(name, data=res.array(name))
        h.create_dataset("rms_history_m", data=hist)
        st = h5py.string_dtype()
        h.create_dataset("status", data=np.array(res.status, dtype=object), dtype=st)
        h.create_dataset("message", data=np.array([str(r.get("message", "")) for r in res.results],
                                                  dtype=object), dtype=st)
        h.create_dataset("limits_exceeded", data=np.array(["; ".join(r.get("limits_exceeded", []))
                                                           for r in res.results], dtype=object), dtype=st)

    with atomic_path(path, overwrite=True) as tmp:
        write_hdf5_guarded(tmp, fill)
        default_permissions(tmp)
    return path


def load_sweep(path: str | Path) -> SweepResult:
    """Reopen a results file written by :func:`sweep`."""
    import h5py

    p = Path(path)
    require(p.is_file(), f"no such sweep results file: {p}")
    try:
        with h5py.File(p, "r") as h:
            require(h.attrs.get("format") == FORMAT, f"{p} is not a nanopos sweep results file ({FORMAT})")
            keys = json.loads(h.attrs["keys"])
            values = h["values"][()]
            cols = {name: h[name][()] for name in SCALARS}
            hist = h["rms_history_m"][()]
            dec = lambda a: [x.decode() if isinstance(x, bytes) else str(x) for x in a]  # noqa: E731
            status, msg, lim = dec(h["status"][()]), dec(h["message"][()]), dec(h["limits_exceeded"][()])
            results = []
            for i in range(values.shape[0]):
                r = {"overrides": dict(zip(keys, map(float, values[i]))), "system": str(h.attrs["system"]),
                     "status": status[i], "message": msg[i],
                     "limits_exceeded": [x for x in lim[i].split("; ") if x],
                     "rms_history_m": [float(x) for x in hist[i] if np.isfinite(x)]}
                r.update({name: float(cols[name][i]) for name in SCALARS})
                results.append(r)
            return SweepResult(keys, json.loads(h.attrs["grid"]), values, results, str(h.attrs["system"]),
                               json.loads(h.attrs["settings"]), float(h.attrs["wall_s"]), int(h.attrs["workers"]), p)
    except OSError as exc:
        raise NanoposError(f"{p}: cannot read HDF5 ({exc})") from None
    except (KeyError, ValueError) as exc:
        raise NanoposError(f"{p}: damaged sweep results file ({exc})") from None


# ----------------------------------------------------------------------------- figure
def plot_sweep(result: SweepResult, metric: str = "final_rms_m"):
    """Figure of a sweep: ``metric`` (top, log scale) and the phase margin (bottom) versus the
    first grid key, one line per combination of the other keys; failed what-ifs marked x.

    Parameters
    ----------
    result : SweepResult
        The sweep.
    metric : str, default "final_rms_m"
        One of :data:`SCALARS`.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (no pyplot).

    Raises
    ------
    NanoposError
        If ``result`` is not a SweepResult or ``metric`` is unknown.
    """
    from matplotlib.figure import Figure

    require(isinstance(result, SweepResult), f"plot_sweep needs a SweepResult, got {type(result).__name__}")
    y = result.array(metric)
    pm = result.array("phase_margin_deg")
    ok = np.array([s == "ok" for s in result.status])
    x = result.values[:, 0]
    others = [tuple(r) for r in result.values[:, 1:]]
    fig = Figure(figsize=(6.4, 5.6), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for combo in dict.fromkeys(others):
        m = np.array([o == combo for o in others])
        lab = ", ".join(f"{k.split('.')[-1]} = {v:g}" for k, v in zip(result.keys[1:], combo)) or None
        order = np.argsort(x[m])
        xs, ys, ps, oks = x[m][order], y[m][order], pm[m][order], ok[m][order]
        line, = ax1.plot(xs, np.where(oks, ys, np.nan), "o-", ms=3, label=lab)
        ax2.plot(xs, np.where(np.isfinite(ps), ps, np.nan), "o-", ms=3, color=line.get_color())
        bad = ~oks & np.isfinite(ys)
        if bad.any():
            ax1.plot(xs[bad], ys[bad], "x", color=line.get_color())
    ax1.set_yscale("log")
    unit = "m" if metric.endswith("_m") else ""
    ax1.set_ylabel(f"{metric} [{unit}]" if unit else metric)
    ax1.set_title(f"{result.system}: what-ifs on the twin ({len(result.results)} points)")
    ax1.grid(True, which="both", alpha=0.3)
    if any(l.get_label() and not l.get_label().startswith("_") for l in ax1.get_lines()):
        ax1.legend(fontsize=8)
    ax2.set_ylabel("phase margin [deg]")
    ax2.set_xlabel(result.keys[0])
    ax2.grid(True, alpha=0.3)
    return fig
