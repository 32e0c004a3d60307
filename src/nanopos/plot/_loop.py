"""Figures of a feedback loop: Bode of L with its margins, Nyquist near -1, |S| and |T|; MIMO loops."""

from __future__ import annotations

import control
import numpy as np
from matplotlib.figure import Figure

from nanopos.control import analysis as an
from nanopos.control import frf_loop as fl
from nanopos.errors import NanoposError
from nanopos.identify.frf import FRF

__all__ = ["loop", "loop_response", "mimo", "loop_phase_deg"]


def _model_parts(P, C, fs_hz: float | None):
    """P and C as the loop runs them: at ``fs_hz`` P by ZOH and C by Tustin (as
    :func:`~nanopos.control.shaping.sampled_or_continuous_loop`); already discrete ones as given."""
    if fs_hz is None:
        return P, C
    dt = 1.0 / fs_hz
    Pd = P if control.isdtime(P, strict=True) else control.sample_system(an.conditioned_ss(P), dt, "zoh")
    Cd = C if control.isdtime(C, strict=True) else control.sample_system(an.conditioned_ss(C), dt, "tustin")
    return Pd, Cd


#: widest phase-axis span [deg]; beyond it the axis frames the lines where |L| >= 0.1
MAX_PHASE_SPAN_DEG = 1080.0


def loop_phase_deg(L: np.ndarray) -> tuple[np.ndarray, tuple[float, float]]:
    """Phase of a loop response for a Bode plot: continuous, and the axis range to show it.

    The phase is unwrapped from the lowest frequency upwards (no jump of more than 180 deg
    between neighbouring points, so no line across the panel at a ±180 deg wrap) and put on
    the branch where its first value lies in (-270, 90] deg: an integrator starts at -90, a
    double integrator at -180, a loop with gain at DC at 0.  A delay near the Nyquist
    frequency then runs on below -360 deg, continuously.

    Parameters
    ----------
    L : numpy.ndarray
        Complex loop response [-] at increasing frequencies.

    Returns
    -------
    phase_deg : numpy.ndarray
        The unwrapped phase [deg] (NaN where L is not finite or zero).
    ylim : tuple of float
        Axis range [deg]: the phase's extent widened to multiples of 90 deg; where it spans more
        than :data:`MAX_PHASE_SPAN_DEG` (noise far from crossover), the extent over the lines with
        |L| >= 0.1, at most that span.
    """
    L = np.asarray(L, complex)
    ok = np.isfinite(L) & (L != 0)
    ph = np.full(L.shape, np.nan)
    if not ok.any():
        return ph, (-360.0, 0.0)
    p = np.degrees(np.unwrap(np.angle(L[ok])))
    p -= 360.0 * np.ceil((p[0] - 90.0) / 360.0)          # first value into (-270, 90]
    ph[ok] = p
    view = p
    if np.ptp(p) > MAX_PHASE_SPAN_DEG:    # noisy lines far below crossover random-walk the unwrapped phase:
        near = np.abs(L[ok]) >= 0.1       # frame the lines where the loop matters (|L| >= -20 dB)
        view = p[near] if near.any() else p
        if np.ptp(view) > MAX_PHASE_SPAN_DEG:
            view = np.clip(view, view[0] - MAX_PHASE_SPAN_DEG + 180.0, view[0] + 180.0)
    lo, hi = 90.0 * np.floor(view.min() / 90.0), 90.0 * np.ceil(view.max() / 90.0)
    return ph, (float(lo), float(hi if hi > lo else lo + 90.0))


