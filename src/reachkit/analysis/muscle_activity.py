"""Measures of muscle activation patterns (Todorov-Li-Pan 5.2, Fig. 6c): how alike two
activation maps are, and whether reaches show an agonist burst and an antagonist brake.

An activation map is (B, N, m): B reaches (e.g. movement directions), N steps, m muscles.
NumPy in and out (they summarize stored trials).
"""

from __future__ import annotations

import numpy as np

from ..plants.muscle import ANTAGONISTS


def map_similarity(maps, reference) -> np.ndarray:
    """Pearson correlation per muscle (m,) of two activation maps (B, N, m) over reaches
    and time; NaN for a muscle constant in either map."""
    maps, reference = np.asarray(maps, float), np.asarray(reference, float)
    if maps.shape != reference.shape or maps.ndim != 3:
        raise ValueError(
            f"maps must be two (B, N, m) arrays of one shape, got {maps.shape} and "
            f"{reference.shape}"
        )
    a = maps.reshape(-1, maps.shape[-1])
    b = reference.reshape(-1, maps.shape[-1])
    a, b = a - a.mean(0), b - b.mean(0)
    norm = np.sqrt((a**2).sum(0) * (b**2).sum(0))
    return np.divide((a * b).sum(0), norm, out=np.full(a.shape[1], np.nan), where=norm > 0)


def brake_fraction(controls, dt: float, burst: float, antagonists=ANTAGONISTS) -> float:
    """The share of reaches (B, N, m) whose agonist (the muscle most active in the first
    `burst` seconds) peaks before its antagonist (`antagonists[i]` of muscle i): a
    burst, then a brake. dt [s] the step."""
    controls = np.asarray(controls, float)
    if controls.ndim != 3 or controls.shape[-1] != len(antagonists):
        raise ValueError(
            f"controls must be (B, N, {len(antagonists)}) activations, got {controls.shape}"
        )
    if not (dt > 0 and 0 < burst <= controls.shape[1] * dt):
        raise ValueError(f"need dt > 0 and 0 < burst <= N dt [s], got dt {dt}, burst {burst}")
    early = controls[:, : max(int(round(burst / dt)), 1)]
    agonist = early.max(axis=1).argmax(axis=1)
    peaks = controls.argmax(axis=1)  # (B, m): the step of each muscle's peak
    reach = np.arange(controls.shape[0])
    antagonist = np.asarray(antagonists)[agonist]
    return float((peaks[reach, antagonist] > peaks[reach, agonist]).mean())
