"""Iterative learning control (Chapter III §3.4-3.5, Chapter V §5.3-5.5, Appendix A).

Submodules: :mod:`.filters` (L and Q designs), :mod:`.update` (update laws),
:mod:`.analysis` (convergence criterion, converged error, robustness), :mod:`.rig`
(linear stand-in rig), :mod:`.runner` (IlcRun with HDF5 log and resume), :mod:`.io`
(offline update), :mod:`.waveforms` (sine, circle, band-limited triangle),
:mod:`.experiments` (the thesis experiments on any rig; the twin rigs are built in the sim
layer, ``sim.ilc_experiments``).  See docs/ilc.md.
"""

from nanopos.control.ilc.analysis import convergence_criterion, converged_error, gain_robustness
from nanopos.control.ilc.filters import IlcFilter, butterworth_q, nmp_ignore, phase_lead, shaped_gain, zmetc, zpetc
from nanopos.control.ilc.runner import IlcRun, read_log
from nanopos.control.ilc.update import (AveragingIlc, ClassicalIlc, CrossCoupledIlc, ExcessZeroIlc, NormOptimalIlc,
                                        PerAxisIlc, ThreeBufferIlc)

__all__ = ["IlcFilter", "phase_lead", "zpetc", "zmetc", "nmp_ignore", "shaped_gain", "butterworth_q",
           "ClassicalIlc", "ThreeBufferIlc", "ExcessZeroIlc", "AveragingIlc", "NormOptimalIlc", "PerAxisIlc",
           "CrossCoupledIlc", "convergence_criterion", "converged_error", "gain_robustness", "IlcRun", "read_log"]
