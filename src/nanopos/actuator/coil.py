"""Coil design of the MMA: turns, resistance, wire-gauge trade-off (Fig. 2.9), inductance.

All functions are array-in/array-out and use SI units (m, ohm, A, V, W, H).
"""

from __future__ import annotations

import math

import numpy as np

from nanopos.errors import NanoposError

COPPER_RESISTIVITY = 1.72e-8  # ohm m at 20 degC


def awg_diameter(gauge):
    """Bare diameter [m] of American Wire Gauge ``gauge``: d = 0.127 mm * 92**((36 - n)/39).

    E.g. 25 AWG -> 0.455 mm (§2.3.1 item 4).

    Parameters
    ----------
    gauge : float or array_like
        AWG number n.

    Returns
    -------
    numpy.ndarray
        Diameter [m].
    """
    n = np.asarray(gauge, dtype=float)
    return 0.127e-3 * 92.0 ** ((36.0 - n) / 39.0)


def wire_area(wire_diameter):
    """Copper cross-section [m^2] of a round wire of bare diameter ``wire_diameter`` [m].

    Parameters
    ----------
    wire_diameter : float or array_like
        Bare diameter d [m].

    Returns
    -------
    numpy.ndarray
        πd²/4 [m²].

    Raises
    ------
    NanoposError
        If a diameter is not a positive finite length.
    """
    d = np.asarray(wire_diameter, dtype=float)
    if np.any(~np.isfinite(d)) or np.any(d <= 0):
        raise NanoposError("wire diameter must be a positive length in metres")
    return math.pi * d ** 2 / 4


def coil_turns(wire_diameter, coil_thickness: float, coil_length: float, copper_fill: float):
    """Turns per coil N = f * t_c * l_c / (pi d^2/4) (copper fill f of the winding window).

    The lumped model of Eq. (2.3)-(2.4) corresponds to f = pi/4 (each wire in a d x d square).

    Parameters
    ----------
    wire_diameter : float or array_like
        Bare wire diameter d [m].
    coil_thickness : float
        Radial coil thickness t_c [m].
    coil_length : float
        Axial coil length l_c [m].
    copper_fill : float
        Copper fill f of the winding window [-], in (0, 0.907].

    Returns
    -------
    numpy.ndarray
        Turns per coil [-] (not rounded).

    Raises
    ------
    NanoposError
        If the fill is out of range, a coil dimension is not positive, or the wire does not
        fit the winding window.
    """
    if not (0 < copper_fill <= math.pi / (2 * math.sqrt(3))):
        raise NanoposError(f"copper fill must be in (0, 0.907] (hexagonal packing of round wire), "
                           f"got {copper_fill:g}")
    if coil_thickness <= 0 or coil_length <= 0:
        raise NanoposError("coil thickness and length must be positive lengths in metres")
    d = np.asarray(wire_diameter, dtype=float)
    if np.any(d > min(coil_thickness, coil_length)):
        raise NanoposError(f"wire of {np.max(d)*1e3:.3g} mm does not fit a {coil_thickness*1e3:.3g} x "
                           f"{coil_length*1e3:.3g} mm winding window")
    return copper_fill * coil_thickness * coil_length / wire_area(d)


def mean_turn_length(inner_radius: float, coil_thickness: float) -> float:
    """Mean length of one turn [m]: 2 pi (r_i + t_c/2).

    Parameters
    ----------
    inner_radius : float
        Inner radius r_i of the winding [m].
    coil_thickness : float
        Radial coil thickness t_c [m].

    Returns
    -------
    float
        Mean turn length [m].
    """
    return 2 * math.pi * (inner_radius + coil_thickness / 2)


def coil_resistance(turns_per_coil, wire_diameter, inner_radius: float, coil_thickness: float,
                    n_coils: int = 2, resistivity: float = COPPER_RESISTIVITY):
    """Series resistance [ohm] of ``n_coils`` coils, Eq. (2.4): R = rho l_w / A_w.

    Parameters
    ----------
    turns_per_coil : float or array_like
        Turns per coil [-].
    wire_diameter : float or array_like
        Bare wire diameter d [m].
    inner_radius : float
        Inner radius r_i of the winding [m].
    coil_thickness : float
        Radial coil thickness t_c [m].
    n_coils : int
        Number of coils in series.
    resistivity : float
        Wire resistivity ρ [Ω·m] (default copper).

    Returns
    -------
    numpy.ndarray
        Series resistance [Ω].

    Raises
    ------
    NanoposError
        If the wire diameter is not a positive finite length.
    """
    lw = n_coils * np.asarray(turns_per_coil, dtype=float) * mean_turn_length(inner_radius, coil_thickness)
    return resistivity * lw / wire_area(wire_diameter)


