"""reachkit: bio-inspired control of redundant limbs.

Importing reachkit enables 64-bit floats in JAX: the chain dynamics are compared
with Pinocchio to 1e-9, which single precision cannot reach.
"""

import jax

jax.config.update("jax_enable_x64", True)

from ._version import __version__ as __version__  # noqa: E402