def loop_response(system, fs_hz: float | None = None, delay_samples: float = 0.0,
                  f_hz: np.ndarray | None = None):
    """What :func:`loop` draws: frequencies, L, its margins and the FRF extras.

    Parameters
    ----------
    system : FrfLoop, LTI, numpy.ndarray or tuple
        The loop (see :func:`loop`).
    fs_hz : float, optional
        Loop rate [Hz] for a ``(P, C)`` pair (``None``: continuous, or the rate of a discrete P or C).
    delay_samples : float
        Implementation delay [samples] of a ``(P, C)`` pair.
    f_hz : numpy.ndarray, optional
        Frequencies [Hz]: required for a response array, a grid for an LTI loop (default: a
        4000-point grid around its features).

    Returns
    -------
    dict
        ``f_hz`` [Hz], ``L`` [-], ``margins`` (:class:`~nanopos.control.analysis.LoopMargins`),
        ``radius`` (confidence radius of L on FRF data, or None), ``plant`` and ``controller``
        (P [m/V] and C [V/m] where the loop was given as its parts: FRF data or a ``(P, C)``
        pair, sampled as the loop runs them; None for a loop L given whole).
    """
    if isinstance(system, tuple):
        if len(system) != 2:
            raise NanoposError(f"a loop as a tuple is (P, C); got {len(system)} items")
        P, C = system
        if isinstance(P, (fl.FrfData, FRF)):
            system = fl.frf_loop(P, C, fs_hz, delay_samples)
        else:
            from nanopos.control.shaping import sampled_or_continuous_loop

            L = sampled_or_continuous_loop(P, C, fs_hz, delay_samples)
            f = an.default_grid(L, 4000) if f_hz is None else np.asarray(f_hz, float)
            Pr, Cr = _model_parts(P, C, 1.0 / L.dt if control.isdtime(L, strict=True) else None)
            return {"f_hz": f, "L": an.freqresp(L, f), "margins": an.loop_margins(L), "radius": None,
                    "plant": an.freqresp(Pr, f), "controller": an.freqresp(Cr, f)}
    elif fs_hz is not None or delay_samples:
        raise NanoposError("fs_hz and delay_samples sample a (P, C) pair; a loop L is drawn as given")
    if isinstance(system, fl.FrfLoop):
        conf = fl.frf_confidence(system)
        return {"f_hz": system.f_hz, "L": system.L, "margins": fl.frf_margins(system),
                "radius": None if conf is None else conf.radius, "plant": system.plant,
                "controller": system.controller}
    if isinstance(system, np.ndarray):
        if f_hz is None:
            raise NanoposError("a loop given as a response array needs its frequencies f_hz [Hz]")
        f, L = np.asarray(f_hz, float), np.asarray(system, complex)
        if f.shape != L.shape:
            raise NanoposError(f"f_hz has shape {f.shape} but L has shape {L.shape}")
        ones = np.ones_like(L)
        m = fl.frf_margins(fl.FrfLoop(f, L, ones, ones))
        return {"f_hz": f, "L": L, "margins": m, "radius": None, "plant": None, "controller": None}
    f = an.default_grid(system, 4000) if f_hz is None else np.asarray(f_hz, float)
    return {"f_hz": f, "L": an.freqresp(system, f), "margins": an.loop_margins(system), "radius": None,
            "plant": None, "controller": None}


