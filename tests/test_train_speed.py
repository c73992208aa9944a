"""A gear train's speed is stored once: `eqx.tree_at` on `Gearbox.speed` reaches every mesh
(their mesh frequencies and the derivative of each with respect to the speed by hand)."""

import math

import equinox as eqx
import jax
import pytest
from _train_fixtures import idler_train

from jaxgear import build_train


def test_speed_change_reaches_every_mesh():
    z = (23, 41, 57)
    model = build_train(idler_train(teeth=z, gammas=(0.0, 60.0)))
    w0 = float(model.speed)
    assert [float(el.mesh.f_m) for el in model.meshes] == pytest.approx(model.mesh_frequencies)
    fast = eqx.tree_at(lambda m: m.speed, model, 1.1 * model.speed)
    f = [float(el.mesh.f_m) for el in fast.meshes]
    assert f == pytest.approx([1.1 * v for v in model.mesh_frequencies], rel=1e-14)
    # the idler drives mesh 2 at −w z1/z2: its omega1 follows the speed with that ratio
    assert float(fast.meshes[1].mesh.omega1) == pytest.approx(-1.1 * w0 * z[0] / z[1], rel=1e-14)

    def f_m2(w):
        return eqx.tree_at(lambda m: m.speed, model, w).meshes[1].mesh.f_m

    # f_m2 = z_idler |w z1/z_idler| / 2π = z1 |w| / 2π
    assert float(jax.grad(f_m2)(model.speed)) == pytest.approx(z[0] / (2 * math.pi), rel=1e-12)
