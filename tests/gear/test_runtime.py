"""Run-time mesh force (jaxgear.gear.runtime) against the reference GearMesh.force.

The solver evaluates the mesh force through `RuntimeMesh` (Chebyshev-fitted geometry and a
closed-form JVP rule); it must be the same function as `GearMesh.force(...).generalized_force`
— values, Jacobians in q and q̇ (forward and reverse mode) and derivatives with respect to the
mesh parameters — over contact, separation and back-flank states, with and without the
start-up ramp.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgear.gear.geometry import gear_pair
from jaxgear.gear.mesh import AbstractMeshStiffness, Backlash, HarmonicError, gear_mesh
from jaxgear.gear.runtime import RuntimeMesh

DEG = math.pi / 180.0
RPM = 2.0 * math.pi / 60.0


class _DaStiffness(AbstractMeshStiffness):
    """A stiffness that depends on phase and centre-distance offset (exercises k'(Δa))."""

    k0: jax.Array
    slope: jax.Array

    def __call__(self, phase, da):
        return self.k0 * (1.0 + 0.12 * jnp.cos(2 * jnp.pi * phase + 0.3)
                          + 0.03 * jnp.sin(4 * jnp.pi * phase)) * (1.0 + self.slope * da
                                                                   + 2e5 * da**2)

    def mean(self, da):
        return self.k0 * (1.0 + self.slope * da + 2e5 * da**2)


@pytest.fixture(scope="module")
def mesh():
    geom = gear_pair(m_n=4.25e-3, alpha_n=25 * DEG, beta=15 * DEG, z1=23, z2=57, b=0.070)
    err = HarmonicError(amplitudes=[2e-6, 0.7e-6], phases=[0.2, -0.5], runout1=1.5e-6,
                        runout1_phase=0.4, runout2=2.5e-6, runout2_phase=-0.9)
    bl = Backlash(40e-6, runout1=1e-6, runout1_phase=0.7, runout2=2e-6, runout2_phase=-0.2)
    stiff = _DaStiffness(jnp.asarray(1.2e9), jnp.asarray(-400.0))
    return gear_mesh(geom, stiff, omega1=1500 * RPM, gamma=0.3, error=err, backlash=bl,
                     c_m=3.0e3)


def _states(n=12, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        q = 3e-5 * rng.standard_normal(12)
        q[3:6] *= 1e-2 / 3.0  # rotations ~1e-5 rad... lever arms ~0.05 m
        q[9:12] *= 1e-2 / 3.0
        qd = 2e-3 * rng.standard_normal(12)
        t = float(rng.uniform(0.0, 0.05))
        ramp = 1.0 if i % 2 == 0 else float(rng.uniform(0.0, 1.0))
        out.append((t, jnp.asarray(q), jnp.asarray(qd), ramp))
    return out


def _rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _fns(mesh, t, ramp, da_max):
    rt = RuntimeMesh.from_mesh(mesh, da_max)
    ref = lambda q, qd: mesh.force(t, q, qd, ramp).generalized_force
    new = lambda q, qd: rt.generalized_force(t, q, qd, ramp)
    return ref, new


def test_force_equals_reference(mesh):
    """Same generalised force as GearMesh.force, to 1e-10, in and out of contact."""
    gates = []

    @jax.jit  # one compiled program for every state (op by op it costs ~10 s)
    def both(t, q, qd, ramp):
        ref, new = _fns(mesh, t, ramp, 0.06 * 4.25e-3)
        return new(q, qd), ref(q, qd), mesh.force(t, q, qd, ramp).gate

    for t, q, qd, ramp in _states():
        a, b, gate = both(t, q, qd, ramp)
        assert _rel(a, b) < 1e-10
        gates.append(float(gate))
    # the states cover contact (gate ~ 1) and separation (gate ~ 0)
    assert max(gates) > 0.9 and min(gates) < 0.1


@pytest.mark.slow  # jacfwd and jacrev of both forms over many states (~22 s)
def test_jacobians_equal_reference(mesh):
    """∂Q/∂q and ∂Q/∂q̇ by jacfwd and jacrev equal those of the reference to 1e-8."""
    for t, q, qd, ramp in _states(6, seed=1):
        ref, new = _fns(mesh, t, ramp, 0.06 * 4.25e-3)
        for jac in (jax.jacfwd, jax.jacrev):
            Jr = jac(ref, argnums=(0, 1))(q, qd)
            Jn = jac(new, argnums=(0, 1))(q, qd)
            for a, b in zip(Jn, Jr):
                assert _rel(a, b) < 1e-8


@pytest.mark.parametrize("field", ["c_m", "te", "b0", "k0"])
def test_parameter_derivatives_equal_reference(mesh, field):
    """Derivatives w.r.t. mesh parameters (through the fitted run-time form) are exact."""
    where = {
        "c_m": lambda m: m.c_m,
        "te": lambda m: m.error.amplitudes,
        "b0": lambda m: m.backlash.b0,
        "k0": lambda m: m.stiffness.k0,
    }[field]
    t, q, qd, ramp = _states(1, seed=2)[0]
    p0 = where(mesh)

    def ref(p):
        return eqx.tree_at(where, mesh, p).force(t, q, qd, ramp).generalized_force

    def new(p):
        m = eqx.tree_at(where, mesh, p)
        return RuntimeMesh.from_mesh(m, 0.06 * 4.25e-3).generalized_force(t, q, qd, ramp)

    for jac in (jax.jacfwd, jax.jacrev):
        a, b = jax.jit(jac(new))(p0), jax.jit(jac(ref))(p0)  # compiled: op by op is slow
        assert float(np.max(np.abs(b))) > 0.0
        assert _rel(a, b) < 1e-8


def test_fit_error_and_range(mesh):
    """The Chebyshev geometry matches the exact V(Δa) and half-gap change on |Δa| ≤ Δa_max."""
    from jaxgear.gear.geometry import backlash_change
    from jaxgear.gear.runtime import _geometry

    da_max = 0.06 * 4.25e-3
    das = jnp.linspace(-da_max, da_max, 41)

    @jax.jit  # compiled once (op by op the fit and the series cost ~10 s)
    def series(das):
        rt = RuntimeMesh.from_mesh(mesh, da_max)
        V, _, _, _, (bg, _, _) = jax.vmap(lambda d: _geometry(rt, d))(das)
        dV = jax.vmap(lambda d: _geometry(rt, d)[1])(das)
        return V, bg, dV

    @jax.jit
    def exact(das):
        return (jax.vmap(mesh.projection)(das),
                0.5 * jax.vmap(lambda d: backlash_change(mesh.geometry, d))(das),
                jax.vmap(jax.jacfwd(mesh.projection))(das))

    V, bg, dV = series(das)
    V_ex, bg_ex, dV_ex = exact(das)
    assert _rel(V, V_ex) < 1e-13
    assert float(jnp.max(jnp.abs(bg - bg_ex))) < 1e-13 * da_max
    # derivatives of the series = derivatives of the exact functions
    assert _rel(dV, dV_ex) < 1e-9


def test_bad_settings(mesh):
    with pytest.raises(ValueError, match="da_max"):
        RuntimeMesh.from_mesh(mesh, 0.0)
    with pytest.raises(ValueError, match="n_cheb"):
        RuntimeMesh.from_mesh(mesh, 1e-4, n_cheb=2)
