"""Vectorizable float64 sin and cos for the batched inner loops.

XLA's CPU backend evaluates float64 sin and cos one element at a time (a library
call per element, an order of magnitude dearer than its vectorized exp;
`reachkit.benchmarks.trig` measures both), while a polynomial written in jnp
operations vectorizes along the array's inner axis. `sincos` is fdlibm's (Sun
Microsystems' freely distributable libm, the reference of most C libraries):
Cody-Waite reduction of x by pi/2 in parts of 33 bits carried as a double-double
(e_rem_pio2.c's medium case) and the minimax polynomials of __kernel_sin and
__kernel_cos on [-pi/4, pi/4] with the reduction's tail. Its error is fdlibm's, below
1 ulp of the true value for |x| <= REDUCTION_MAX (tested against NumPy's extended
precision); beyond it the reduction loses bits, so it is meant for angles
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

#: |x| up to which `sincos` is within 1 ulp (tested): k = round(2 x / pi) times each
#: 33-bit part of pi/2 is exact for k < 2^20, and the subtractions' rounding stays
#: below the polynomials' error while k is small (fdlibm switches to a longer
#: reduction for large arguments).
REDUCTION_MAX = 2.0**13

# pi/2 in parts of 33 bits and their tails (fdlibm e_rem_pio2.c): pio2_1, pio2_1t;
# pio2_2, pio2_2t; pio2_3, pio2_3t. pio2_j + pio2_jt is pi/2 minus the parts before it.
_PIO2 = (
    (1.57079632673412561417e00, 6.07710050650619224932e-11),
    (6.07710050630396597660e-11, 2.02226624879595063154e-21),
    (2.02226624871116645580e-21, 8.47842766036889956997e-32),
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


def _exponent(x):
    """The biased exponent field of float64 x (its high word >> 20, sign cleared)."""
    bits = jax.lax.bitcast_convert_type(x, jnp.uint64)
    return ((bits >> jnp.uint64(52)) & jnp.uint64(0x7FF)).astype(jnp.int32)


def _reduce(x):
    """(k, y0, y1): x = k pi/2 + y0 + y1, |y0| <~ pi/4, y1 the tail of y0: fdlibm
    e_rem_pio2.c's medium case (every k pio2_j is exact for k < 2^20). Each iteration
    subtracts the next part of pi/2 from r and carries the rounding in w; the next one
    starts from r alone, which is exact only after a cancellation, so as in fdlibm the
    second iteration is taken where y0 lost more than 16 bits to cancellation against
    x and the third where it lost more than 49 (branch-free: all three are computed)."""
    k = jnp.round(x * _TWO_OVER_PI)
    r = x - k * _PIO2[0][0]
    w = k * _PIO2[0][1]
    exponent = _exponent(x)
    for (part, tail), lost in zip(_PIO2[1:], (16, 49), strict=True):
        t, product = r, k * part
        refined = t - product
        needed = exponent - _exponent(r - w) > lost
        w = jnp.where(needed, k * tail - ((t - refined) - product), w)
        r = jnp.where(needed, refined, r)
    y0 = r - w
    return k, y0, (r - y0) - w


def _kernel_sin(x, y):
    """sin(x + y), |x| <= pi/4, y the tail of x (fdlibm k_sin.c)."""
    z = x * x
    v = z * x
    r = _horner(z, _SIN[1:])
    return x - ((z * (0.5 * y - v * r) - y) - v * _SIN[0])


def _kernel_cos(x, y):
    """cos(x + y), |x| <= pi/4, y the tail of x (fdlibm k_cos.c). For |x| >= 0.3 the
    leading 1 - x^2 / 2 is split at qx, |x| / 4 cut to its high 32 bits (0.28125 above
    0.78125), so that 1 - qx and x^2 / 2 - qx are exact."""
    z = x * x
    r = z * _horner(z, _COS)
    high = jax.lax.bitcast_convert_type(jnp.abs(x), jnp.uint64) & jnp.uint64(0xFFFFFFFF00000000)
    quarter = 0.25 * jax.lax.bitcast_convert_type(high, jnp.float64)
    qx = jnp.where(jnp.abs(x) < 0.3, 0.0, jnp.where(jnp.abs(x) > 0.78125, 0.28125, quarter))
    return (1.0 - qx) - ((0.5 * z - qx) - (z * r - x * y))


@jax.custom_jvp
def sincos(x) -> tuple[Array, Array]:
    """(sin x, cos x) of float64 x (any shape), within 1 ulp for |x| <= REDUCTION_MAX
    (module docstring). Differentiable: d sin = cos dx, d cos = -sin dx."""
    x = jnp.asarray(x, jnp.float64)
    k, y0, y1 = _reduce(x)
    sin_r, cos_r = _kernel_sin(y0, y1), _kernel_cos(y0, y1)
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
