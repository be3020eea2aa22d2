"""Shared fixtures: seeded random serial chains and a named closeness assertion."""

from __future__ import annotations

import functools
import os
import shutil
import tempfile
from typing import TYPE_CHECKING

import equinox as eqx
import jax
import numpy as np
import pytest

import reachkit  # noqa: F401  (enables float64 in JAX)

if TYPE_CHECKING:
    from reachkit.plants.chain import Chain


#: The environment variable that hands the run's compilation cache to the xdist workers.
CACHE_VARIABLE = "REACHKIT_TEST_COMPILATION_CACHE"
_CACHE_OWNER = pytest.StashKey[str]()


def pytest_configure(config):
    """One persistent JAX compilation cache for the whole run, in a fresh temporary
    folder that the controller creates (the xdist workers, started after this hook,
    inherit its path) and removes at the end. `_release_compiled_code` drops the
    executables after each module; with the cache, a program that another module or
    the other worker has already compiled (the same HLO) is loaded instead of compiled
    again. Every run starts empty, so a clean clone and a second local run take the
    same time."""
    if CACHE_VARIABLE not in os.environ:
        os.environ[CACHE_VARIABLE] = tempfile.mkdtemp(prefix="reachkit-compilation-")
        config.stash[_CACHE_OWNER] = os.environ[CACHE_VARIABLE]
    jax.config.update("jax_compilation_cache_dir", os.environ[CACHE_VARIABLE])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def pytest_unconfigure(config):
    folder = config.stash.get(_CACHE_OWNER, None)
    if folder is not None:
        shutil.rmtree(folder, ignore_errors=True)
        del os.environ[CACHE_VARIABLE]


def make_random_chain(
    rng: np.random.Generator,
    joint_types: tuple[str, ...],
    *,
    massless: tuple[int, ...] = (),
    friction: bool = True,
    gravity: bool = True,
) -> Chain:
    """A chain with random unit axes, placements, tip, inertias, friction and gravity.

    Links listed in `massless` get mass 0 and zero inertia (as in a spherical
    shoulder); every other link a random mass in [0.2, 5] kg, centre of mass
    within 0.3 m of its joint and a random symmetric positive definite inertia.
    """
    from scipy.spatial.transform import Rotation

    from reachkit.plants.chain import Chain

    n = len(joint_types)
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    a = rng.normal(size=(n, 3, 3))
    inertias = 0.05 * a @ np.swapaxes(a, -1, -2) + 0.01 * np.eye(3)
    masses = rng.uniform(0.2, 5.0, n)
    coms = rng.uniform(-0.3, 0.3, (n, 3))
    for i in massless:
        masses[i], coms[i], inertias[i] = 0.0, 0.0, 0.0
    return Chain(
        tuple(str(t) for t in joint_types),
        axes,
        Rotation.random(n, rng).as_matrix(),
        rng.uniform(-0.5, 0.5, (n, 3)),
        masses,
        coms,
        inertias,
        tip_rotation=Rotation.random(1, rng).as_matrix()[0],
        tip_translation=rng.uniform(-0.3, 0.3, 3),
        gravity_vector=rng.uniform(-10.0, 10.0, 3) if gravity else np.zeros(3),
        friction=rng.uniform(0.0, 2.0, n) if friction else None,
        name="random chain",
    )


def assert_close(name: str, actual, expected, *, rtol: float = 1e-9) -> None:
    """Assert |actual - expected| <= rtol * max(1, max |expected|), naming `name` if not."""
    actual = np.atleast_1d(np.asarray(actual, dtype=float))
    expected = np.atleast_1d(np.asarray(expected, dtype=float))
    assert actual.shape == expected.shape, (
        f"{name}: shape {actual.shape}, expected {expected.shape}"
    )
    # Non-finite references (infinite joint limits) must be matched exactly.
    finite = np.isfinite(expected)
    same = (actual == expected) | (np.isnan(actual) & np.isnan(expected))
    assert np.all(finite | same), f"{name}: ours {actual}, reference {expected}"
    with np.errstate(invalid="ignore"):
        error = np.abs(np.where(finite, actual - expected, 0.0))
    error[np.isnan(error)] = np.inf
    bound = rtol * max(1.0, float(np.abs(expected[finite]).max(initial=0.0)))
    worst = np.unravel_index(np.argmax(error), error.shape)
    assert error.max(initial=0.0) <= bound, (
        f"{name} disagrees: max error {error.max():.3e} > {bound:.3e} at index {worst} "
        f"(ours {actual[worst]!r}, reference {expected[worst]!r})"
    )


@functools.cache
def jit_chain_function(fn):
    """`fn(chain, *arrays)` jitted, with XLA's backend optimisation off.

    Compiling dominates these tests and every joint-type pattern compiles anew;
    without backend optimisation XLA compiles 2-3x faster and computes the same
    IEEE arithmetic. Chains with the same static fields share a compilation.
    """

    @functools.partial(
        jax.jit, static_argnums=0, compiler_options={"xla_backend_optimization_level": 0}
    )
    def run(static, arrays, *args):
        return fn(eqx.combine(arrays, static), *args)

    def call(chain, *args):
        arrays, static = eqx.partition(chain, eqx.is_array)
        return run(static, arrays, *args)

    return call


@pytest.fixture(scope="session")
def fast_jit():
    """`fast_jit(fn)(chain, *arrays)`: see `jit_chain_function` (cached per `fn`)."""
    return jit_chain_function


@pytest.fixture(scope="session")
def random_chain():
    """Factory `random_chain(rng, joint_types, *, massless=(), friction=True, gravity=True)`."""
    return make_random_chain


@pytest.fixture(scope="session")
def close():
    """`close(name, actual, expected, *, rtol=1e-9)`: relative closeness, naming the quantity."""
    return assert_close


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_code():
    """Drop JAX's compiled executables after each test module. Without it a whole run
    of the suite crashed XLA's compiler with a segmentation fault, twice at the same
    test, 6.5 minutes in; with it the run passes. (Our guess at the cause: the memory
    mappings that every live executable holds, against vm.max_map_count = 65530.)"""
    yield
    jax.clear_caches()
