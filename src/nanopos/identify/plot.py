"""Bode plots of measured frequency responses against fitted models (Figs. 3.1, 5.3 analogs).

Figures are built on :class:`matplotlib.figure.Figure` (no pyplot state).  Data stay in SI;
the magnitude is displayed in um/V (or the given display unit) only here.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from nanopos.identify.fit import FitResult
from nanopos.identify.frf import FRF


def bode_data_vs_fit(frf: FRF, fit: FitResult | None = None, title: str = "", reference=None,
                     reference_label: str = "reference model", display_scale: float = 1e6,
                     display_unit: str = "um/V", coherence: bool = True) -> Figure:
    """Magnitude [display_unit] and phase [deg] of ``frf`` (dots) with ``fit`` (line).

    ``reference`` is an optional second model (e.g. the thesis' TF, a control
    TransferFunction) drawn dashed.  ``display_scale`` converts the SI response (m/V) to
    the displayed unit (1e6 for um/V).  With ``coherence`` and data that carry it, a third
    panel shows it.
    """
    show_coh = coherence and frf.coherence is not None
    fig = Figure(figsize=(7.5, 7.0 if show_coh else 6.0))
    axes = fig.subplots(3 if show_coh else 2, 1, sharex=True,
                        gridspec_kw={"height_ratios": [3, 2, 1] if show_coh else [3, 2]})
    am, ap = axes[0], axes[1]
    f = frf.f_hz
    ph_data = np.degrees(np.unwrap(np.angle(frf.response)))
    am.loglog(f, np.abs(frf.response) * display_scale, ".", ms=2.5, color="0.45", label=f"data ({frf.method})")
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
        axes[2].semilogx(f, frf.coherence, ".", ms=2, color="C2")
        axes[2].set_ylabel("coherence [-]")
        axes[2].set_ylim(0, 1.05)
    axes[-1].set_xlabel("frequency [Hz]")
    if title:
        am.set_title(title)
    fig.tight_layout()
    return fig
