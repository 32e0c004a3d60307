"""Moving magnet actuator (MMA) design, Chapter II: lumped model and beta (Eqs. 2.1-2.7),
proportions optimiser (Eqs. 2.10-2.11), coil design (Fig. 2.9), axisymmetric FE
magnetostatics (scikit-fem), magpylib iron-free cross-check, 3-D radial stiffness
(magpylib-material-response), the Eq. (2.9) system trade-off, and the twin's force profile.

>>> from nanopos.actuator import mma_force_profile
>>> prof = mma_force_profile("thesis")      # or "fe"; None: as the parameter set says
>>> round(float(prof.kt(0.0)), 1)           # N/A
30.0
"""

from nanopos.actuator.geometry import MMAGeometry
from nanopos.actuator.profile import MMADesign, MMAForceProfile, mma_design, mma_force_profile

__all__ = ["MMADesign", "MMAForceProfile", "MMAGeometry", "mma_design", "mma_force_profile"]
