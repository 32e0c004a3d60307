"""Figures of the Chapter II design tools (matplotlib ``Figure`` objects, no pyplot state).

Each builder takes computed data (SI) and converts units only for the axes.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure


def fig_beta_scaling(alphas, actuator_constant, sqrt_mass, beta_line, fe_points=None, thesis_beta=14.0) -> Figure:
    """Fig. 2.5 analog: K_t/sqrt(R) [N/sqrt(W)] vs sqrt(m_a) [sqrt(kg)] for scale factors alpha.

    Parameters
    ----------
    alphas : sequence of float
        Geometric scale factors alpha [-], one per point (used as point labels).
    actuator_constant : array_like, shape (N,)
        Actuator constant K_t/sqrt(R) [N/sqrt(W)] of each scaled design (lumped model).
    sqrt_mass : array_like, shape (N,)
        Square root of the moving mass sqrt(m_a) [sqrt(kg)] of each scaled design.
    beta_line : float
        Slope beta [sqrt(Hz)] of the lumped-model line through the origin.
    fe_points : tuple, optional
        ``(sqrt_mass, actuator_constant, beta)`` of the FE points [sqrt(kg)], [N/sqrt(W)],
        [sqrt(Hz)]; None: no FE points.
    thesis_beta : float
        Slope [sqrt(Hz)] of the thesis' reference line (default 14).

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = Figure(figsize=(6, 4.2))
    ax = fig.add_subplot()
    s = np.linspace(0, max(np.max(sqrt_mass), 0.5) * 1.1, 50)
    ax.plot(sqrt_mass, actuator_constant, "o", label="lumped model, Eqs. (2.1)-(2.5)")
    ax.plot(s, beta_line * s, "-", lw=0.8, label=f"slope beta = {beta_line:.1f} sqrt(Hz) (lumped)")
    if fe_points is not None:
        sm, ac, b = fe_points
        ax.plot(sm, ac, "s", label="axisymmetric FE (scaled thesis design)")
        ax.plot(s, b * s, "--", lw=0.8, label=f"slope beta = {b:.1f} sqrt(Hz) (FE)")
    ax.plot(s, thesis_beta * s, ":", color="k", label=f"thesis beta = {thesis_beta:g} sqrt(Hz)")
    for a, x, y in zip(alphas, sqrt_mass, actuator_constant):
        ax.annotate(f"a={a:g}", (x, y), textcoords="offset points", xytext=(4, -10), fontsize=7)
    ax.set_xlabel("sqrt(moving mass) [sqrt(kg)]")
    ax.set_ylabel("actuator constant K_t/sqrt(R) [N/sqrt(W)]")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return fig


