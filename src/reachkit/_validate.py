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


#: Symmetry and semidefiniteness tolerance of `check_symmetric_positive_definite`,
#: relative to a matrix's largest entry (at least 1): about 4,500 eps, above the
#: round-off c n eps |A| of forming a product such as L L^T (the eigenvalues of a
#: computed low-rank L L^T can be slightly negative) for n up to a few hundred.
PSD_RTOL = 1e-12


def check_symmetric_positive_definite(name: str, matrices, *, semi: bool = False) -> None:
    """Raise ValueError unless `matrices` (n, n), or each matrix of a stack (..., n, n)
    (named `name[k]` in the message), is symmetric and positive definite (semi:
    positive semidefinite), both to PSD_RTOL max(1, |A|_max): |A - A^T| below it
    entrywise, the eigenvalues above 0 (definite) or above minus it (semidefinite).
    A stack is checked in one batched `eigvalsh` (a horizon of thousands of knots),
    not matrix by matrix; traced values are not checked."""
    if not is_concrete(matrices):
        return
    matrix = np.asarray(matrices, dtype=float)
    stack = matrix.reshape((-1,) + matrix.shape[-2:])
    tolerance = PSD_RTOL * np.maximum(1.0, np.abs(stack).max(axis=(1, 2), initial=0.0))
    asymmetric = np.any(
        np.abs(stack - np.swapaxes(stack, 1, 2)) > tolerance[:, None, None], axis=(1, 2)
    )
    eig = np.linalg.eigvalsh(stack)
    smallest = eig.min(axis=1, initial=np.inf)
    failing = asymmetric | ((smallest < -tolerance) if semi else (smallest <= 0))
    for k in np.flatnonzero(failing)[:1]:
        label = name if matrix.ndim == 2 else f"{name}[{k}]"
        if asymmetric[k]:
            raise ValueError(f"{label} must be symmetric, got {stack[k].tolist()}")
        kind = "positive semidefinite" if semi else "positive definite"
        raise ValueError(f"{label} must be {kind}; its eigenvalues are {eig[k].tolist()}")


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
