"""Array type aliases used in jaxgear signatures (jaxtyping)."""

from jaxtyping import Array, ArrayLike, Bool, Float, Int

RealScalar = Float[Array, ""]
RealScalarLike = float | Float[ArrayLike, ""]
Vector = Float[Array, " n"]
Matrix = Float[Array, "n n"]

__all__ = ["Array", "ArrayLike", "Bool", "Float", "Int", "Matrix", "RealScalar", "RealScalarLike", "Vector"]
