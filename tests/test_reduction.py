"""The Ritz (modal truncation) formulation of jaxgear.solve converges to the full model."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

import jaxgear as jg
from jaxgear._build import ritz_basis

DUR = {"duration": 0.006, "transient": 0.01, "sample_rate": 25600.0}


@pytest.fixture(scope="module")
def model(agb_coarse):
    return agb_coarse[1]  # 40 mm casing, built once per session (conftest.py)


def test_static_equilibrium_solves_the_full_nonlinear_problem(model):
    man = jg.LevelFlight(20 * jg.G0)
    q = jg.static_equilibrium(model, man)
    md = np.asarray(model.mesh_dofs)
    from jaxgear.gearbox import base_loads

    r = (model.stiffness_matrix() @ q - model.torque_vector()
         - base_loads(model, man, jnp.zeros(()), q, jnp.zeros_like(q))
         - jnp.zeros_like(q).at[md].set(model.mesh.static_force(q[md])))
    scale = float(jnp.max(jnp.abs(model.torque_vector())))
    assert float(jnp.max(jnp.abs(r))) < 1e-8 * scale


def test_mean_mesh_force_carries_the_input_torque(model):
    q = jg.static_equilibrium(model, jg.LevelFlight(0.0))
    md = np.asarray(model.mesh_dofs)
    F = model.mesh.static_force(q[md])
    g = model.mesh.mesh.geometry
    F_n = float(jnp.linalg.norm(F[0:3]))  # |F_n n| with |n| = 1
    expected = float(model.input_torque / (g.rb1 * jnp.cos(g.beta_b)))
    np.testing.assert_allclose(F_n, expected, rtol=1e-3)


@pytest.mark.slow  # several builds and simulations
def test_modal_truncation_converges_with_the_cutoff(model):
    # the default cut-off (8 kHz) against twice it: summaries within the accuracy targets
    # of the benchmark targets (1 % bearing loads, 2 % DTE RMS)
    basis, omega = ritz_basis(model, 16000.0)
    assert basis.shape[1] > model.n_modes
    fine = dataclasses.replace(model, basis=jnp.asarray(basis), basis_omega=jnp.asarray(omega))
    man = jg.LevelFlight(10 * jg.G0)
    s0 = jg.summarize(jg.simulate(model, man, **DUR))
    s1 = jg.summarize(jg.simulate(fine, man, **DUR))
    for i in range(1, 5):
        k = f"bearing{i}_radial_mean"
        np.testing.assert_allclose(float(s0[k]), float(s1[k]), rtol=1e-2, err_msg=k)
    np.testing.assert_allclose(float(s0["dte_std"]), float(s1["dte_std"]), rtol=2e-2)
    np.testing.assert_allclose(float(s0["dte_mean"]), float(s1["dte_mean"]), rtol=1e-3)


def test_mean_contact_stress_matches_iso_6336_2(model):
    # docs/gear-mesh.md#contact-stress: the mean of the Hertzian stress over time within 10 % of the ISO 6336-2
    # nominal σ_H0 for the same (tangential) load F_t = T1 / r1.
    from jaxgear.gear.iso6336 import sigma_H0

    res = jg.simulate(model, jg.LevelFlight(10 * jg.G0), **DUR)
    s = jg.summarize(res)
    g = model.mesh.mesh.geometry
    F_t = float(model.input_torque) / float(g.r1)
    ref = float(sigma_H0(g, F_t, 206e9, 206e9, 0.3, 0.3))
    got = float(s["contact_stress_mean"])
    assert abs(got / ref - 1.0) < 0.10, f"mean sigma_H {got / 1e6:.1f} MPa vs ISO {ref / 1e6:.1f} MPa"


def test_basis_holds_the_static_mesh_compliance(model):
    """The static mesh correction vector puts the whole quasi-static mesh compliance
    Vᵀ K⁻¹ V in the Ritz basis (docs/solver.md)."""
    from jaxgear._build import mesh_flexibility_captured

    assert abs(mesh_flexibility_captured(model) - 1.0) < 1e-6
