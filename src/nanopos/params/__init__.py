"""Thesis parameter sets, stored as data (TOML) with their provenance.

Every parameter records its value in SI units, the unit, and where it comes from
(table, equation or section of the thesis, or a stated assumption).  Transfer
functions are stored as the thesis prints them (factored polynomials in the printed
units) together with the factors that convert them to SI.

>>> from nanopos import params
>>> ps = params.load("single_axis")
>>> ps["coil_resistance"].value
44.3
"""

from nanopos.params.bundled import bundled, resolve
from nanopos.params.core import (Parameter, ParameterSet, TransferFunctionSpec, available, load, load_model_tf,
                                 model_delay_s)

__all__ = ["Parameter", "ParameterSet", "TransferFunctionSpec", "available", "bundled", "load", "load_model_tf", "model_delay_s", "resolve"]
