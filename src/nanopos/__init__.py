"""nanopos: models, design tools, controllers and a digital twin for flexure-based,
large-range nanopositioning systems (after the thesis "Dynamics and Control of
Flexure-based Large Range Nanopositioning Systems").

SI units are used everywhere inside the package; conversions happen only at the edges
(CLI, plots, report).  See docs/architecture.md for the module map.
"""

__version__ = "0.1.0"
