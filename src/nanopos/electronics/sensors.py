"""Position sensors: the linear encoder and the capacitance probe (floor vibration: nanopos.sim.disturbances).

* :class:`Encoder` - Renishaw RELM/Si-HN-4000/SiGNUM linear encoder (§3.2, §3.3, §4.1.2):
  reading = quantize(x / (1 + alpha dT) + jitter, 5 nm), jitter white Gaussian 3.73 nm RMS so
  that a clamped stage reads 4 nm RMS (Fig. 3.7: 4 nm RMS, 20-25 nm peak-to-peak).  ``alpha dT`` is the optional
  thermal expansion of the scale (0.6 ppm/K: 60 nm over 10 mm for 10 C, §2.3.2).
* :class:`CapacitanceProbe` - Lion Precision C23-C (§4.1.2): 1 nm resolution (RMS noise),
  50 um range mapped onto the +-10 V 16-bit ADC (0.76 nm step); readings outside the
  range saturate and are counted.  On the XY stage it reads the small relative motion
  between the intermediate and the motion stage and is summed with the encoder.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nanopos import params
from nanopos.electronics.daq import quantize
from nanopos.errors import NanoposError


def jitter_for_reading_noise(reading_rms: float, step: float) -> float:
    """Jitter RMS [m] whose quantized reading has ``reading_rms`` [m]: sqrt(r^2 - q^2/12).

    Valid when the jitter is large against the step (dithered quantizer, error variance q^2/12).

    Parameters
    ----------
    reading_rms : float
        RMS noise of the quantized reading r [m].
    step : float
        Quantization step q [m].

    Returns
    -------
    float
        Jitter RMS [m].

    Raises
    ------
    NanoposError
        If ``reading_rms`` is below the quantization noise step/sqrt(12).
    """
    v = reading_rms ** 2 - step ** 2 / 12.0
    if v < 0:
        raise NanoposError(f"reading noise {reading_rms!r} m is below the quantization noise of a {step!r} m step")
    return math.sqrt(v)


@dataclass(frozen=True)
class Encoder:
    """Linear encoder: quantization step [m], jitter RMS [m], scale expansion [1/K].

    Attributes
    ----------
    step : float
        Quantization step [m], > 0 (default 5e-9).
    jitter_rms : float
        RMS of the white Gaussian jitter added before quantization [m], >= 0 (default 4e-9;
        :meth:`from_params` sets the jitter that gives the stated reading noise).
    expansion : float
        Thermal expansion coefficient of the scale alpha [1/K] (default 0.6e-6).
    """

    step: float = 5e-9
    jitter_rms: float = 4e-9
    expansion: float = 0.6e-6

    def __post_init__(self):
        if not self.step > 0:
            raise NanoposError(f"encoder step must be positive [m], got {self.step!r}")
        if not self.jitter_rms >= 0:
            raise NanoposError(f"encoder jitter must be >= 0 [m RMS], got {self.jitter_rms!r}")

    @classmethod
    def from_params(cls, ps=None) -> "Encoder":
        """The Renishaw encoder: 5 nm step, jitter such that a clamped stage reads 4 nm RMS (Fig. 3.7)."""
        ps = params.resolve(ps, "twin")
        q = ps.value("encoder_quantization")
        return cls(q, jitter_for_reading_noise(ps.value("encoder_reading_noise_rms"), q),
                   ps.value("encoder_scale_expansion"))

    def scale_factor(self, delta_t: float = 0.0) -> float:
        """Reading per metre of true motion for a scale warmer by ``delta_t`` [K]."""
        return 1.0 / (1.0 + self.expansion * delta_t)

    def measure(self, x, rng: np.random.Generator | int | None = None, delta_t: float = 0.0) -> np.ndarray:
        """Encoder readings [m] of the true displacement ``x`` [m].

        Parameters
        ----------
        x : array_like
            True displacement [m].
        rng : numpy.random.Generator or int or None
            Random generator or seed for the jitter (None: fresh entropy).
        delta_t : float
            Temperature rise of the scale [K] (default 0).

        Returns
        -------
        numpy.ndarray, same shape as ``x``
            Quantized readings [m].
        """
        x = np.asarray(x, dtype=float)
        rng = np.random.default_rng(rng)
        jit = self.jitter_rms * rng.standard_normal(x.shape) if self.jitter_rms > 0 else 0.0
        return quantize(x * self.scale_factor(delta_t) + jit, self.step)


@dataclass(frozen=True)
class CapacitanceProbe:
    """Capacitance probe: range [m] (full span), resolution [m RMS], ADC bits.

    Attributes
    ----------
    span : float
        Full measuring range [m], > 0 (default 50e-6), centred on zero.
    resolution : float
        RMS of the white Gaussian noise [m] (default 1e-9).
    bits : int
        ADC resolution [bit] over the span (default 16).
    """

    span: float = 50e-6
    resolution: float = 1e-9
    bits: int = 16

    def __post_init__(self):
        if not self.span > 0:
            raise NanoposError(f"probe range must be positive [m], got {self.span!r}")

    @classmethod
    def from_params(cls, ps=None) -> "CapacitanceProbe":
        """The Lion Precision probe of the twin set ``ps`` (default: the bundled thesis set ``twin``).

        Range [m] and resolution [m RMS] from ``capacitance_probe_range`` and
        ``capacitance_probe_resolution``; the ADC bits from ``dac_bits``.
        """
        ps = params.resolve(ps, "twin")
        return cls(ps.value("capacitance_probe_range"), ps.value("capacitance_probe_resolution"),
                   int(ps.value("dac_bits")))

    @property
    def step(self) -> float:
        """ADC step referred to displacement [m]: span / 2**bits."""
        return self.span / 2 ** self.bits

    @property
    def limits(self) -> tuple[float, float]:
        """Lowest and highest reading [m]: -span/2 .. span/2 - step."""
        return -self.span / 2, self.span / 2 - self.step

    def measure(self, d, rng: np.random.Generator | int | None = None) -> tuple[np.ndarray, int]:
        """Readings [m] of the gap change ``d`` [m] and the number of out-of-range samples.

        Parameters
        ----------
        d : array_like
            True gap change [m].
        rng : numpy.random.Generator or int or None
            Random generator or seed for the noise (None: fresh entropy).

        Returns
        -------
        readings : numpy.ndarray, same shape as ``d``
            Quantized readings [m], clipped to :attr:`limits`.
        n_out : int
            Number of samples outside the range.
        """
        d = np.asarray(d, dtype=float)
        rng = np.random.default_rng(rng)
        noisy = d + (self.resolution * rng.standard_normal(d.shape) if self.resolution > 0 else 0.0)
        q = quantize(noisy, self.step)
        lo, hi = self.limits
        n_out = int(np.count_nonzero((q < lo) | (q > hi)))
        return np.clip(q, lo, hi), n_out
