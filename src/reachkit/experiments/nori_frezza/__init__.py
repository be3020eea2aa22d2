"""Experiments of Nori & Frezza 2005, motion primitives: one module per figure or table."""
