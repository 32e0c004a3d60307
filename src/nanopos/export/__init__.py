"""From the twin to the rig: controllers and learned ILC inputs as real-time C99 code.

:func:`export_c` writes a reentrant header/source pair for a controller nanopos holds
(Eq. (3.2), Eq. (3.4), Eq. (5.3), a ``nanopos control shape`` file, a fitted model), discretised
exactly as the twin discretises it; :mod:`nanopos.export.numerics` checks the rounded
realisation and refuses one that rounding would destabilise.  See docs/export.md.
"""

from nanopos.export.api import Exported, export_c, read_ilc_csv
from nanopos.export.numerics import check, report
from nanopos.export.realise import Realisation, Source, load_sources, realise

__all__ = ["Exported", "Realisation", "Source", "check", "export_c", "load_sources", "read_ilc_csv", "realise",
           "report"]