def loop(system, fs_hz: float | None = None, *, delay_samples: float = 0.0, f_hz: np.ndarray | None = None,
         title: str = "", margins: bool = True) -> Figure:
    """Bode of L with its margins marked, Nyquist near -1 and |S|, |T| of a loop.

    Parameters
    ----------
    system : FrfLoop, LTI, numpy.ndarray or tuple
        The loop: an :class:`~nanopos.control.frf_loop.FrfLoop` (measured P, with its confidence
        disks), a python-control loop L = P·C (continuous or discrete), a response array L
        [-] at ``f_hz``, or a pair ``(P, C)``: P a model [m/V] or measured
        (:class:`~nanopos.control.frf_loop.FrfData`), C the controller [V/m].
    fs_hz : float, optional
        Loop rate [Hz] at which a ``(P, C)`` pair runs (P held by a ZOH, C by Tustin; Eq. 3.1
        sampled); ``None``: continuous.
    delay_samples : float
        Computation delay [samples] of a ``(P, C)`` pair.
    f_hz : numpy.ndarray, optional
        Frequencies [Hz] (needed for a response array).
    title : str
        Figure title.
    margins : bool
        Mark the gain crossover / phase margin and the phase crossover / gain margin of
        :func:`nanopos.control.analysis.loop_margins` (FRF data:
        :func:`nanopos.control.frf_loop.frf_margins`).

    Returns
    -------
    matplotlib.figure.Figure
        Four axes: magnitude of L [dB] and phase of L [deg] (and of P, C where the loop was
        given as its parts: FRF data or a ``(P, C)`` pair; the phase unwrapped from the lowest
        frequency, see :func:`loop_phase_deg`), Nyquist of L [-] and |S|, |T| [dB].

    Examples
    --------
    >>> from nanopos import plot, single_axis_plant, single_axis_controller
    >>> fig = plot.loop((single_axis_plant(), single_axis_controller()), fs_hz=10e3)
    """
    r = loop_response(system, fs_hz, delay_samples, f_hz)
    f_hz, L = r["f_hz"], r["L"]
    fig = Figure(figsize=(11.0, 7.5))
    gs = fig.add_gridspec(2, 2)
    am, ap = fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[1, 0])
    an_, ast = fig.add_subplot(gs[0, 1]), fig.add_subplot(gs[1, 1])
    with np.errstate(divide="ignore"):
        am.semilogx(f_hz, 20 * np.log10(np.abs(L)), label="L = P C")
        if r["plant"] is not None:
            am.semilogx(f_hz, 20 * np.log10(np.abs(r["plant"])), lw=0.8, alpha=0.7, label="P [dB m/V]")
        if r["controller"] is not None:
            am.semilogx(f_hz, 20 * np.log10(np.abs(r["controller"])), lw=0.8, alpha=0.7, label="C [dB V/m]")
        ph, ylim = loop_phase_deg(L)
        ap.semilogx(f_hz, ph, lw=1.0, label="L = P C", gid="phase-L")
        for key, lab in (("plant", "P"), ("controller", "C")):
            if r[key] is not None:
                ph_k, lim_k = loop_phase_deg(r[key])
                ap.semilogx(f_hz, ph_k, lw=0.8, alpha=0.7, label=lab, gid=f"phase-{lab}")
                ylim = (min(ylim[0], lim_k[0]), max(ylim[1], lim_k[1]))
        ast.semilogx(f_hz, 20 * np.log10(np.abs(1 / (1 + L))), label="|S|")
        ast.semilogx(f_hz, 20 * np.log10(np.abs(L / (1 + L))), label="|T|")
    am.axhline(0, color="k", lw=0.6)
    if margins:
        mark_margins(am, ap, f_hz, L, r["margins"])
    ap.legend(fontsize=8)
    am.set_title("Bode of L", fontsize=9)
    am.set_ylabel("magnitude [dB]")
    ap.set_ylabel("phase of L [deg]")
    ap.set_ylim(*ylim)
    step = 90.0 if ylim[1] - ylim[0] <= 720 else 180.0
    ap.set_yticks(np.arange(ylim[0], ylim[1] + 1, step))
    for k in range(int(np.ceil((ylim[0] + 180) / 360)), int(np.floor((ylim[1] + 180) / 360)) + 1):
        ap.axhline(-180.0 + 360.0 * k, color="0.5", lw=0.6)        # the phase crossover levels
    ap.set_xlabel("frequency [Hz]")
    am.legend(fontsize=8)
    nyquist_axes(an_, L, r["radius"])
    ast.set_title("sensitivity |S| and complementary sensitivity |T|", fontsize=9)
    ast.set_xlabel("frequency [Hz]")
    ast.set_ylabel("magnitude [dB]")
    ast.legend(fontsize=8)
    for ax in (am, ap, ast):
        ax.grid(True, which="both", alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def mark_margins(am, ap, f_hz: np.ndarray, L: np.ndarray, m: an.LoopMargins) -> None:
    """Mark the margins ``m`` of L on Bode axes (magnitude ``am``, phase ``ap``).

    The gain crossover gets a vertical line on both axes and a point at 0 dB on the magnitude
    (label ``gain crossover ...``, gid ``gain-crossover``); the phase crossover a line and a
    point at -GM dB (gid ``phase-crossover``).

    Parameters
    ----------
    am, ap : matplotlib.axes.Axes
        Magnitude [dB] and phase [deg] axes.
    f_hz : numpy.ndarray
        Frequencies [Hz] drawn.
    L : numpy.ndarray
        The loop's response at ``f_hz`` [-].
    m : LoopMargins
        The margins to mark.
    """
    if np.isfinite(m.gain_crossover_hz):
        fc = m.gain_crossover_hz
        am.axvline(fc, color="C2", lw=0.8, ls="--")
        am.plot([fc], [0.0], "o", color="C2", ms=5, gid="gain-crossover",
                label=f"gain crossover {fc:.1f} Hz")
        ap.axvline(fc, color="C2", lw=0.8, ls="--",
                   label=f"PM {m.phase_margin_deg:.1f} deg at {fc:.1f} Hz")
    if np.isfinite(m.phase_crossover_hz) and 0 < m.phase_crossover_hz <= f_hz[-1]:
        fp = m.phase_crossover_hz
        am.axvline(fp, color="C3", lw=0.8, ls=":")
        am.plot([fp], [-m.gain_margin_db], "s", color="C3", ms=5, gid="phase-crossover",
                label=f"GM {m.gain_margin_db:.1f} dB at {fp:.1f} Hz")
        ap.axvline(fp, color="C3", lw=0.8, ls=":")
    if ap.get_legend_handles_labels()[0]:
        ap.legend(fontsize=8)


def nyquist_axes(ax, L: np.ndarray, radius: np.ndarray | None = None) -> None:
    """Nyquist plot of L near -1 on ``ax``, with confidence disks of ``radius`` [-] if given.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Where to draw.
    L : numpy.ndarray
        The loop's response [-] (positive frequencies; the mirror image is drawn dashed).
    radius : numpy.ndarray, optional
        Confidence radius of each L [-].
    """
    t = np.linspace(0, 2 * np.pi, 200)
    ax.plot(np.cos(t), np.sin(t), color="0.7", lw=0.6)
    ax.plot(np.real(L), np.imag(L), lw=1.0, label="L(f), f > 0")
    ax.plot(np.real(L), -np.imag(L), lw=0.6, ls="--", color="C0", alpha=0.5)
    if radius is not None:
        from matplotlib.patches import Circle

        near = np.flatnonzero((np.abs(1 + L) < 2.5) & (radius < 1.0))
        for i in near[:: max(1, near.size // 80)]:
            ax.add_patch(Circle((np.real(L[i]), np.imag(L[i])), radius[i], color="C1", alpha=0.25, lw=0))
        ax.plot([], [], "o", color="C1", alpha=0.4, label="confidence disks")
    ax.plot([-1], [0], "r+", ms=10, mew=2)
    ax.set_xlim(-3, 2)
    ax.set_ylim(-2.5, 2.5)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L [-]")
    ax.set_ylabel("Im L [-]")
    ax.set_title("Nyquist (near -1)", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")


def mimo(result: dict, title: str = "") -> Figure:
    """RGA, Gershgorin ratio of I + L and characteristic loci of an XY analysis.

    Parameters
    ----------
    result : dict
        The output of :func:`nanopos.control.mimo.xy_analysis`.
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        Three axes: |λ11| and the RGA number [-], max r_i/|1 + L_ii| [-] (Gershgorin discs;
        below 1 the discs exclude -1), and the characteristic loci of L [-].
    """
    from nanopos.control.mimo import rga_number

    f, lam = result["_f_hz"], result["_rga"]
    fig = Figure(figsize=(12.0, 4.2))
    a1, a2, a3 = (fig.add_subplot(1, 3, k) for k in (1, 2, 3))
    a1.loglog(f, np.abs(lam[:, 0, 0]), label="|λ11|")
    a1.loglog(f, np.maximum(rga_number(lam), 1e-16), label="RGA number")
    a1.set(xlabel="frequency [Hz]", ylabel="[-]", title="relative gain array of P")
    for name, style in (("per_axis", "-"), ("decoupled", "--")):
        g, gn = result[name]["_gershgorin"], result[name]["_nyquist"]
        a2.loglog(g.f_hz, np.maximum(np.max(g.ratio, axis=-1), 1e-16), style, label=name.replace("_", "-"))
        for b in range(gn.loci.shape[1]):
            a3.plot(gn.loci[:, b].real, gn.loci[:, b].imag, style, lw=0.8, label=f"{name.replace('_', '-')} λ{b + 1}")
    a2.axhline(1.0, color="k", lw=0.8)
    a2.set(xlabel="frequency [Hz]", ylabel="max r_i / |1 + L_ii| [-]", title="Gershgorin discs of I + L (< 1: excluded)")
    a3.plot([-1], [0], "r+", ms=12)
    a3.set(xlim=(-3, 1.5), ylim=(-2.5, 2.5), xlabel="Re [-]", ylabel="Im [-]", title="characteristic loci of L")
    for a in (a1, a2, a3):
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig
