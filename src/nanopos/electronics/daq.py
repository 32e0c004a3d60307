"""16-bit DAC/ADC of the dSPACE DS1103 (§3.2, §4.1.4): uniform quantization and range.

A converter with ``bits`` over ``[-full_scale, +full_scale]`` has the step
``q = 2 * full_scale / 2**bits`` (305 uV for 16 bit over +-10 V).  Values outside the range
are clipped *and counted*: :meth:`DAC.convert` returns how many samples saturated so that
callers can report it instead of clipping silently.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nanopos import params
from nanopos.errors import NanoposError


def quantize(x, step: float) -> np.ndarray:
    """Round ``x`` to the nearest multiple of ``step`` (mid-tread uniform quantizer).

    Units of ``x`` and ``step`` are the same (e.g. m for an encoder, V for a DAC).
    The quantization error is uniform in [-step/2, step/2]: RMS ``step/sqrt(12)``.

    Parameters
    ----------
    x : array_like
        Values to quantize [any unit].
    step : float
        Quantization step [unit of ``x``], positive and finite.

    Returns
    -------
    numpy.ndarray, same shape as ``x``
        Quantized values [unit of ``x``].

    Raises
    ------
    NanoposError
        If ``step`` is not positive and finite.
    """
    if not (step > 0 and np.isfinite(step)):
        raise NanoposError(f"quantization step must be a positive finite number, got {step!r}")
    return step * np.round(np.asarray(x, dtype=float) / step)


@dataclass(frozen=True)
class ConversionResult:
    """Converted samples and the saturation report.

    Attributes
    ----------
    value : numpy.ndarray
        Quantized samples clipped to the converter range [V].
    n_saturated : int
        Number of samples outside the range (clipped).
    peak_request : float
        Largest |input| requested, in input units [V].
    """

    value: np.ndarray
    n_saturated: int
    peak_request: float  # largest |input| requested, in input units

    @property
    def saturated(self) -> bool:
        """True if any sample was clipped."""
        return self.n_saturated > 0


@dataclass(frozen=True)
class _Converter:
    bits: int = 16
    full_scale: float = 10.0  # V

    def __post_init__(self):
        if not (isinstance(self.bits, (int, np.integer)) and 2 <= self.bits <= 32):
            raise NanoposError(f"converter resolution must be an integer of 2-32 bits, got {self.bits!r}")
        if not (self.full_scale > 0 and np.isfinite(self.full_scale)):
            raise NanoposError(f"converter full scale must be positive [V], got {self.full_scale!r}")

    @property
    def step(self) -> float:
        """Quantization step [V]: 2 * full_scale / 2**bits."""
        return 2.0 * self.full_scale / 2 ** self.bits

    @property
    def limits(self) -> tuple[float, float]:
        """Lowest and highest output code [V] (two's complement: -FS .. FS - q)."""
        return -self.full_scale, self.full_scale - self.step

    def convert(self, x) -> ConversionResult:
        """Quantize and clip ``x`` [V]; count the samples outside the range."""
        x = np.asarray(x, dtype=float)
        lo, hi = self.limits
        q = quantize(x, self.step)
        sat = (q < lo) | (q > hi)
        return ConversionResult(np.clip(q, lo, hi), int(np.count_nonzero(sat)),
                                float(np.max(np.abs(x))) if x.size else 0.0)


class DAC(_Converter):
    """Digital-to-analog converter (controller output -> amplifier command) [V]."""

    @classmethod
    def from_params(cls, ps=None) -> "DAC":
        """The DS1103 DAC of the twin set ``ps``: ``dac_bits``, ``dac_range`` [V] (default set ``twin``)."""
        ps = params.resolve(ps, "twin")
        return cls(int(ps.value("dac_bits")), ps.value("dac_range"))


class ADC(_Converter):
    """Analog-to-digital converter (e.g. capacitance-probe voltage -> controller) [V]."""

    @classmethod
    def from_params(cls, ps=None) -> "ADC":
        """The DS1103 ADC of the twin set ``ps``: ``dac_bits``, ``adc_range`` [V] (default set ``twin``)."""
        ps = params.resolve(ps, "twin")
        return cls(int(ps.value("dac_bits")), ps.value("adc_range"))
