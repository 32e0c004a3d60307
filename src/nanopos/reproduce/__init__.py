"""Reproduction of the thesis' numeric claims: the claims catalogue, the producers that
compute them, and the HTML/JSON report.

``catalog.toml`` lists every claim (id, chapter, source, quantity, unit, thesis value,
tolerance).  Producers in :mod:`nanopos.reproduce.producers` compute the values; any
module placed there with ``CHAPTERS`` and ``produce(ctx)`` is picked up automatically.
"""

from nanopos.reproduce.registry import (
    Claim,
    ClaimSpec,
    ProducerContext,
    ReproductionResult,
    load_catalog,
    producers,
    run_reproduction,
)

__all__ = [
    "Claim",
    "ClaimSpec",
    "ProducerContext",
    "ReproductionResult",
    "load_catalog",
    "producers",
    "run_reproduction",
]
