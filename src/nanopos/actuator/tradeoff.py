"""System-level trade-off imposed by beta on an MMA-driven flexure stage, Eqs. (2.8)-(2.9).

For a sinusoidal scan Delta = Delta_0 cos(omega t) the actuator must supply
F = (m + m_a) |omega_n^2 - omega^2| Delta_0 (Eq. 2.8); with F = beta sqrt(m_a) sqrt(P)
(Eq. 2.7) this bounds what the stage can reach (Eq. 2.9):

    beta sqrt(m_a) / (m + m_a) >= Delta_0 |omega_n^2 - omega^2| / sqrt(P).

Functions take frequencies in Hz at the boundary and return Hz; masses in kg, stroke in m,
power in W, beta in sqrt(Hz) (= N / (sqrt(W) sqrt(kg))).  A power is refused above the
driver rating ``driver_rating`` [W]; left out, it is the ``power_rating`` of the driver
parameter set ``driver_ps`` (default: the bundled thesis set ``driver``, 20 W, §2.3).
"""

from __future__ import annotations

import math

import numpy as np

from nanopos import params
from nanopos.errors import NanoposError


def resolve_driver_rating(driver_rating: float | None = None,
                          driver_ps: "params.ParameterSet | None" = None) -> float:
    """The driver power rating [W]: ``driver_rating`` if given, else ``power_rating`` of a driver set.

    Parameters
    ----------
    driver_rating : float, optional
        Rating [W] to use as given.
    driver_ps : ParameterSet, optional
        Driver parameter set read when ``driver_rating`` is None (default: the bundled ``driver``).

    Returns
    -------
    float
        The rating [W].
    """
    if driver_rating is not None:
        return float(driver_rating)
    return params.resolve(driver_ps, "driver").value("power_rating")


def _check(beta, actuator_mass, stage_mass, power=None, stroke=None, scan_frequency=None,
           driver_rating=None, driver_ps=None):
    for name, v in (("beta", beta), ("actuator mass", actuator_mass)):
        if np.any(~np.isfinite(np.asarray(v, float))) or np.any(np.asarray(v, float) <= 0):
            raise NanoposError(f"{name} must be positive")
    if np.any(~np.isfinite(np.asarray(stage_mass, float))) or np.any(np.asarray(stage_mass, float) < 0):
        raise NanoposError("stage mass must be >= 0 kg")
    if power is not None or driver_rating is not None:
        driver_rating = resolve_driver_rating(driver_rating, driver_ps)
        if not (math.isfinite(driver_rating) and driver_rating > 0):
            raise NanoposError(f"driver rating must be a positive number of watts, got {driver_rating:g}")
    if power is not None:
        p = np.asarray(power, float)
        if np.any(~np.isfinite(p)) or np.any(p <= 0):
            raise NanoposError("power must be positive (W)")
        if np.any(p > driver_rating * (1 + 1e-12)):
            over = float(np.max(p) - driver_rating)
            raise NanoposError(f"power {float(np.max(p)):g} W is above the driver rating of {driver_rating:g} W "
                               f"(by {over:g} W)")
    if stroke is not None and (np.any(~np.isfinite(np.asarray(stroke, float)))
                               or np.any(np.asarray(stroke, float) <= 0)):
        raise NanoposError("stroke must be a positive length in metres")
    if scan_frequency is not None and (np.any(~np.isfinite(np.asarray(scan_frequency, float)))
                                       or np.any(np.asarray(scan_frequency, float) < 0)):
        raise NanoposError("scan frequency must be >= 0 Hz")


def _check_natural_frequency(natural_frequency_hz):
    f = np.asarray(natural_frequency_hz, float)
    if np.any(~np.isfinite(f)) or np.any(f <= 0):
        raise NanoposError(f"natural frequency must be a positive number of hertz, got {f.ravel()[0]:g}"
                           if f.size == 1 else "natural frequencies must be positive numbers of hertz")


def actuation_force(total_mass, natural_frequency_hz, scan_frequency_hz, stroke):
    """Force amplitude [N] for a sinusoidal scan, Eq. (2.8): (m + m_a) |w_n^2 - w^2| Delta_0.

    Inputs are not validated; arrays broadcast.

    Parameters
    ----------
    total_mass : float or array_like
        Moving mass m + m_a [kg] (stage plus actuator).
    natural_frequency_hz : float or array_like
        Natural frequency f_n [Hz].
    scan_frequency_hz : float or array_like
        Scan frequency f [Hz].
    stroke : float or array_like
        Scan amplitude Delta_0 [m].

    Returns
    -------
    float or numpy.ndarray
        Force amplitude [N]. (shape of the broadcast inputs)
    """
    wn, w = 2 * math.pi * np.asarray(natural_frequency_hz), 2 * math.pi * np.asarray(scan_frequency_hz)
    return np.asarray(total_mass) * np.abs(wn ** 2 - w ** 2) * np.asarray(stroke)


