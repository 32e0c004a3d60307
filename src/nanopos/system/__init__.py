"""System descriptions: one TOML file per stage, read into a tree of frozen dataclasses.

>>> from nanopos.system import load_system
>>> s = load_system("single-axis")                 # the thesis' Chapter III stage
>>> s.rate_hz
10000.0
>>> s2 = s.with_values({"axis.x.flexure.stiffness": 4.0e3})   # a what-if, validated

Every layer takes a :class:`System` (plants, twins, ILC rigs, identification); the bundled
thesis stages are the defaults.  See :mod:`nanopos.system.schema` for the keys and units.
"""

from nanopos.system.loader import (BUNDLED, apply_overrides, bundled_text, load_controller_file, load_system,
                                   normalise_name, parse_system, with_controller)
from nanopos.system.schema import SCHEMA, Actuator, Axis, FilterSpec, Flexure, Quantity, Section, System

__all__ = ["BUNDLED", "SCHEMA", "Actuator", "Axis", "FilterSpec", "Flexure", "Quantity", "Section", "System",
           "apply_overrides", "bundled_text", "load_controller_file", "load_system", "normalise_name",
           "parse_system", "with_controller"]
