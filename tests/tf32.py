"""A GPU's TensorFloat-32 products, emulated on any backend: for measurements only.

At JAX's default precision an NVIDIA GPU of the Ampere generation or later computes a
float32 matrix product in TensorFloat-32. ``emulate()`` makes every product traced after
it in this process do the same on a CPU, so that what that arithmetic does to the physics
can be measured where the tests run (``python -m pytest tests/test_physics.py
--emulate-tf32``). It patches JAX's dot_general primitive for the rest of the process, so
it lives with the tests, outside the package, which never calls it.
"""

import jax
import jax.numpy as jnp


_PATCHED = []


def to_tf32(x):
    """x rounded to TensorFloat-32 (10 mantissa bits, to nearest, ties to even) if float32,
    else x. Differentiates as the identity (the rounding is a stop_gradient offset)."""
    if getattr(x, "dtype", None) != jnp.float32:
        return x
    b = jax.lax.bitcast_convert_type(x, jnp.uint32)
    b = (b + jnp.uint32(0xFFF) + ((b >> 13) & jnp.uint32(1))) & jnp.uint32(0xFFFFE000)
    return x + jax.lax.stop_gradient(jax.lax.bitcast_convert_type(b, jnp.float32) - x)


def emulate():
    """Round both float32 operands of every dot_general traced from now on to TensorFloat-32
    (10 mantissa bits, round to nearest even; the product then in float32): what an NVIDIA
    Ampere+ GPU's tensor cores compute for a float32 product at JAX's default precision,
    here on any backend. An upper bound on the GPU's: XLA may compute a small product
    elementwise (exact float32) instead. The operands of ``jnp.linalg.solve``'s own
    products (the box's 3x3 gyroscopic solve) stay float32: its linear-solve rule
    transposes them. Whatever ``env.matmul_precision`` asks; a second call does nothing."""
    from jax._src.lax import lax as lax_internal

    if _PATCHED:
        return

    bind, active = lax_internal.dot_general_p.bind, [True]

    def rounded_bind(lhs, rhs, **params):
        if active[0]:
            lhs, rhs = to_tf32(lhs), to_tf32(rhs)
        return bind(lhs, rhs, **params)

    solve = jnp.linalg.solve

    def float32_solve(a, b):
        active[0] = False
        try:
            return solve(a, b)
        finally:
            active[0] = True

    lax_internal.dot_general_p.bind = rounded_bind
    jnp.linalg.solve = float32_solve
    _PATCHED.append(True)
