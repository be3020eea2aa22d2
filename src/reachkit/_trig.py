"""Vectorizable float64 sin and cos for the batched inner loops.

XLA's CPU backend evaluates float64 sin and cos one element at a time (a library
call per element, an order of magnitude dearer than its vectorized exp;
`reachkit.benchmarks.trig` measures both), while a polynomial written in jnp
operations vectorizes along the array's inner axis. `sincos` is fdlibm's (Sun
Microsystems' freely distributable libm, the reference of most C libraries):
Cody-Waite reduction of x by pi/2 in four parts (e_rem_pio2.c's medium case) and the
minimax polynomials of __kernel_sin and __kernel_cos on [-pi/4, pi/4]. Its error is
within 2 ulp of the correctly rounded value for |x| <= REDUCTION_MAX (tested against
NumPy); beyond it the reduction loses bits, so it is meant for angles
(joint angles, swivel angles), not for arbitrary arguments. It pays where the angles
lie along a long inner axis (a batch of joint angles under vmap); along an axis of
a few entries its polynomial runs unvectorized. Its users are the HOAP-2 arm's
target-manifold sampling (hundreds of swivel angles per target) and eq. (28)'s
modulation. `Chain`'s kinematics keep XLA's sin and cos: there the polynomial
would be inlined at every joint of every compiled model (and again by autodiff),
for a gain in the sweep's block within its noise. The same approach for atan2
(fdlibm s_atan.c) measured slower than XLA's inside the manifold sampling, so atan2
and arccos stay XLA's.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

#: |x| up to which `sincos` is within 2 ulp (tested): k = round(2 x / pi) times each
#: 33-bit part of pi/2 is exact for k < 2^20, and the subtractions' rounding stays
#: below the polynomials' error while k is small (fdlibm switches to a longer
#: reduction for large arguments).
REDUCTION_MAX = 2.0**13

# pi/2 in three parts of 33 bits and the tail of the third (fdlibm e_rem_pio2.c: pio2_1,
# pio2_2, pio2_3, pio2_3t): without the tail, x near a multiple of pi (sin x of order
# 1e-16) loses ulps to k 8.5e-32.
_PIO2 = (
    1.57079632673412561417e00,
    6.07710050630396597660e-11,
    2.02226624871116645580e-21,
    8.47842766036889956997e-32,
)
_TWO_OVER_PI = 6.36619772367581382433e-01

# fdlibm k_sin.c and k_cos.c, on [-pi/4, pi/4].
_SIN = (
    -1.66666666666666324348e-01,
    8.33333333332248946124e-03,
    -1.98412698298579493134e-04,
    2.75573137070700676789e-06,
    -2.50507602534068634195e-08,
    1.58969099521155010221e-10,
)
_COS = (
    4.16666666666666019037e-02,
    -1.38888888888741095749e-03,
    2.48015872894767294178e-05,
    -2.75573143513906633035e-07,
    2.08757232129817482790e-09,
    -1.13596475577881948265e-11,
)


def _horner(z, coefficients):
    result = coefficients[-1]
    for c in reversed(coefficients[:-1]):
        result = result * z + c
    return result


@jax.custom_jvp
def sincos(x) -> tuple[Array, Array]:
    """(sin x, cos x) of float64 x (any shape), within 2 ulp for |x| <= REDUCTION_MAX
    (module docstring). Differentiable: d sin = cos dx, d cos = -sin dx."""
    x = jnp.asarray(x, jnp.float64)
    k = jnp.round(x * _TWO_OVER_PI)
    r = x
    for part in _PIO2:
        r = r - k * part
    z = r * r
    sin_r = r + r * z * _horner(z, _SIN)
    cos_r = 1.0 - 0.5 * z + z * z * _horner(z, _COS)
    quadrant = jnp.mod(k, 4.0)
    swap = (quadrant == 1.0) | (quadrant == 3.0)
    sin_x = jnp.where(swap, cos_r, sin_r)
    cos_x = jnp.where(swap, sin_r, cos_r)
    sin_x = jnp.where(quadrant >= 2.0, -sin_x, sin_x)
    cos_x = jnp.where((quadrant == 1.0) | (quadrant == 2.0), -cos_x, cos_x)
    # sin(-0) = -0 (the reduction turns -0 into +0).
    return jnp.where(x == 0, x, sin_x), cos_x


@sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    s, c = sincos(x)
    return (s, c), (c * dx, -s * dx)


def sin(x) -> Array:
    return sincos(x)[0]


def cos(x) -> Array:
    return sincos(x)[1]
