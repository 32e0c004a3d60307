"""Hardening: files read safely, exclusive writes, every CLI number validated (issue 16)."""
