"""System identification: excitation signals, FRF estimation, transfer-function fitting.

The thesis identifies both plants by a 1-1000 Hz chirp, Fourier analysis and MATLAB's
``invfreqs`` (§3.2.1, §5.2; Eqs. 3.1, 5.2).  Submodules:

* :mod:`~nanopos.identify.excitation` - chirps with amplitude scheduling, Schroeder multisines;
* :mod:`~nanopos.identify.frf` - H1/H2 (Welch), periodic estimator with variance, closed-loop;
* :mod:`~nanopos.identify.fit` - Levy/Sanathanan-Koerner (invfreqs-equivalent) and AAA fitters;
* :mod:`~nanopos.identify.io` - recorded data (CSV/HDF5/MAT) and model TOML files;
* :mod:`~nanopos.identify.experiment` - the end-to-end chirp experiment, on a rig or the twin.
"""

from nanopos.identify.excitation import (amplitude_schedule, chirp_signal, crest_factor, multisine_lines,
                                         repeat_periods, schroeder_multisine)
from nanopos.identify.fit import (FitResult, fit_aaa, fit_report, fit_sk, fit_tf, first_resonance_hz,
                                  modal_table, nmp_pair, real_poles_hz)
from nanopos.identify.frf import (FRF, h1_estimate, h2_estimate, indirect_plant, log_bin, periodic_estimate,
                                  three_point_estimate)
from nanopos.identify.io import Recording, read_model_toml, read_recording, write_model_toml

__all__ = [
    "FRF", "FitResult", "Recording", "amplitude_schedule", "chirp_signal", "crest_factor", "fit_aaa",
    "fit_report", "fit_sk", "fit_tf", "first_resonance_hz", "h1_estimate", "h2_estimate", "indirect_plant",
    "log_bin", "modal_table", "multisine_lines", "nmp_pair", "periodic_estimate", "read_model_toml",
    "read_recording", "real_poles_hz", "repeat_periods", "schroeder_multisine", "three_point_estimate",
    "write_model_toml",
]
