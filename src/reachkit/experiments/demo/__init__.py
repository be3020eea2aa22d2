"""Demonstrations of the pipeline (no seed)."""
