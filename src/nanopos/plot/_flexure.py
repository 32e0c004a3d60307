"""A mechanism's mode shapes and zero loci (the figures of :mod:`nanopos.flexure.plots`)."""

from __future__ import annotations

from matplotlib.figure import Figure

__all__ = ["modes", "zero_loci"]


def modes(model, y_op: float | None = None, *, index: int = 0, max_modes: int = 10) -> Figure:
    """Each mode of a mechanism as a picture of its stages moving (Figs. 4.8, 4.10).

    Parameters
    ----------
    model : FlexureModel or str
        A linearised mechanism (:func:`nanopos.flexure.analysis.model` or
        :func:`~nanopos.flexure.analysis.linear_models`), or a mechanism to linearise:
        ``mech1``, ``mech2``, ``xy`` or a mechanism TOML path.
    y_op : float, optional
        Operating point [m] when ``model`` names a mechanism (default: the description's).
    index : int
        Which operating point of a batch of models to draw.
    max_modes : int
        Draw at most this many modes (lowest first).

    Returns
    -------
    matplotlib.figure.Figure
        One axis per mode, titled with its natural frequency [Hz]: the stages at rest (grey)
        and their X/Y motion (arrows) on a schematic layout of the PFMs.
    """
    from nanopos.flexure import plots

    if isinstance(model, str):
        from nanopos.flexure.analysis import model as linearise

        model = linearise(model, y_op)
    return plots.mode_shapes_figure(model, index=index, max_modes=max_modes)


def zero_loci(loci, title: str = "", *, band_hz: tuple[float, float] = (100.0, 200.0)) -> Figure:
    """Zeros of a mechanism's transfer function in the s-plane as a parameter varies (Fig. 4.12).

    Parameters
    ----------
    loci : tuple or list of tuple
        ``(label, values, zeros)`` or a list of them, one panel each: ``values`` (P,) of the
        parameter, ``zeros`` (P, m) [rad/s] as returned by
        :func:`nanopos.flexure.analysis.zero_locus` (which gives ``(values, zeros)``).
    title : str
        Figure title.
    band_hz : tuple of float
        Draw the zeros with ``band_hz[0] < |z|/2π < band_hz[1]`` [Hz] in the upper half plane.

    Returns
    -------
    matplotlib.figure.Figure
        One axis per locus: Re(z)/2π [Hz] vs Im(z)/2π [Hz], coloured by the parameter; the
        imaginary axis (the minimum-phase boundary) drawn black.
    """
    from nanopos.flexure import plots

    if isinstance(loci, tuple):
        loci = [loci]
    return plots.zero_locus_figure(list(loci), title, band_hz=band_hz)
