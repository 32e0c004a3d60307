"""Figures of nanopos objects, shared by the CLI's ``--plot`` options and the reproduction report.

Each function takes data or result objects and returns a :class:`matplotlib.figure.Figure`
(no pyplot state: nothing is shown or kept open); axes carry their units. Save one with
:func:`save` (atomic, no silent overwrite) or ``fig.savefig``.

- :func:`loop`: Bode of L with the margins marked, Nyquist near -1, |S| and |T|
- :func:`mimo`: RGA, Gershgorin discs and characteristic loci of an XY loop
- :func:`frf`: a measured FRF (magnitude, phase, coherence) and its fit
- :func:`ilc_run`: RMS error per iteration, error before/after learning, error spectra
- :func:`ilc_limits`: ILC runs against the actuator limits: RMS per iteration with trips, command/current vs limits
- :func:`ilc_criterion`: the convergence criterion |Q(1-LT)| vs frequency (bound 1, maximum marked) and its Nyquist plot
- :func:`record`: a twin record: reference, position, error, actuator signals and limits
- :func:`modes`: a mechanism's mode shapes
- :func:`zero_loci`: a mechanism's zero loci

Layering: this package may import the physics, plant, control, identify and sim layers,
never :mod:`nanopos.reproduce` or :mod:`nanopos.cli` (which use it).
"""

from __future__ import annotations

from nanopos.plot._flexure import modes, zero_loci
from nanopos.plot._frf import data_phase_deg, frf, model_phase_deg
from nanopos.plot._ilc import ilc_criterion, ilc_history, ilc_limits, ilc_run
from nanopos.plot._loop import loop, loop_phase_deg, loop_response, mimo
from nanopos.plot._record import record
from nanopos.plotting import save_figure as save

__all__ = ["loop", "mimo", "frf", "ilc_run", "record", "modes", "zero_loci", "save", "loop_response", "ilc_history",
           "ilc_limits", "ilc_criterion", "loop_phase_deg", "model_phase_deg", "data_phase_deg"]
