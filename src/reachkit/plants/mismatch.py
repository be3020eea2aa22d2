"""Model mismatches: a plant's parameters off by a known amount, for a controller's
model that differs from the plant it drives (robustness experiments and benchmarks)."""

from __future__ import annotations

import equinox as eqx
import numpy as np

from .chain import Chain


def scaled_inertia(chain: Chain, factor: float) -> Chain:
    """The chain with every link's mass, first moment m c and inertia scaled by `factor`.

    Built from the Chain's fields: masses and inertias about the centres of mass
    times `factor`, centres of mass unchanged (so m c scales with m), which scales
    each link's inertial parameters (`Chain.link_parameters`, Nori-Frezza eq. (64))
    and hence M(q) and C(q, qd) by `factor`. Kinematics and friction are unchanged.

    Raises TypeError for a plant that is not a `Chain`, ValueError unless `factor`
    is a positive finite number.
    """
    if not isinstance(chain, Chain):
        raise TypeError(f"chain must be a reachkit Chain, got {type(chain).__name__}")
    if not (isinstance(factor, float | int) and np.isfinite(factor) and factor > 0):
        raise ValueError(f"the inertia scale factor must be a positive number, got {factor!r}")
    return eqx.tree_at(
        lambda c: (c.masses, c.inertias), chain, (factor * chain.masses, factor * chain.inertias)
    )
