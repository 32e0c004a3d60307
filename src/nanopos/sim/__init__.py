"""Digital twin: sampled-data simulation of the single-axis and XY rigs at 10 kHz.

>>> from nanopos.sim import SingleAxisTwin
>>> twin = SingleAxisTwin(seed=0, fidelity="linear")
>>> y = twin.run_iteration(reference, ilc_input)    # doctest: +SKIP
"""

from nanopos.sim.twin import SimRecord, SingleAxisTwin, XYTwin

__all__ = ["SingleAxisTwin", "XYTwin", "SimRecord"]
