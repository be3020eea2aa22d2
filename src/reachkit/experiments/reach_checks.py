"""Metrics and invariant checks shared by the reaching experiments."""

from __future__ import annotations

import numpy as np
from jax import Array

from .. import analysis
from .base import Check, count_check, invariant

ENDPOINT_TOLERANCE = 1e-3  # m
STRAIGHTNESS_TOLERANCE = 0.01  # max deviation / straight-segment length


def finite_check(
    finite: np.ndarray,
    claim: str = "every state of every rollout is finite",
    name: str = "finite states",
) -> Check:
    """Every flag of `finite` (per rollout or per step, `Trajectory.finite`, or per
    array) is True: the count of True flags equals their number."""
    size = np.size(finite)
    return count_check("invariant", name, claim, finite, note=f"finite flags out of {size}")


def endpoint_check(name: str, errors: np.ndarray) -> Check:
    """The largest endpoint error [m] of a batch of reaches is at most 1 mm."""
    error_mm = 1e3 * float(np.max(errors))
    return invariant(
        name, "largest |y(T) - target| <= 1 mm", error_mm, "<=", 1e3 * ENDPOINT_TOLERANCE
    )


def straightness_check(name: str, straightness: np.ndarray) -> Check:
    """The largest straightness (deviation / path length) of a batch is at most 1%."""
    percent = 100 * float(np.max(straightness))
    claim = "largest deviation from the straight segment <= 1% of its length"
    return invariant(name, claim, percent, "<=", 100 * STRAIGHTNESS_TOLERANCE)


def single_peak_check(name: str, peak_counts: np.ndarray) -> Check:
    """Every tangential-velocity profile of a batch has exactly one peak: the count of
    single-peaked profiles equals the number of profiles."""
    peak_counts = np.asarray(peak_counts)
    return count_check(
        "invariant",
        name,
        "each tangential-velocity profile has one peak",
        peak_counts == 1,
        note=f"single-peaked profiles out of {peak_counts.size}; peak counts "
        + ", ".join(str(int(p)) for p in peak_counts),
    )


def reach_metrics(outputs: Array, target: Array, dt: float) -> dict[str, Array]:
    """Endpoint error [m], straightness, path length [m], speed [m/s] and its profile
    (peak count, time, speed, symmetry, asymmetry) of one reach; jittable, vmappable."""
    speed = analysis.tangential_velocity(outputs, dt)
    profile = analysis.velocity_profile(speed, dt)
    return {
        "endpoint_error": analysis.endpoint_error(outputs, target),
        "straightness": analysis.straightness(outputs),
        "path_length": analysis.path_length(outputs),
        "speed": speed,
        "peak_count": profile.peak_count,
        "peak_time": profile.peak_time,
        "peak_speed": profile.peak_speed,
        "symmetry": profile.symmetry,
        "asymmetry": profile.asymmetry,
    }