def fig_beta_map(radius, thickness, beta, design=None, optimum=None, fe=None) -> Figure:
    """Fig. 2.6 analog: beta [sqrt(Hz)] over magnet radius and coil thickness [mm].

    ``fe=(radius, thickness, beta)`` adds a second panel with the FE-evaluated map.

    Parameters
    ----------
    radius : array_like, shape (Nr,)
        Magnet radii r_m [m] (plotted in mm).
    thickness : array_like, shape (Nt,)
        Coil thicknesses t_c [m] (plotted in mm).
    beta : array_like, shape (Nt, Nr)
        Lumped beta [sqrt(Hz)] (Eq. 2.6) on the grid, rows over ``thickness``.
    design : tuple of float, optional
        ``(r_m, t_c)`` [m] of the thesis design, marked with a star; None: not marked.
    optimum : tuple of float, optional
        ``(r_m, t_c)`` [m] of the constrained lumped optimum, marked on the lumped panel.
    fe : tuple, optional
        ``(radius, thickness, beta)`` of the FE map, same units and layout as the lumped one.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = Figure(figsize=(11 if fe is not None else 6, 4.2))
    axes = fig.subplots(1, 2 if fe is not None else 1)
    axes = np.atleast_1d(axes)
    panels = [(radius, thickness, beta, "beta [sqrt(Hz)] (lumped, Eq. 2.6)", optimum)]
    if fe is not None:
        panels.append((fe[0], fe[1], fe[2], "beta [sqrt(Hz)] (axisymmetric FE, fill 0.63)", None))
    for ax, (r, t, b, label, opt) in zip(axes, panels):
        cs = ax.contourf(np.asarray(r) * 1e3, np.asarray(t) * 1e3, b, levels=20)
        ax.contour(np.asarray(r) * 1e3, np.asarray(t) * 1e3, b, levels=10, colors="k", linewidths=0.4)
        fig.colorbar(cs, ax=ax, label=label)
        if design is not None:
            ax.plot(design[0] * 1e3, design[1] * 1e3, "w*", ms=12, label="thesis design (12.7, 15 mm)")
        if opt is not None:
            ax.plot(opt[0] * 1e3, opt[1] * 1e3, "r^", ms=9, label="constrained optimum (lumped)")
        ax.set_xlabel("magnet radius r_m [mm]")
        ax.set_ylabel("coil thickness t_c [mm]")
        ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return fig


def fig_force_profile(x, kt, x_f0=None, f0=None, kt_ironfree=None, kt_nocoil_len=None, current=1.0) -> Figure:
    """Fig. 2.7/2.8 analog: K_t(x) [N/A] and mover force at 0 A and ``current`` A vs stroke [mm].

    Parameters
    ----------
    x : array_like, shape (N,)
        Magnet positions [m] (plotted in mm), increasing.
    kt : array_like, shape (N,)
        Force constant K_t(x) [N/A] (FE, with iron).
    x_f0 : array_like, optional
        Magnet positions [m] of ``f0``, increasing (interpolated onto ``x``).
    f0 : array_like, optional
        Force on the mover at zero current [N] at ``x_f0``; None: the right panel is left empty.
    kt_ironfree : array_like, shape (N,), optional
        Iron-free K_t(x) [N/A] (magpylib) for comparison.
    kt_nocoil_len : array_like, optional
        Not used by the figure.
    current : float
        Coil current [A] of the second force curve (default 1 A).

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = Figure(figsize=(9, 3.8))
    a1, a2 = fig.subplots(1, 2)
    a1.plot(np.asarray(x) * 1e3, kt, label="FE, iron mu_r from params")
    if kt_ironfree is not None:
        a1.plot(np.asarray(x) * 1e3, kt_ironfree, "--", label="iron-free (magpylib)")
    k0 = np.interp(0.0, x, kt)
    a1.axhline(0.9 * k0, color="grey", lw=0.6, ls=":", label="10 % below centre")
    a1.set_xlabel("magnet position [mm]")
    a1.set_ylabel("force constant K_t [N/A]")
    a1.legend(fontsize=7)
    a1.grid(alpha=0.3)
    if f0 is not None:
        xs = np.asarray(x)
        f0i = np.interp(xs, x_f0, f0)
        a2.plot(xs * 1e3, f0i, label="i = 0 A (magnet/back-iron force)")
        a2.plot(xs * 1e3, f0i + current * np.asarray(kt), label=f"i = {current:g} A")
        a2.set_xlabel("magnet position [mm]")
        a2.set_ylabel("force on mover [N]")
        a2.legend(fontsize=7)
        a2.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def fig_coil_length(coil_lengths, drop_pct, actuator_constant) -> Figure:
    """Fig. 2.7 analog: K_t drop at the stroke ends [%] and K_t/sqrt(R) vs coil length [mm].

    Parameters
    ----------
    coil_lengths : array_like, shape (N,)
        Coil lengths l_c [m] (plotted in mm).
    drop_pct : array_like, shape (N,)
        Drop of K_t at the stroke ends relative to the centre [%].
    actuator_constant : array_like, shape (N,)
        Actuator constant K_t/sqrt(R) [N/sqrt(W)].

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = Figure(figsize=(6, 4))
    ax = fig.add_subplot()
    ax.plot(np.asarray(coil_lengths) * 1e3, drop_pct, "o-", label="K_t drop at +/-5 mm")
    ax.axhline(10, color="grey", ls=":", lw=0.8)
    ax.set_xlabel("coil length l_c [mm]")
    ax.set_ylabel("drop in K_t at the stroke ends [%]")
    ax2 = ax.twinx()
    ax2.plot(np.asarray(coil_lengths) * 1e3, actuator_constant, "s--", color="C1", label="K_t/sqrt(R)")
    ax2.set_ylabel("actuator constant [N/sqrt(W)]")
    ax.grid(alpha=0.3)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7)
    return fig


def fig_wire_tradeoff(diameter, current, voltage, voltage_limit=None, chosen=None, gauges=None) -> Figure:
    """Fig. 2.9 analog: current [A] and voltage [V] at the power limit vs wire diameter [mm].

    Parameters
    ----------
    diameter : array_like, shape (N,)
        Wire diameters [m] (plotted in mm).
    current : array_like, shape (N,)
        Current at the power limit [A].
    voltage : array_like, shape (N,)
        Voltage at the power limit [V].
    voltage_limit : float, optional
        Supply voltage [V] drawn as a horizontal line; None: not drawn.
    chosen : float, optional
        Chosen wire diameter [m] drawn as a vertical line; None: not drawn.
    gauges : array_like, shape (N,), optional
        AWG numbers written at each diameter; None: no labels.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = Figure(figsize=(6, 4))
    ax = fig.add_subplot()
    d = np.asarray(diameter) * 1e3
    ax.plot(d, current, "o-", label="current at power limit")
    ax.set_xlabel("wire diameter [mm]")
    ax.set_ylabel("current [A]")
    ax2 = ax.twinx()
    ax2.plot(d, voltage, "s--", color="C1", label="voltage at power limit")
    ax2.set_ylabel("voltage [V]")
    if voltage_limit is not None:
        ax2.axhline(voltage_limit, color="C1", lw=0.6, ls=":")
    if chosen is not None:
        ax.axvline(chosen * 1e3, color="k", lw=0.6, ls=":")
    if gauges is not None:
        for di, gi in zip(d, gauges):
            ax.annotate(f"{gi:g}", (di, 0.0), xycoords=("data", "axes fraction"), textcoords="offset points",
                        xytext=(0, 3), fontsize=6, ha="center")
        ax.text(0.01, 0.06, "AWG", transform=ax.transAxes, fontsize=6)
    ax.grid(alpha=0.3)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="center right")
    return fig


