"""Figures for Chapter IV: mode shapes (stages moving), Bode plots, zero loci, modal participation.

Built with :class:`matplotlib.figure.Figure` (no pyplot state); axes labelled with units.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from nanopos.plotting import save_figure


def save(fig: Figure, path: str | Path, overwrite: bool = False) -> Path:
    """Save atomically (temp file + rename) in the format given by the suffix; no silent overwrite.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        Figure to save (at 110 dpi for raster formats).
    path : str or pathlib.Path
        Destination; the suffix selects the format.
    overwrite : bool
        Replace an existing file (default False: refuse).

    Returns
    -------
    pathlib.Path
        The path written.
    """
    return save_figure(fig, path, overwrite=overwrite, dpi=110)


def _layout(mech) -> dict[str, np.ndarray]:
    """Schematic stage positions for drawing: a graph layout along the PFM beam axes.

    The two ends of a folded DPFM are drawn either side of the beam axis so they do not overlap.
    """
    pos: dict[str, np.ndarray] = {k: np.asarray(v, dtype=float) for k, v in getattr(mech, "positions", {}).items()}
    if len(pos) == len(mech.stage_names):
        return pos
    elems = []
    for e in mech.pfms:
        u = np.array([np.cos(np.radians(e.beam_axis_deg)), np.sin(np.radians(e.beam_axis_deg))])
        v = np.array([-u[1], u[0]])
        side = 0.35 if e.name.endswith(".1") else (-0.35 if e.name.endswith(".2") else 0.0)
        elems.append((e.base, e.end, u + side * v))
    todo = ["ground"] + list(mech.stage_names)
    while True:
        changed = True
        while changed:
            changed = False
            for base, end, off in elems:
                if base in pos and end not in pos:
                    pos[end] = pos[base] + off
                    changed = True
                elif end in pos and base not in pos:
                    pos[base] = pos[end] - off
                    changed = True
        rest = [n for n in todo if n not in pos and (n != "ground" or not pos)]
        rest = [n for n in rest if n != "ground"]
        if not rest:
            break
        x0 = max((p[0] for p in pos.values()), default=-1.5) + 1.5
        pos[rest[0]] = np.array([x0, 0.0])
    return pos


def mode_shapes_figure(fm, index: int = 0, max_modes: int = 10) -> Figure:
    """Each mode as a picture of the stages moving (Figs. 4.8, 4.10): rest and displaced positions.

    Parameters
    ----------
    fm : FlexureModel
        Linearised mechanism (:class:`nanopos.flexure.analysis.FlexureModel`).
    index : int
        Batch member (operating point) to draw (default 0).
    max_modes : int
        Largest number of modes drawn, lowest first (default 10).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from nanopos.flexure import analysis as A

    f, phi = A.modes(fm.lin)
    shapes = A.mode_shapes_stage(fm.lin, phi)[index]
    mech = fm.mech
    pos = _layout(mech)
    nm = min(max_modes, shapes.shape[1])
    cols = min(nm, 5)
    rows = int(np.ceil(nm / cols))
    fig = Figure(figsize=(3.0 * cols, 3.0 * rows))
    pts = np.array(list(pos.values()))
    scale = 0.15 * max(float(np.ptp(pts[:, 0])), float(np.ptp(pts[:, 1])), 1.0)
    for k in range(nm):
        ax = fig.add_subplot(rows, cols, k + 1)
        for e in mech.pfms:
            u = 0.6 * np.array([np.cos(np.radians(e.beam_axis_deg)), np.sin(np.radians(e.beam_axis_deg))])
            pa = pos.get(e.base, pos.get(e.end, np.zeros(2)) - u)
            pb = pos.get(e.end, pa + u)
            ax.plot([pa[0], pb[0]], [pa[1], pb[1]], color="0.85", lw=1)
            for stage, pt in ((e.base, pa), (e.end, pb)):
                if stage == "ground" and "ground" not in pos:
                    ax.plot(*pt, "ks", ms=4)
        nd = 3 if getattr(mech, "rotation", False) else 2
        tips = []
        for j, n in enumerate(mech.stage_names):
            p0 = pos[n]
            d = shapes[nd * j:nd * j + 2, k] * scale
            ax.plot(*p0, "o", color="0.6", ms=5)
            # annotation_clip=False and the tips in the data limits: an arrow whose tip fell
            # outside the autoscaled limits used to be dropped, hiding that stage's motion
            ax.annotate("", xy=p0 + d, xytext=p0, arrowprops=dict(arrowstyle="->", color="C3"),
                        annotation_clip=False)
            tips.append(p0 + d)
            ax.text(p0[0], p0[1] + 0.08, n, fontsize=7, ha="center")
        if "ground" in pos:
            ax.plot(*pos["ground"], "ks", ms=6)
        if tips:
            ax.update_datalim(np.array(tips))
            ax.autoscale_view()
        ax.set_title(f"mode {k + 1}: {f[index, k]:.1f} Hz", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(f"{mech.name}: mode shapes at operating point {np.atleast_1d(fm.y_op)[index] * 1e3:g} mm "
                 "(arrows: stage X/Y motion; grey: PFMs, schematic layout)", fontsize=9)
    return fig


def bode_figure(f_hz, curves, title: str = "") -> Figure:
    """Magnitude [m/N] and phase [deg] of several curves (dicts with y_op_m, magnitude, phase, label).

    Parameters
    ----------
    f_hz : array_like, shape (F,)
        Frequencies [Hz].
    curves : sequence of dict
        One dict per curve with ``magnitude_m_per_n`` [m/N] and ``phase_deg`` [deg], each
        shape (F,), and either ``label`` or ``y_op_m`` (operating point [m], used for the
        default label).
    title : str
        Title of the magnitude axes.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = Figure(figsize=(7, 5.5))
    a1 = fig.add_subplot(2, 1, 1)
    a2 = fig.add_subplot(2, 1, 2, sharex=a1)
    for cv in curves:
        lab = cv.get("label", f"Y = {cv['y_op_m'] * 1e3:g} mm")
        a1.loglog(f_hz, cv["magnitude_m_per_n"], label=lab)
        a2.semilogx(f_hz, cv["phase_deg"], label=lab)
    a1.set_ylabel("|G| [m/N]")
    a2.set_ylabel("phase [deg]")
    a2.set_xlabel("frequency [Hz]")
    a1.legend(fontsize=8)
    a1.grid(True, which="both", alpha=0.3)
    a2.grid(True, which="both", alpha=0.3)
    a1.set_title(title)
    return fig


def zero_locus_figure(loci, title: str = "", band_hz=(100.0, 200.0)) -> Figure:
    """Zeros in the s-plane [Hz units] for several parameter values: ``loci`` = [(label, values (P,), zeros (P, m))].

    Only zeros with ``band_hz[0] < |z|/2pi < band_hz[1]`` and Im z > 0 are drawn (Fig. 4.12: 100-200 Hz).

    Parameters
    ----------
    loci : sequence of tuple
        One panel per ``(label, values, zeros)``: the panel title, the parameter values, shape
        (P,) (the colour scale), and the zeros in the s-plane [rad/s], shape (P, m), as from
        :func:`nanopos.flexure.analysis.zero_locus`.
    title : str
        Figure title.
    band_hz : tuple of float
        (low, high) band of |z|/2pi [Hz] drawn (default (100, 200)).

    Returns
    -------
    matplotlib.figure.Figure
    """
    lo, hi = band_hz
    fig = Figure(figsize=(6.5 * len(loci), 5))
    for k, (lab, vals, z) in enumerate(loci):
        ax = fig.add_subplot(1, len(loci), k + 1)
        zz = z / (2 * np.pi)
        sel = np.isfinite(zz.real) & (np.abs(zz) > lo) & (np.abs(zz) < hi) & (zz.imag > 0)
        cvals = np.repeat(np.asarray(vals)[:, None], zz.shape[1], axis=1)
        sc = ax.scatter(zz.real[sel], zz.imag[sel], c=cvals[sel], s=8, cmap="viridis")
        ax.axvline(0, color="k", lw=0.8)
        ax.set_xlabel("Re(z)/2pi [Hz]")
        ax.set_ylabel("Im(z)/2pi [Hz]")
        ax.set_title(lab, fontsize=9)
        fig.colorbar(sc, ax=ax)
    fig.suptitle(title)
    return fig


def participation_figure(f_hz, terms, labels, title: str = "") -> Figure:
    """Modal contributions r_i/(w_i^2 - w^2) [m/N] and their sum (Fig. 4.13), one panel per case.

    Parameters
    ----------
    f_hz : array_like, shape (F,)
        Frequencies [Hz].
    terms : sequence of tuple
        One ``(low, m3, m4)`` per panel: contributions [m/N], each shape (F,), of modes 1-2
        (and any others), mode 3 and mode 4.
    labels : sequence of str
        Panel titles, one per entry of ``terms``.
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = Figure(figsize=(5 * len(terms), 4))
    for k, (t, lab) in enumerate(zip(terms, labels)):
        ax = fig.add_subplot(1, len(terms), k + 1)
        low, m3, m4 = t
        ax.plot(f_hz, low, label="M1 + M2 (+ others)")
        ax.plot(f_hz, m3, label="M3")
        ax.plot(f_hz, m4, label="M4")
        ax.plot(f_hz, low + m3 + m4, "k", lw=1.5, label="sum = G(jw)")
        ax.axhline(0, color="0.5", lw=0.8)
        lim = 3 * np.nanmax(np.abs(low))
        ax.set_ylim(-lim, lim)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("contribution [m/N]")
        ax.set_title(lab, fontsize=9)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    return fig
