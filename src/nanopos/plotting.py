"""Figure helpers shared by the report and the CLI (matplotlib Figure objects, no pyplot state)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from nanopos.errors import NanoposError
from nanopos.fileio import atomic_path, default_permissions

FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


def check_figure_path(path: str | Path, overwrite: bool = False) -> Path:
    """Validate a figure target before any computation: known suffix, not a folder, no silent overwrite.

    Parameters
    ----------
    path : str or pathlib.Path
        Figure file; the suffix must be one of ``FIGURE_SUFFIXES`` (.png, .pdf, .svg).
    overwrite : bool
        Accept an existing file (default False: refuse).

    Returns
    -------
    pathlib.Path
        The path.

    Raises
    ------
    NanoposError
        If the suffix is unsupported, the path is a folder, or it exists without ``overwrite``.
    """
    p = Path(path)
    if p.suffix.lower() not in FIGURE_SUFFIXES:
        raise NanoposError(f"plot file {p}: unsupported extension '{p.suffix}'; use .png, .pdf or .svg")
    if p.is_dir():
        raise NanoposError(f"plot file {p} is a folder; give a file name")
    if p.exists() and not overwrite:
        raise NanoposError(f"plot file {p} exists; pass --force to overwrite it")
    return p


def save_figure(fig: Figure, path: str | Path, overwrite: bool = False, dpi: int = 120) -> Path:
    """Save ``fig`` atomically (:func:`nanopos.fileio.atomic_path`) in the suffix's format.

    Refuses to replace an existing file unless ``overwrite``; the file gets the usual umask
    permissions (not the 0600 of the temporary file).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        Figure to save (``bbox_inches="tight"``).
    path : str or pathlib.Path
        Destination (.png, .pdf or .svg).
    overwrite : bool
        Replace an existing file (default False: refuse).
    dpi : int
        Resolution for raster formats [dots per inch] (default 120).

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    NanoposError
        As :func:`check_figure_path`.
    """
    p = check_figure_path(path, overwrite)
    with atomic_path(p, overwrite) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight", format=p.suffix.lstrip(".").lower())
        default_permissions(tmp)
    return p


def bode_figure(title: str = "", figsize=(6.4, 5.0)) -> tuple[Figure, object, object]:
    """A two-row (magnitude, phase) figure with a shared logarithmic frequency axis.

    Parameters
    ----------
    title : str
        Title of the magnitude axes; empty: none.
    figsize : tuple of float
        Figure size (width, height) [in] (default (6.4, 5.0)).

    Returns
    -------
    fig : matplotlib.figure.Figure
        The figure.
    ax_m : matplotlib.axes.Axes
        Magnitude axes, labelled in dB.
    ax_p : matplotlib.axes.Axes
        Phase axes [deg], frequency axis labelled in Hz.
    """
    fig = Figure(figsize=figsize)
    ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    if title:
        ax_m.set_title(title)
    ax_m.set_ylabel("magnitude [dB]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    for ax in (ax_m, ax_p):
        ax.set_xscale("log")
        ax.grid(True, which="both", alpha=0.3)
    return fig, ax_m, ax_p


def plot_bode(ax_m, ax_p, h: np.ndarray, f_hz: np.ndarray, label: str | None = None,
              scale: float = 1.0, unwrap: bool = True, **kw) -> None:
    """Plot a complex response ``h`` (times ``scale``, e.g. 1e6 for m→µm) on Bode axes.

    Parameters
    ----------
    ax_m : matplotlib.axes.Axes
        Magnitude axes; gets 20 log10(|h| scale) [dB].
    ax_p : matplotlib.axes.Axes
        Phase axes; gets the phase of ``h`` [deg].
    h : numpy.ndarray, shape (F,)
        Complex frequency response.
    f_hz : numpy.ndarray, shape (F,)
        Frequencies [Hz].
    label : str, optional
        Legend label on the magnitude axes; None: no legend entry.
    scale : float
        Factor on |h| before the dB conversion (default 1).
    unwrap : bool
        Unwrap the phase (default True).
    **kw
        Passed to both ``Axes.plot`` calls.
    """
    mag = 20 * np.log10(np.abs(h) * scale)
    ph = np.degrees(np.unwrap(np.angle(h)) if unwrap else np.angle(h))
    ax_m.plot(f_hz, mag, label=label, **kw)
    ax_p.plot(f_hz, ph, **kw)
    if label:
        ax_m.legend(fontsize=8)


def magnitude_figure(title: str = "", ylabel: str = "magnitude [dB]", figsize=(6.4, 3.6)):
    """A single log-frequency magnitude axis.

    Parameters
    ----------
    title : str
        Axes title; empty: none.
    ylabel : str
        Y-axis label (default ``"magnitude [dB]"``).
    figsize : tuple of float
        Figure size (width, height) [in] (default (6.4, 3.6)).

    Returns
    -------
    fig : matplotlib.figure.Figure
        The figure.
    ax : matplotlib.axes.Axes
        The axes, frequency axis labelled in Hz.
    """
    fig = Figure(figsize=figsize)
    ax = fig.subplots()
    if title:
        ax.set_title(title)
    ax.set_xscale("log")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", alpha=0.3)
    return fig, ax
