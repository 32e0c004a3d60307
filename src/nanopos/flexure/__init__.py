"""Flexure mechanism dynamics (Chapter IV) and the DP flexure bearing (§2.3.3)."""
