"""Fuzz and fault suite of nanopos' CLI (issue 16, item 5); see docs/fuzz.md."""
