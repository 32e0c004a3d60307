"""Shared helpers for the ILC tests: textbook discrete systems and an exact periodic rig."""

import control
import numpy as np
import pytest

FS = 10_000.0
DT = 1.0 / FS


def nmp_closed_loop():
    """T(z) = k (z - 1.5)(z - 0.5) / ((z - 0.6)(z - 0.7)(z - 0.2)), DC gain 1, NMP zero at 1.5."""
    num = np.poly([1.5, 0.5])
    den = np.poly([0.6, 0.7, 0.2])
    k = np.polyval(den, 1.0) / np.polyval(num, 1.0)
    return control.tf(k * num, den, DT)


class PeriodicRig:
    """Exact periodic steady state of an LTI loop: y = T·(r + u) by FFT (no transients)."""

    def __init__(self, T, fs=FS):
        self.T = T
        self.fs = fs

    def run_iteration(self, reference, ilc_input):
        from nanopos.control.ilc.analysis import response

        x = np.asarray(reference) + np.asarray(ilc_input)
        n = x.size
        h = response(self.T, np.fft.rfftfreq(n, 1.0 / self.fs))
        return np.fft.irfft(h * np.fft.rfft(x), n=n)


@pytest.fixture
def nmp_T():
    return nmp_closed_loop()