def turns_from_resistance(resistance, wire_diameter, inner_radius: float, coil_thickness: float,
                          n_coils: int = 2, resistivity: float = COPPER_RESISTIVITY):
    """Turns per coil [-] that a measured series resistance [ohm] implies (inverse of coil_resistance).

    Parameters
    ----------
    resistance : float or array_like
        Series resistance of the coils [Ω].
    wire_diameter : float or array_like
        Bare wire diameter d [m].
    inner_radius : float
        Inner radius r_i of the winding [m].
    coil_thickness : float
        Radial coil thickness t_c [m].
    n_coils : int
        Number of coils in series.
    resistivity : float
        Wire resistivity ρ [Ω·m] (default copper).

    Returns
    -------
    numpy.ndarray
        Turns per coil [-].

    Raises
    ------
    NanoposError
        If the wire diameter is not a positive finite length.
    """
    return (np.asarray(resistance, dtype=float) * wire_area(wire_diameter)
            / (resistivity * n_coils * mean_turn_length(inner_radius, coil_thickness)))


def max_continuous_current(resistance, power_limit: float = 20.0, voltage_limit: float | None = 25.0):
    """Largest continuous current [A] under a power limit [W] and a supply voltage limit [V].

    i_max = min(sqrt(P_max / R), V_max / R); §2.3.1 item 4, Fig. 2.9.

    Parameters
    ----------
    resistance : float or array_like
        Coil resistance R [Ω], > 0.
    power_limit : float
        Continuous power limit P_max [W].
    voltage_limit : float or None
        Supply voltage limit V_max [V]; None: no voltage limit.

    Returns
    -------
    numpy.ndarray
        i_max [A].

    Raises
    ------
    NanoposError
        If a resistance is not positive.
    """
    R = np.asarray(resistance, dtype=float)
    if np.any(R <= 0):
        raise NanoposError("resistance must be positive (ohm)")
    i = np.sqrt(power_limit / R)
    if voltage_limit is not None:
        i = np.minimum(i, voltage_limit / R)
    return i


def wire_tradeoff(wire_diameter, inner_radius: float, coil_thickness: float, coil_length: float,
                  copper_fill: float, power: float = 20.0, n_coils: int = 2,
                  resistivity: float = COPPER_RESISTIVITY) -> dict[str, np.ndarray]:
    """Current [A] and voltage [V] needed to dissipate ``power`` [W] vs wire diameter [m] (Fig. 2.9).

    For a fixed winding window and fill, R scales as 1/d^4, so i = sqrt(P/R) ~ d^2 and
    V = sqrt(P R) ~ 1/d^2 while K_t/sqrt(R) (and beta) stay the same (§2.3.1 item 4).

    Parameters
    ----------
    wire_diameter : float or array_like
        Bare wire diameter d [m].
    inner_radius : float
        Inner radius r_i of the winding [m].
    coil_thickness : float
        Radial coil thickness t_c [m].
    coil_length : float
        Axial coil length l_c [m].
    copper_fill : float
        Copper fill of the winding window [-].
    power : float
        Dissipated power P [W].
    n_coils : int
        Number of coils in series.
    resistivity : float
        Wire resistivity ρ [Ω·m] (default copper).

    Returns
    -------
    dict of numpy.ndarray
        ``wire_diameter`` [m], ``turns_per_coil`` [-], ``resistance`` [Ω], ``current`` [A] and
        ``voltage`` [V], one entry per diameter.

    Raises
    ------
    NanoposError
        As :func:`coil_turns`.
    """
    d = np.atleast_1d(np.asarray(wire_diameter, dtype=float))
    N = coil_turns(d, coil_thickness, coil_length, copper_fill)
    R = coil_resistance(N, d, inner_radius, coil_thickness, n_coils, resistivity)
    return {"wire_diameter": d, "turns_per_coil": N, "resistance": R,
            "current": np.sqrt(power / R), "voltage": np.sqrt(power * R)}


def electrical_time_constant(inductance, resistance):
    """tau_e = L / R [s] and its corner frequency 1/(2 pi tau_e) [Hz] (§2.4.1, Fig. 2.17).

    Parameters
    ----------
    inductance : float or array_like
        Coil inductance L [H].
    resistance : float or array_like
        Coil resistance R [Ω].

    Returns
    -------
    tau_s : numpy.ndarray
        τ_e [s].
    corner_hz : numpy.ndarray
        1/(2π τ_e) [Hz].
    """
    tau = np.asarray(inductance, dtype=float) / np.asarray(resistance, dtype=float)
    return tau, 1.0 / (2 * math.pi * tau)


def wheeler_multilayer_inductance(turns, mean_radius: float, length: float, depth: float):
    """Air-core inductance [H] of one short multilayer coil, Wheeler (1928).

    L[uH] = 0.8 a^2 N^2 / (6 a + 9 b + 10 c), a mean radius, b length, c depth in inches.
    Accurate to about 1 % when the three terms are comparable; used as an independent check
    of the FE inductance with the iron removed.

    Parameters
    ----------
    turns : float or array_like
        Number of turns N [-].
    mean_radius : float
        Mean winding radius a [m].
    length : float
        Coil length b [m].
    depth : float
        Winding depth (radial thickness) c [m].

    Returns
    -------
    numpy.ndarray
        Inductance [H].
    """
    inch = 0.0254
    a, b, c = mean_radius / inch, length / inch, depth / inch
    return 0.8e-6 * a ** 2 * np.asarray(turns, dtype=float) ** 2 / (6 * a + 9 * b + 10 * c)
