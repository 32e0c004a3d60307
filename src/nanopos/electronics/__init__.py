"""Electronics of the rigs: DAQ (DAC/ADC), servo amplifier, sensors, distortion metrics.

Each model is a small set of array-in/array-out functions or a frozen dataclass built from
the thesis parameters (``driver.toml``, ``twin.toml``); the digital twin (the sim layer)
uses the same parameters inside its compiled loop.
"""

from nanopos.electronics.daq import DAC, ADC, quantize
from nanopos.electronics.distortion import snr_db, thd_db, harmonic_amplitudes
from nanopos.electronics.driver import ServoAmplifier
from nanopos.electronics.sensors import Encoder, CapacitanceProbe

__all__ = ["DAC", "ADC", "quantize", "snr_db", "thd_db", "harmonic_amplitudes", "ServoAmplifier",
           "Encoder", "CapacitanceProbe"]
