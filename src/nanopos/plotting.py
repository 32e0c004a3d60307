"""Figure helpers shared by the report and the CLI (matplotlib Figure objects, no pyplot state)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure


def bode_figure(title: str = "", figsize=(6.4, 5.0)) -> tuple[Figure, object, object]:
    """A two-row (magnitude, phase) figure with a shared logarithmic frequency axis."""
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
    """Plot a complex response ``h`` (times ``scale``, e.g. 1e6 for m→µm) on Bode axes."""
    mag = 20 * np.log10(np.abs(h) * scale)
    ph = np.degrees(np.unwrap(np.angle(h)) if unwrap else np.angle(h))
    ax_m.plot(f_hz, mag, label=label, **kw)
    ax_p.plot(f_hz, ph, **kw)
    if label:
        ax_m.legend(fontsize=8)


def magnitude_figure(title: str = "", ylabel: str = "magnitude [dB]", figsize=(6.4, 3.6)):
    """A single log-frequency magnitude axis."""
    fig = Figure(figsize=figsize)
    ax = fig.subplots()
    if title:
        ax.set_title(title)
    ax.set_xscale("log")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", alpha=0.3)
    return fig, ax
