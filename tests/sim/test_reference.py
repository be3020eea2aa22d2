"""The continuous-time reference (diffrax Dopri8): closed forms, bounds, jit, errors.

Error bound: the step-size controller keeps each step's local error estimate below
atol + rtol |x| = (1 + max |x|) 1e-12 at the defaults; summed over the N steps a
problem takes and amplified at most by the growth G = max_t |expm(A t)| of its flow,
the global error is below N (1 + max |x|) 1e-12 G. Each test states its N (diffrax's
step count, the restart at every saved time included), max |x| and G. The
embedded estimate is of 7th order and the solution of 8th, so the errors measured are
far below the bounds (noted beside each). The closed forms come from
`scipy.linalg.expm` or are elementary (round-off, ~1e-15).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.linalg import expm

import reachkit  # noqa: F401  (enables float64)
from reachkit.plants import LinearPlant
from reachkit.sim import closed_loop_reference, reference_solution


class AffineFeedback(eqx.Module):
    """u = offset - gain @ x: a pytree, so every call with the same shapes shares one
    compiled reference (diffeqsolve's jit traces its arrays)."""

    gain: jax.Array
    offset: jax.Array

    def __call__(self, x, t):
        return self.offset - self.gain @ x


def feedback(gain, offset=0.0):
    return AffineFeedback(jnp.atleast_2d(jnp.asarray(gain, jnp.float64)), jnp.full(1, offset))


OMEGA = 2 * np.pi  # rad/s
DOUBLE_INTEGRATOR = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
TIMES = np.linspace(0.0, 1.0, 6)  # s
X0 = np.array([0.4, -0.3])


def states_at(plant, control, x0=X0):
    return np.asarray(closed_loop_reference(plant, control, x0, TIMES[-1], saveat_times=TIMES))


def test_harmonic_oscillator_matches_its_closed_form():
    """q'' = -omega^2 q over one period: q = q0 cos(w t) + v0 / w sin(w t). N = 35,
    max |x| = 2.6, G = omega = 6.3: bound 8e-10 (4.8e-13 measured)."""
    plant = LinearPlant([[0.0, 1.0], [-(OMEGA**2), 0.0]], [[0.0], [1.0]])
    states = states_at(plant, feedback([[0.0, 0.0]]))
    q0, v0 = X0
    c, s = np.cos(OMEGA * TIMES), np.sin(OMEGA * TIMES)
    exact = np.stack([q0 * c + v0 / OMEGA * s, -q0 * OMEGA * s + v0 * c], axis=-1)
    np.testing.assert_allclose(states, exact, rtol=0, atol=8e-10)


def test_double_integrator_under_linear_feedback_matches_expm():
    """u = -K x on q'' = u: x(t) = expm((A - B K) t) x0 (poles at -2 +- 1j). N = 20,
    max |x| = 0.5, G = 1.2: bound 4e-11 (2.9e-14 measured)."""
    A, B = DOUBLE_INTEGRATOR
    K = np.array([[5.0, 4.0]])
    states = states_at(LinearPlant(A, B), feedback(K))
    exact = np.stack([expm((A - B @ K) * t) @ X0 for t in TIMES])
    np.testing.assert_allclose(states, exact, rtol=0, atol=4e-11)


def test_saturated_constant_input_moves_at_the_bound():
    """u = 3 clipped to u_max = 1 on q'' = u: q = q0 + v0 t + t^2 / 2, v = v0 + t. The
    closed form is a polynomial (degree 2), which Dopri8 integrates exactly: round-off
    only (6e-17 measured)."""
    A, B = DOUBLE_INTEGRATOR
    plant = LinearPlant(A, B, u_min=-1.0, u_max=1.0)
    states = states_at(plant, feedback([[0.0, 0.0]], offset=3.0))
    q0, v0 = X0
    exact = np.stack([q0 + v0 * TIMES + 0.5 * TIMES**2, v0 + TIMES], axis=-1)
    np.testing.assert_allclose(states, exact, rtol=0, atol=1e-14)


def test_time_dependent_field_from_a_nonzero_start_time():
    """x' = [cos t, x_2] from t0 = 0.5, x(t0) = [1, 1]: x(t1 = 1.5) = [sin t1 - sin t0 + 1,
    e]. N = 7, max |x| = e, G = e: bound 7e-11 (1.0e-13 measured)."""

    def field(x, t):
        return jnp.stack([jnp.cos(t), x[1]])

    t0, t1 = 0.5, 1.5
    end = reference_solution(field, jnp.array([1.0, 1.0]), t1, t0=t0)
    np.testing.assert_allclose(end, [np.sin(t1) - np.sin(t0) + 1.0, np.e], rtol=0, atol=7e-11)


def test_reference_is_jittable_with_traced_state_time_and_tolerance():
    """Under jit x0, t1 and rtol are traced: one compilation serves every value, and
    the jitted solution equals the eager one. The bound is the feedback test's."""
    A, B = DOUBLE_INTEGRATOR
    plant, control = LinearPlant(A, B), feedback([[5.0, 4.0]])

    @jax.jit
    def final(x0, t1, rtol):
        return closed_loop_reference(plant, control, x0, t1, rtol=rtol)

    for t1 in (0.5, 1.0):
        exact = expm((A - B @ np.array([[5.0, 4.0]])) * t1) @ X0
        np.testing.assert_allclose(final(X0, t1, 1e-12), exact, rtol=0, atol=4e-11)
    assert final._cache_size() == 1
    eager = closed_loop_reference(plant, control, X0, 1.0)
    np.testing.assert_allclose(final(X0, 1.0, 1e-12), eager, rtol=0, atol=1e-14)
    # A looser tolerance is a looser solution: the error grows, but stays near rtol.
    loose = np.abs(final(X0, 1.0, 1e-6) - eager).max()
    assert 1e-12 < loose < 1e-5


def test_too_few_steps_is_an_error():
    A, B = DOUBLE_INTEGRATOR
    with pytest.raises(Exception, match="max_steps"):
        closed_loop_reference(LinearPlant(A, B), feedback([[5.0, 4.0]]), X0, 1.0, max_steps=2)


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"field": "f"}, TypeError, "field must be a callable"),
        ({"x0": np.zeros((2, 2))}, ValueError, r"x0 must have shape \(\*\)"),
        ({"x0": np.array([np.nan, 0.0])}, ValueError, "x0 must be finite"),
        ({"t1": 0.0}, ValueError, "t0 < t1"),
        ({"t1": np.inf}, ValueError, "t0 < t1"),
        ({"t1": np.ones(2)}, ValueError, "t0 and t1 must be scalars"),
        ({"rtol": 0.0}, ValueError, "rtol must be a positive"),
        ({"atol": -1.0}, ValueError, "atol must be a positive"),
        ({"max_steps": 0}, ValueError, "max_steps must be a positive integer"),
        ({"saveat_times": [0.5, 0.2]}, ValueError, "saveat_times must be non-decreasing"),
        ({"saveat_times": [0.5, 2.0]}, ValueError, r"in \[t0, t1\]"),
        ({"saveat_times": [[0.5]]}, ValueError, r"saveat_times must have shape \(\*\)"),
    ],
)
def test_reference_solution_validates_its_arguments(kwargs, error, match):
    args = {"field": lambda x, t: -x, "x0": np.zeros(2), "t1": 1.0} | kwargs
    field, x0, t1 = args.pop("field"), args.pop("x0"), args.pop("t1")
    with pytest.raises(error, match=match):
        reference_solution(field, x0, t1, **args)


def test_closed_loop_reference_validates_its_arguments():
    A, B = DOUBLE_INTEGRATOR
    plant = LinearPlant(A, B)
    with pytest.raises(TypeError, match="plant must be an AbstractPlant"):
        closed_loop_reference("plant", feedback([[0.0, 0.0]]), X0, 1.0)
    with pytest.raises(TypeError, match="control must be a callable"):
        closed_loop_reference(plant, np.zeros(1), X0, 1.0)
    with pytest.raises(ValueError, match=r"x0 must have shape \(2\)"):
        closed_loop_reference(plant, feedback([[0.0, 0.0]]), np.zeros(3), 1.0)
