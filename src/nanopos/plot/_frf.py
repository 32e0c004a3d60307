"""A measured frequency response with its fit overlaid: magnitude, phase and coherence."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from nanopos.identify.frf import FRF

__all__ = ["frf"]

_DISPLAY = {"m/V": (1e6, "um/V"), "m/N": (1e6, "um/N"), "m/A": (1e6, "um/A")}


def frf(frf_data, fit=None, *, title: str = "", reference=None, reference_label: str = "reference model",
        display_scale: float | None = None, display_unit: str | None = None, coherence: bool = True) -> Figure:
    """Magnitude, phase and coherence of a measured FRF (dots) with its fit (line) overlaid.

    Parameters
    ----------
    frf_data : FRF or FrfData
        The measurement: an :class:`~nanopos.identify.frf.FRF` (response in m/V) or an
        :class:`~nanopos.control.frf_loop.FrfData` (its ``unit`` names the response's unit).
    fit : FitResult, optional
        A fitted model (:func:`nanopos.identify.fit.fit_tf`), drawn on a dense grid over the
        measured band with its phase branch aligned to the data at the lowest frequency.
    title : str
        Figure title.
    reference : callable, optional
        A second model drawn dashed: anything called with s = jω (a python-control transfer
        function, e.g. the thesis' P(s) of Eq. 3.1).
    reference_label : str
        Legend label of ``reference``.
    display_scale : float, optional
        Factor from the SI response to the displayed unit (default 1e6 for m/V, shown in um/V).
    display_unit : str, optional
        The displayed unit (default ``um/V`` for m/V data, else the data's unit).
    coherence : bool
        Add a coherence panel [-] when the data carry one.

    Returns
    -------
    matplotlib.figure.Figure
        Axes: magnitude [display unit] (log-log), phase [deg], and coherence [-] if shown.
    """
    unit = getattr(frf_data, "unit", "m/V")
    data: FRF = getattr(frf_data, "frf", frf_data)
    scale, shown = _DISPLAY.get(unit, (1.0, unit))
    display_scale = scale if display_scale is None else display_scale
    display_unit = (shown if display_scale == scale else unit) if display_unit is None else display_unit
    show_coh = coherence and data.coherence is not None
    fig = Figure(figsize=(7.5, 7.0 if show_coh else 6.0))
    axes = fig.subplots(3 if show_coh else 2, 1, sharex=True,
                        gridspec_kw={"height_ratios": [3, 2, 1] if show_coh else [3, 2]})
    am, ap = axes[0], axes[1]
    f = data.f_hz
    ph_data = np.degrees(np.unwrap(np.angle(data.response)))
    am.loglog(f, np.abs(data.response) * display_scale, ".", ms=2.5, color="0.45", label=f"data ({data.method})")
    ap.semilogx(f, ph_data, ".", ms=2.5, color="0.45")
    fg = np.geomspace(f.min(), f.max(), 2000)
    if fit is not None:
        hf = fit.response(fg)
        ph_fit = np.degrees(np.unwrap(np.angle(hf)))
        # align the fit's phase branch with the data at the lowest frequency
        ph_fit += 360 * np.round((ph_data[0] - np.interp(f[0], fg, ph_fit)) / 360)
        lab = f"fit {fit.orders[0]}/{fit.orders[1]} ({fit.method})"
        if fit.delay_s:
            lab += f", delay {fit.delay_s * 1e6:.0f} us"
        am.loglog(fg, np.abs(hf) * display_scale, "-", color="C0", lw=1.5, label=lab)
        ap.semilogx(fg, ph_fit, "-", color="C0", lw=1.5)
    if reference is not None:
        hr = np.asarray(reference(2j * np.pi * fg), dtype=complex)
        ph_r = np.degrees(np.unwrap(np.angle(hr)))
        ph_r += 360 * np.round((ph_data[0] - ph_r[0]) / 360)
        am.loglog(fg, np.abs(hr) * display_scale, "--", color="C3", lw=1.0, label=reference_label)
        ap.semilogx(fg, ph_r, "--", color="C3", lw=1.0)
    am.set_ylabel(f"magnitude [{display_unit}]")
    ap.set_ylabel("phase [deg]")
    am.legend(fontsize=8, loc="lower left")
    for a in axes:
        a.grid(True, which="both", alpha=0.3)
    if show_coh:
        axes[2].semilogx(f, data.coherence, ".", ms=2, color="C2")
        axes[2].set_ylabel("coherence [-]")
        axes[2].set_ylim(0, 1.05)
    axes[-1].set_xlabel("frequency [Hz]")
    if title:
        am.set_title(title)
    fig.tight_layout()
    return fig
