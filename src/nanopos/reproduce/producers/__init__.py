"""Producers: one module per topic, each computing some catalogued claims.

A producer module defines::

    CHAPTERS = ("ch3", "ch5")        # chapters whose claims/figures it writes
    ORDER = 10                        # optional: position in the report run
    def produce(ctx: ProducerContext) -> None: ...

and is discovered automatically.  Producers only read the library (physics, control,
simulation); nothing in the library imports them.
"""
