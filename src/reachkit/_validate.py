"""Validation helpers for the public boundary (shapes, finite values, definiteness).

They act only on concrete values: inside `jit` or `vmap` the arguments are tracers
and the checks are skipped, so a validated object can still be built under a
transformation (for example a family of chains vmapped over masses).
"""

from __future__ import annotations

import numpy as np
from jax.core import Tracer


def is_concrete(*values) -> bool:
    """True when no value is a JAX tracer."""
    return not any(isinstance(v, Tracer) for v in values)


def check_shape(name: str, value, shape: tuple) -> None:
    """Raise ValueError unless `value` has `shape` (None in `shape` matches any size)."""
    actual = np.shape(value)
    ok = len(actual) == len(shape) and all(
        e is None or e == a for e, a in zip(shape, actual, strict=True)
    )
    if not ok:
        expected = "(" + ", ".join("*" if e is None else str(e) for e in shape) + ")"
        raise ValueError(f"{name} must have shape {expected}, got {actual}")


def check_finite(name: str, value) -> None:
    """Raise ValueError if `value` holds NaN or infinity."""
    if is_concrete(value) and not np.all(np.isfinite(np.asarray(value))):
        raise ValueError(f"{name} must be finite, got {np.asarray(value)!r}")


def check_positive(name: str, value) -> None:
    """Raise ValueError unless every entry of `value` is > 0."""
    if is_concrete(value) and not np.all(np.asarray(value) > 0):
        raise ValueError(f"{name} must be positive, got {np.asarray(value)!r}")


def check_symmetric_positive_definite(name: str, matrices, *, semi: bool = False) -> None:
    """Raise ValueError unless each matrix of the stack is symmetric positive (semi)definite."""
    if not is_concrete(matrices):
        return
    stack = np.asarray(matrices, dtype=float).reshape((-1,) + np.shape(matrices)[-2:])
    # One batched test for the whole stack (a horizon of thousands of knots), with
    # np.allclose's tolerances per matrix.
    scale = np.maximum(1.0, np.abs(stack).max(axis=(1, 2), initial=0.0))
    transposed = np.swapaxes(stack, 1, 2)
    asymmetric = ~np.all(
        np.isclose(stack, transposed, atol=1e-12 * scale[:, None, None]), axis=(1, 2)
    )
    eig = np.linalg.eigvalsh(stack)
    smallest = eig.min(axis=1, initial=np.inf)
    failing = asymmetric | ((smallest < 0) if semi else (smallest <= 0))
    for k in np.flatnonzero(failing)[:1]:
        if asymmetric[k]:
            raise ValueError(f"{name}[{k}] must be symmetric, got {stack[k].tolist()}")
        kind = "positive semidefinite" if semi else "positive definite"
        raise ValueError(f"{name}[{k}] must be {kind}; its eigenvalues are {eig[k].tolist()}")


def check_limits(lower, upper) -> None:
    """Raise ValueError if some lower joint limit exceeds its upper limit."""
    if is_concrete(lower, upper):
        lo, up = np.asarray(lower), np.asarray(upper)
        bad = np.flatnonzero(lo > up)
        if bad.size:
            raise ValueError(
                f"joint limits must satisfy lower <= upper; joints {bad.tolist()} have "
                f"lower {lo[bad].tolist()} > upper {up[bad].tolist()}"
            )