def max_natural_frequency(beta, actuator_mass, stage_mass, power, stroke, scan_frequency_hz,
                          driver_rating=None, driver_ps=None):
    """Largest natural frequency [Hz] (above the scan frequency) that Eq. (2.9) allows.

    omega_n^2 = omega^2 + beta sqrt(m_a) sqrt(P) / ((m + m_a) Delta_0).

    ``power`` [W] is refused above ``driver_rating`` [W] (default: ``power_rating`` of
    ``driver_ps``, the bundled driver set when None).

    Parameters
    ----------
    beta : float or array_like
        Actuator beta [sqrt(Hz)], > 0.
    actuator_mass : float or array_like
        Actuator moving mass m_a [kg], > 0.
    stage_mass : float or array_like
        Stage mass m [kg], >= 0.
    power : float or array_like
        Actuator power P [W], in (0, driver rating].
    stroke : float or array_like
        Scan amplitude Delta_0 [m], > 0.
    scan_frequency_hz : float or array_like
        Scan frequency f [Hz], >= 0.
    driver_rating : float, optional
        Driver power rating [W]; None: ``power_rating`` of ``driver_ps``.
    driver_ps : ParameterSet, optional
        Driver parameter set read when ``driver_rating`` is None (default: the bundled ``driver``).

    Returns
    -------
    float or numpy.ndarray
        Largest natural frequency f_n [Hz]. (shape of the broadcast inputs)

    Raises
    ------
    NanoposError
        If an input is out of range or ``power`` exceeds the driver rating.
    """
    _check(beta, actuator_mass, stage_mass, power, stroke, scan_frequency_hz, driver_rating, driver_ps)
    w = 2 * math.pi * np.asarray(scan_frequency_hz, float)
    wn2 = w ** 2 + np.asarray(beta) * np.sqrt(actuator_mass) * np.sqrt(power) / (
        (np.asarray(stage_mass) + actuator_mass) * np.asarray(stroke))
    return np.sqrt(wn2) / (2 * math.pi)


def power_needed(beta, actuator_mass, stage_mass, natural_frequency_hz, stroke, scan_frequency_hz):
    """Power [W] needed for the scan, Eq. (2.9) solved for P (not limited by the driver).

    Parameters
    ----------
    beta : float or array_like
        Actuator beta [sqrt(Hz)], > 0.
    actuator_mass : float or array_like
        Actuator moving mass m_a [kg], > 0.
    stage_mass : float or array_like
        Stage mass m [kg], >= 0.
    natural_frequency_hz : float or array_like
        Natural frequency f_n [Hz], > 0.
    stroke : float or array_like
        Scan amplitude Delta_0 [m], > 0.
    scan_frequency_hz : float or array_like
        Scan frequency f [Hz], >= 0.

    Returns
    -------
    float or numpy.ndarray
        Power P [W]. (shape of the broadcast inputs)

    Raises
    ------
    NanoposError
        If an input is out of range.
    """
    _check(beta, actuator_mass, stage_mass, None, stroke, scan_frequency_hz)
    _check_natural_frequency(natural_frequency_hz)
    F = actuation_force(np.asarray(stage_mass) + actuator_mass, natural_frequency_hz, scan_frequency_hz, stroke)
    return (F / (np.asarray(beta) * np.sqrt(actuator_mass))) ** 2


def range_reachable(beta, actuator_mass, stage_mass, natural_frequency_hz, power, scan_frequency_hz,
                    driver_rating=None, driver_ps=None):
    """Largest scan amplitude Delta_0 [m] reachable, Eq. (2.9) solved for Delta_0 (inf at resonance).

    ``power`` [W] is refused above ``driver_rating`` [W] (default: ``power_rating`` of
    ``driver_ps``, the bundled driver set when None).

    Parameters
    ----------
    beta : float or array_like
        Actuator beta [sqrt(Hz)], > 0.
    actuator_mass : float or array_like
        Actuator moving mass m_a [kg], > 0.
    stage_mass : float or array_like
        Stage mass m [kg], >= 0.
    natural_frequency_hz : float or array_like
        Natural frequency f_n [Hz], > 0.
    power : float or array_like
        Actuator power P [W], in (0, driver rating].
    scan_frequency_hz : float or array_like
        Scan frequency f [Hz], >= 0.
    driver_rating : float, optional
        Driver power rating [W]; None: ``power_rating`` of ``driver_ps``.
    driver_ps : ParameterSet, optional
        Driver parameter set read when ``driver_rating`` is None (default: the bundled ``driver``).

    Returns
    -------
    float or numpy.ndarray
        Largest scan amplitude Delta_0 [m] (inf where f = f_n). (shape of the broadcast inputs)

    Raises
    ------
    NanoposError
        If an input is out of range or ``power`` exceeds the driver rating.
    """
    _check(beta, actuator_mass, stage_mass, power, None, scan_frequency_hz, driver_rating, driver_ps)
    _check_natural_frequency(natural_frequency_hz)
    wn, w = 2 * math.pi * np.asarray(natural_frequency_hz, float), 2 * math.pi * np.asarray(scan_frequency_hz, float)
    with np.errstate(divide="ignore"):
        return np.asarray(beta) * np.sqrt(actuator_mass) * np.sqrt(power) / (
            (np.asarray(stage_mass) + actuator_mass) * np.abs(wn ** 2 - w ** 2))


def best_actuator_mass(beta, stage_mass):
    """Actuator mass [kg] maximising sqrt(m_a)/(m + m_a) in Eq. (2.9): m_a = m (for fixed beta).

    Parameters
    ----------
    beta : float or array_like
        Actuator beta [sqrt(Hz)], > 0 (only checked; the optimum does not depend on it).
    stage_mass : float or array_like
        Stage mass m [kg], >= 0.

    Returns
    -------
    numpy.ndarray
        Best actuator mass m_a [kg] (equal to ``stage_mass``).

    Raises
    ------
    NanoposError
        If ``beta`` is not positive or ``stage_mass`` is negative.
    """
    _check(beta, 1.0, stage_mass)
    return np.asarray(stage_mass, float)
