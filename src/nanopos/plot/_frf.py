"""A measured frequency response with its fit overlaid: magnitude, phase and coherence."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from nanopos.identify.frf import FRF

__all__ = ["frf", "model_phase_deg", "data_phase_deg"]


def model_phase_deg(response, f_dense: np.ndarray, f_hz: np.ndarray):
    """A model's response and unwrapped phase on a dense grid and at the data frequencies.

    The phase is unwrapped on the union of both grids (so a sharp resonance between two data
    points is followed) and put on the branch where its first value lies in (-270, 90] deg.

    Parameters
    ----------
    response : callable
        Complex response of the model at frequencies [Hz].
    f_dense : numpy.ndarray
        Increasing plot grid [Hz].
    f_hz : numpy.ndarray
        Data frequencies [Hz].

    Returns
    -------
    h_dense : numpy.ndarray
        The response on ``f_dense``.
    phase_dense_deg, phase_data_deg : numpy.ndarray
        The unwrapped phase [deg] on ``f_dense`` and at ``f_hz``.
    """
    f_all = np.union1d(f_dense, f_hz)
    ph = np.degrees(np.unwrap(np.angle(np.asarray(response(f_all), dtype=complex))))
    ph -= 360.0 * np.ceil((ph[0] - 90.0) / 360.0)
    return (np.asarray(response(f_dense), dtype=complex), ph[np.searchsorted(f_all, f_dense)],
            ph[np.searchsorted(f_all, f_hz)])


def data_phase_deg(h: np.ndarray, h_model: np.ndarray | None = None, phase_model_deg: np.ndarray | None = None):
    """Phase of measured points [deg]: on a model's branch, or unwrapped from the lowest frequency.

    Parameters
    ----------
    h : numpy.ndarray
        Measured complex response.
    h_model : numpy.ndarray, optional
        The model's response at the same frequencies.
    phase_model_deg : numpy.ndarray, optional
        The model's unwrapped phase there [deg] (:func:`model_phase_deg`).

    Returns
    -------
    numpy.ndarray
        With a model: ``phase_model_deg`` plus the wrapped phase of ``h / h_model``
        (within ±180 deg of the model at every point); without: ``h``'s phase unwrapped, the
        first value in (-270, 90] deg.
    """
    h = np.asarray(h, dtype=complex)
    if h_model is not None and phase_model_deg is not None:
        with np.errstate(all="ignore"):
            return np.asarray(phase_model_deg, float) + np.degrees(np.angle(h / np.asarray(h_model, complex)))
    ph = np.degrees(np.unwrap(np.angle(h)))
    return ph - 360.0 * np.ceil((ph[0] - 90.0) / 360.0) if ph.size else ph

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
        measured band.  Its phase is unwrapped from the lowest frequency (first value in
        (-270, 90] deg) and each data point's phase is put on the 360 deg branch nearest it
        (:func:`data_phase_deg`): data and fit differ by their wrapped difference, never by a
        spurious 360 deg from unwrapping noisy or coarsely sampled data past a resonance.
    title : str
        Figure title.
    reference : callable, optional
        A second model drawn dashed: anything called with s = jω (a python-control transfer
        function, e.g. the thesis' P(s) of Eq. 3.1), its phase shifted by the multiple of
        360 deg that brings it nearest the data.  Without a fit the data are put on its branch.
    reference_label : str
        Legend label of ``reference``: say what it is (e.g. "prior model", "thesis Eq. (3.1)").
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
    fg = np.geomspace(f.min(), f.max(), 2000)
    am.loglog(f, np.abs(data.response) * display_scale, ".", ms=2.5, color="0.45", label=f"data ({data.method})")
    models = []                                     # (response at frequencies [Hz], line style, label, gid)
    if fit is not None:
        lab = f"fit {fit.orders[0]}/{fit.orders[1]} ({fit.method})"
        if fit.delay_s:
            lab += f", delay {fit.delay_s * 1e6:.0f} us"
        models.append((fit.response, dict(ls="-", color="C0", lw=1.5), lab, "fit"))
    if reference is not None:
        models.append((lambda x: np.asarray(reference(2j * np.pi * np.asarray(x)), dtype=complex),
                       dict(ls="--", color="C3", lw=1.0), reference_label, "reference"))
    ph_data = None
    for k, (resp, style, lab, gid) in enumerate(models):
        hg, ph_g, ph_f = model_phase_deg(resp, fg, f)
        if k == 0:                    # the data on the branch of the first model (the fit)
            ph_data = data_phase_deg(data.response, resp(f), ph_f)
        else:                         # a second model: the 360 deg multiple nearest the data
            ph_g += 360.0 * np.round(np.nanmedian(ph_data - ph_f) / 360.0)
        am.loglog(fg, np.abs(hg) * display_scale, **style, label=lab)
        ap.semilogx(fg, ph_g, **style, gid=f"phase-{gid}")
    if ph_data is None:
        ph_data = data_phase_deg(data.response)
    ap.semilogx(f, ph_data, ".", ms=2.5, color="0.45", zorder=1, gid="phase-data")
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