def fig_tradeoff(beta_values, power, fn_curves, thesis_point=None) -> Figure:
    """Eq. (2.9) trade-off: max natural frequency [Hz] vs power [W] for several beta.

    Parameters
    ----------
    beta_values : sequence of float
        Values of beta [sqrt(Hz)], one per curve (legend labels).
    power : array_like, shape (N,)
        Actuator power P [W].
    fn_curves : sequence of array_like, each shape (N,)
        Largest natural frequency [Hz] over ``power`` for each beta.
    thesis_point : tuple of float, optional
        ``(P, f_n)`` [W], [Hz] of the thesis design point; None: not marked.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = Figure(figsize=(6, 4))
    ax = fig.add_subplot()
    for b, fn in zip(beta_values, fn_curves):
        ax.plot(power, fn, label=f"beta = {b:.1f} sqrt(Hz)")
    if thesis_point is not None:
        ax.plot(*thesis_point, "k*", ms=10, label="thesis design point")
    ax.set_xlabel("actuator power P [W]")
    ax.set_ylabel("max natural frequency [Hz]")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return fig


def fig_thermal(t, rises_tms, rises_free, names) -> Figure:
    """Fig. 2.18 analog: bobbin and stage temperature rise [degC] vs time [h], with/without TMS.

    Parameters
    ----------
    t : array_like, shape (M,)
        Time [s] (plotted in h).
    rises_tms : array_like, shape (n_nodes, M)
        Temperature rise above ambient [K] of each node with the thermal management system.
    rises_free : array_like, shape (n_nodes, M)
        Temperature rise above ambient [K] of each node without it.
    names : sequence of str, length n_nodes
        Node names in row order; must contain ``"bobbin"`` and ``"stage"``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = Figure(figsize=(7, 4))
    ax = fig.add_subplot()
    th = np.asarray(t) / 3600
    for key, ls in (("bobbin", "-"), ("stage", "--")):
        k = names.index(key)
        ax.plot(th, rises_free[k], ls, color="C3", label=f"{key}, without TMS")
        ax.plot(th, rises_tms[k], ls, color="C0", label=f"{key}, with TMS")
    ax.axhline(0.5, color="grey", lw=0.6, ls=":")
    ax.set_xlabel("time [h]")
    ax.set_ylabel("temperature rise [degC]")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return fig
