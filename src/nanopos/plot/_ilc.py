"""An ILC run: RMS error per iteration, the error before and after learning, and their spectra;
ILC runs against the actuator limits (:func:`ilc_limits`); the convergence criterion
|Q(1 - LT)| against frequency and its Nyquist plot (:func:`ilc_criterion`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from nanopos.errors import NanoposError

__all__ = ["ilc_run", "ilc_history", "ilc_limits", "ilc_criterion"]


def ilc_history(history, fs_hz: float | None = None) -> dict:
    """The arrays :func:`ilc_run` draws, from any of the forms it accepts.

    Parameters
    ----------
    history : str, Path, dict, IlcResult or object
        An ILC log path (:class:`~nanopos.control.ilc.runner.IlcRun` with ``log=``), the dict of
        :func:`~nanopos.control.ilc.runner.read_log`, an
        :class:`~nanopos.control.ilc.runner.IlcResult`, or any object with ``rms_error`` [m] and
        ``first_error``, ``last_error`` [m] (one trial each).
    fs_hz : float, optional
        Sample rate [Hz]; default the log's ``fs_hz`` (or ``fs`` of the object), else 10 kHz.

    Returns
    -------
    dict
        ``rms`` (K,) [m], ``first`` (N,) or (N, k) [m] or None when the first trial was not
        kept, ``last`` [m], ``fs_hz`` [Hz].
    """
    if isinstance(history, (str, Path)):
        from nanopos.control.ilc.runner import read_log

        history = read_log(history)
    if isinstance(history, dict):
        e = np.asarray(history["e"], float)
        if e.shape[0] == 0:
            raise NanoposError("the ILC log holds no iteration yet")
        fs = fs_hz or float(history.get("attrs", {}).get("fs_hz", 10_000.0))
        return {"rms": np.asarray(history["rms_error"], float), "first": e[0], "last": e[-1], "fs_hz": fs}
    rms = np.asarray(getattr(history, "rms_error"), float)
    if hasattr(history, "first_error"):
        first = np.asarray(history.first_error, float)
    else:                                   # an IlcResult: the first trial only with keep_history
        kept = getattr(history, "errors", None) or []
        first = np.asarray(kept[0], float) if kept else None
    fs = fs_hz or float(getattr(history, "fs", None) or getattr(history, "fs_hz", None) or 10_000.0)
    return {"rms": rms, "first": first, "last": np.asarray(history.last_error, float), "fs_hz": fs}


def _psd(x: np.ndarray, fs: float):
    from scipy.signal import welch

    return welch(x, fs=fs, nperseg=min(len(x), 4096))


def ilc_run(history, fs_hz: float | None = None, *, axis: int | None = None, iterations: int | None = None,
            title: str = "") -> Figure:
    """RMS error per iteration [nm], the error before/after learning [nm] and its PSD [nm²/Hz].

    Parameters
    ----------
    history : str, Path, dict, IlcResult or object
        The run (see :func:`ilc_history`): a log path, :func:`~nanopos.control.ilc.runner.read_log`'s
        dict, an ``IlcResult`` (its first trial is drawn if it was run with ``keep_history``)
        or an object with ``rms_error``, ``first_error`` and ``last_error`` [m].
    fs_hz : float, optional
        Sample rate [Hz] (default: the log's, else 10 kHz).
    axis : int, optional
        For a two-axis run, the axis (0: X, 1: Y) whose error is drawn; default both.
    iterations : int, optional
        The iteration number shown for the last error (default: the number of RMS values - 1).
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        Three axes side by side (constrained layout, so the middle panel's symlog tick labels
        keep clear of the right panel's label): RMS tracking error per iteration [nm], the
        error over one trial [nm] vs time [s], and the error PSD [nm²/Hz] vs frequency [Hz].
    """
    h = ilc_history(history, fs_hz)
    rms, first, last, fs = h["rms"], h["first"], h["last"], h["fs_hz"]
    n_iter = len(rms) - 1 if iterations is None else int(iterations)
    names = ["X", "Y"] if last.ndim == 2 and last.shape[1] == 2 else [f"axis {j}" for j in range(last.shape[-1])]

    def columns(e):
        if e is None:
            return []
        if e.ndim == 1:
            return [("", e)]
        if axis is not None:
            return [(names[axis], e[:, axis])]
        return [(names[j], e[:, j]) for j in range(e.shape[1])]

    which = "" if last.ndim == 1 else (f"{names[axis]} " if axis is not None else "")
    fig = Figure(figsize=(12, 4), layout="constrained")
    a1, a2, a3 = fig.subplots(1, 3)
    a1.semilogy(np.arange(len(rms)), rms * 1e9, "o-", ms=2.5, lw=1.0)
    a1.set_xlabel("iteration [-]")
    a1.set_ylabel("RMS tracking error" + (" (X and Y)" if last.ndim == 2 and last.shape[1] == 2 else "") + " [nm]")
    t = np.arange(last.shape[0]) / fs
    curves = [(f"feedback only{' ' + n if n else ''}", e) for n, e in columns(first)]
    curves += [(f"iteration {n_iter}{' ' + n if n else ''}", e) for n, e in columns(last)]
    for lab, e in curves:
        a2.plot(t, e * 1e9, lw=0.8, label=lab)
    a2.set_yscale("symlog", linthresh=20)
    a2.set_xlabel("time [s]")
    a2.set_ylabel(f"{which}tracking error [nm]")
    a2.legend(fontsize=7)
    for lab, e in curves:
        f, p = _psd(np.tile(e, 2), fs)           # one period, made periodic for the estimate
        a3.loglog(f[1:], p[1:] * 1e18, lw=0.8, label=lab)
    a3.set_xlabel("frequency [Hz]")
    a3.set_ylabel(f"{which}error PSD [nm²/Hz]")
    a3.legend(fontsize=7)
    if first is None:
        a2.set_title("first trial not kept (log the run, or keep_history=True)", fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


def ilc_limits(runs: dict, traces: dict, limits: dict, fs_hz: float, *, tripped: dict | None = None,
               tripped_label: str = "", run_label: str = "every record", title: str = "") -> Figure:
    """ILC runs against the actuator limits: RMS error per iteration with each run's first trip, the
    peak command of every record, and one run's command and current against their limits.

    Parameters
    ----------
    runs : dict
        ``{label: {"rms_m": [...] [m], "trip_iteration": int or None, "peak_command_v": [...] [V]}}``:
        RMS error per iteration, solid up to the trip (marked x) and dashed after it (the run went on
        past the limit); optional ``peak_command_v``: max |command| of every record, in run order.
    traces : dict
        ``{"command_v": (K, N) [V], "current_a": (K, N) [A]}``: every record of the run whose signals
        are drawn (one period each).
    limits : dict
        ``command_v`` [V] (drawn ±, dashed), optional ``dac_v`` [V] (±, dotted) and ``current_a`` [A] (±).
    fs_hz : float
        Sample rate [Hz] (time axis of the traces).
    tripped : dict, optional
        ``{"command_v": (N,), "current_a": (N,)}`` of a record outside a limit, drawn in red for contrast.
    tripped_label, run_label, title : str
        Legend labels of the tripped record and of the traced run; figure title.

    Returns
    -------
    matplotlib.figure.Figure
        2 x 2 axes: RMS tracking error [nm] vs iteration [-]; peak |command| [V] vs record [-];
        command [V] and coil current [A] vs time within the period [ms].
    """
    fig = Figure(figsize=(12, 8), layout="constrained")
    (a1, a2), (a3, a4) = fig.subplots(2, 2)
    for k, (lab, r) in enumerate(runs.items()):
        rms = np.asarray(r["rms_m"], float) * 1e9
        j = r.get("trip_iteration")
        it = np.arange(rms.size)
        col = f"C{k}"
        if j is None:
            a1.semilogy(it, rms, "o-", ms=2.5, lw=1.1, color=col, label=f"{lab}: within limits")
        else:
            a1.semilogy(it[: j + 1], rms[: j + 1], "o-", ms=2.5, lw=1.1, color=col,
                        label=f"{lab}: exceeds a limit at iteration {j}")
            a1.semilogy(it[j:], rms[j:], "o--", ms=2.0, lw=0.8, color=col, alpha=0.6)
            a1.plot([j], [rms[j]], "x", ms=9, mew=2, color=col)
        if r.get("peak_command_v") is not None:
            pk = np.asarray(r["peak_command_v"], float)
            a2.plot(np.arange(pk.size), pk, ".-", ms=3, lw=0.7, color=col, label=lab)
    a1.set_xlabel("iteration [-]")
    a1.set_ylabel("RMS tracking error [nm]")
    a1.grid(True, which="both", alpha=0.3)
    a1.legend(fontsize=7)
    a2.set_xlabel("record (every twin period, in run order) [-]")
    a2.set_ylabel("peak |command| [V]")
    a2.grid(True, alpha=0.3)
    for ax, key, unit, name in ((a3, "command_v", "V", "command"), (a4, "current_a", "A", "coil current")):
        x = np.atleast_2d(np.asarray(traces[key], float))
        t = np.arange(x.shape[1]) / fs_hz * 1e3
        if tripped is not None:
            ax.plot(np.arange(len(tripped[key])) / fs_hz * 1e3, tripped[key], color="C3", lw=0.8,
                    label=tripped_label or "record outside a limit")
        for k, row in enumerate(x):
            ax.plot(t, row, color="C2", lw=0.5, alpha=0.35, label=f"{run_label} ({x.shape[0]})" if k == 0 else None)
        ax.set_xlabel("time in the period [ms]")
        ax.set_ylabel(f"{name} [{unit}]")
    for ax, key, unit in ((a2, "command_v", "V"), (a3, "command_v", "V"), (a4, "current_a", "A")):
        b = limits.get(key)
        if b is not None:
            ax.axhline(b, color="k", ls="--", lw=1, label=f"limit {'' if ax is a2 else '±'}{b:.3g} {unit}")
            if ax is not a2:
                ax.axhline(-b, color="k", ls="--", lw=1)
        if key == "command_v" and limits.get("dac_v") is not None:
            d = limits["dac_v"]
            ax.axhline(d, color="k", ls=":", lw=1, label=f"DAC range {'' if ax is a2 else '±'}{d:g} V")
            if ax is not a2:
                ax.axhline(-d, color="k", ls=":", lw=1)
        ax.legend(fontsize=7, loc="lower left" if ax is not a2 else "best")
    if title:
        fig.suptitle(title)
    return fig


def ilc_criterion(criterion, *, nyquist: bool = True, title: str = "") -> Figure:
    """The monotonic-convergence criterion |Q(1 - LT)| (Eq. 3.10) against frequency, with the bound 1
    and the maximum marked, and (``nyquist``) the Nyquist plot of Q(1 - LT) with the unit circle.

    Parameters
    ----------
    criterion : Convergence or dict
        A :class:`~nanopos.control.ilc.analysis.Convergence` (of
        :func:`~nanopos.control.ilc.analysis.convergence_criterion`), or ``{label: Convergence}``
        for several learning filters / loops on the same axes.  Any object with ``f_hz`` [Hz] and
        complex ``values`` (Q(1 - LT) on that grid) will do.
    nyquist : bool
        Add the Nyquist plot of Q(1 - LT) [-] with the unit circle (default True).
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        |Q(1 - LT)| [-] vs frequency [Hz] (log axis): one curve per criterion (gid ``criterion``), the
        bound 1 (gid ``bound``), each maximum marked (gid ``max``) and the lowest frequency where the
        curve exceeds 1 (gid ``exit``, where it does); with ``nyquist`` a second axis: Im vs Re of
        Q(1 - LT) [-] with the unit circle (gid ``unit-circle``).
    """
    items = criterion.items() if isinstance(criterion, dict) else [("", criterion)]
    fig = Figure(figsize=(10, 4.4) if nyquist else (6, 4.4), layout="constrained")
    axes = fig.subplots(1, 2 if nyquist else 1, squeeze=False)[0]
    am = axes[0]
    for k, (lab, c) in enumerate(items):
        f = np.asarray(c.f_hz, float)
        v = np.asarray(c.values, complex)
        if f.shape != v.shape or f.size == 0:
            raise NanoposError(f"ilc_criterion: frequencies and values differ in shape ({f.shape} vs {v.shape}) "
                               "or are empty")
        mag = np.abs(v)
        i = int(np.argmax(mag))
        col = f"C{k}"
        name = f"{lab}: " if lab else ""
        am.semilogx(f, mag, color=col, lw=1.2, gid="criterion", label=f"{name}|Q(1-LT)|")
        am.plot([f[i]], [mag[i]], "o", ms=5, color=col, gid="max",
                label=f"{name}max {mag[i]:.3f} at {f[i]:.1f} Hz")
        above = np.nonzero(mag > 1.0)[0]
        if above.size:
            exit_hz = getattr(c, "exit_hz", None) or float(f[above[0]])
            am.axvline(exit_hz, color=col, ls=":", lw=0.9, gid="exit", label=f"{name}> 1 from {exit_hz:.1f} Hz")
        if nyquist:
            axes[1].plot(v.real, v.imag, color=col, lw=1.2, gid="criterion", label=lab or None)
            axes[1].plot([v[i].real], [v[i].imag], "o", ms=5, color=col, gid="max")
    am.axhline(1.0, color="k", ls="--", lw=1, gid="bound", label="bound 1 (Eq. 3.10)")
    am.set_xlabel("frequency [Hz]")
    am.set_ylabel("|Q(1-LT)| [-]")
    am.grid(True, which="both", alpha=0.3)
    am.legend(fontsize=7)
    if nyquist:
        an = axes[1]
        th = np.linspace(0, 2 * np.pi, 400)
        an.plot(np.cos(th), np.sin(th), "k:", lw=1, gid="unit-circle", label="unit circle")
        an.set_aspect("equal", adjustable="datalim")
        an.set_xlabel("Re Q(1-LT) [-]")
        an.set_ylabel("Im Q(1-LT) [-]")
        an.grid(True, alpha=0.3)
        an.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    return fig
