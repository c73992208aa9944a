"""Summaries for any number of bearings (docs/outputs.md): `jg.summary_names(n)` and
`jg.summarize` give one set of `bearing{i}_*` metrics per bearing, i = 1 … n in the model's
bearing order; the four-bearing names (`jg.SUMMARY_NAMES`, both built-in cases) are unchanged.
"""

import dataclasses
import pathlib
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _synthetic import response

import jaxgear as jg
from jaxgear import io

DATA = pathlib.Path(__file__).parent / "data"
F5 = np.array([-1500.0, 2000.0, 0.0])  # N, the fifth bearing's mean load (x, y, z)
A5 = 300.0  # N, amplitude of its x fluctuation at f_m


def _per_bearing(n):
    return ([f"bearing{i}_{c}_mean" for i in range(1, n + 1) for c in ("x", "y", "z", "radial")]
            + [f"bearing{i}_angle_deg" for i in range(1, n + 1)]
            + [f"bearing{i}_radial_p2p" for i in range(1, n + 1)])


def test_summary_names_for_n_bearings():
    assert jg.SUMMARY_NAMES == jg.summary_names(4) == jg.summary_names()
    assert len(jg.SUMMARY_NAMES) == 61  # 4 × 6 bearing metrics + 37 others, as before
    for n in (1, 3, 5, 12):
        names = jg.summary_names(n)
        assert list(names[: 6 * n]) == _per_bearing(n)
        assert names[6 * n:] == jg.SUMMARY_NAMES[24:]  # the rest does not depend on n
        assert len(set(names)) == len(names)
        assert jg.metrics.n_bearings_of(names) == n
        assert {io.summary_units(k) for k in names[: 6 * n]} == {"N", "deg"}
    assert io.summary_description("bearing12_radial_mean", [f"B{i}" for i in range(1, 13)]) \
        == "time mean of the radial load (resultant of x and y) of bearing 12 (B12) (shaft on casing)"
    for bad in (0, -1):
        with pytest.raises(ValueError, match="n_bearings"):
            jg.summary_names(bad)


def _five_bearing_response():
    """The synthetic response (tests/_synthetic.py) with a fifth bearing of known load."""
    r = response()
    w = 2 * np.pi * r.f_mesh * (np.asarray(r.ts) - float(r.ts[0]))
    load5 = np.zeros((r.ts.shape[0], 1, 6))
    load5[:, 0, :3] = F5
    load5[:, 0, 0] += A5 * np.sin(w)
    return r, dataclasses.replace(
        r, bearing_loads=jnp.concatenate([r.bearing_loads, jnp.asarray(load5)], axis=1))


def test_summarize_five_bearings(tmp_path):
    r4, r5 = _five_bearing_response()
    s4, s5 = jg.summarize(r4), jg.summarize(r5)
    assert tuple(s5) == jg.summary_names(5) and tuple(s4) == jg.SUMMARY_NAMES
    # everything the four-bearing summary has is unchanged, bit for bit
    for k in s4:
        assert float(s5[k]) == float(s4[k]), k
    # the fifth bearing: closed forms of the constant + sinusoid (whole mesh periods)
    np.testing.assert_allclose(float(s5["bearing5_x_mean"]), F5[0], rtol=1e-12)
    np.testing.assert_allclose(float(s5["bearing5_y_mean"]), F5[1], rtol=1e-12)
    assert abs(float(s5["bearing5_z_mean"])) < 1e-12
    np.testing.assert_allclose(float(s5["bearing5_angle_deg"]),
                               np.degrees(np.arctan2(F5[1], F5[0])), rtol=1e-12)
    fx = F5[0] + A5 * np.sin(2 * np.pi * r5.f_mesh * (np.asarray(r5.ts) - float(r5.ts[0])))
    radial = np.hypot(fx, F5[1])
    np.testing.assert_allclose(float(s5["bearing5_radial_mean"]), radial.mean(), rtol=1e-12)
    np.testing.assert_allclose(float(s5["bearing5_radial_p2p"]), np.ptp(radial), rtol=1e-9)
    # summary.csv holds the five bearings' columns, in order, and reads back
    path = tmp_path / "summary.csv"
    io.write_summary_csv(path, io.summary_rows(s5, [0.0]))
    (row,) = io.read_summary_csv(path)
    assert list(row) == ["overload_g", *jg.summary_names(5)]
    np.testing.assert_allclose(row["bearing5_x_mean"], F5[0], rtol=1e-12)


@pytest.fixture(scope="module")
def five():
    """A real model with five bearings: a floating fifth bearing on the driving shaft, rigid
    ground."""
    case = jg.load_case(DATA / "agb_coarse_reference_case.toml")
    node = next(n.name for n in case.driving_shaft.nodes if n.kind == "geometric_feature")
    b5 = dataclasses.replace(case.bearings[0], name="B5", shaft_node=node, k_axial=0.0,
                             c_axial=0.0)
    case = dataclasses.replace(case, bearings=(*case.bearings, b5), casing=jg.RigidCasing())
    return jg.build(case)


class IsotropicBearing(jg.AbstractBearing):
    """A bearing without the `k`/`c` diagonals: one radial stiffness, nothing else."""

    name: str = eqx.field(static=True)
    shaft_dofs: tuple[int, ...] = eqx.field(static=True)
    casing_dofs: tuple[int, ...] | None = eqx.field(static=True)
    k_r: jax.Array
    linear: ClassVar[bool] = True

    def force(self, q, qdot, t):
        return self.k_r * q.at[2:].set(0.0)

    def linearise(self, q0):
        return self.k_r * jnp.diag(jnp.array([1.0, 1, 0, 0, 0, 0])), jnp.zeros((6, 6))


@pytest.mark.slow
def test_sensitivity_names_for_any_bearing_type(five):
    b = five.bearings[4]
    iso = IsotropicBearing(name="B5", shaft_dofs=b.shaft_dofs, casing_dofs=b.casing_dofs,
                           k_r=b.k[0])
    model = eqx.tree_at(lambda m: m.bearings, five, (*five.bearings[:4], iso))
    names = jg.sensitivity.parameter_names(model)
    assert "bearing4.k_radial" in names and "bearing5.c_tilt" in jg.sensitivity.parameter_names(five)
    # no stiffness or damping names for the fifth (a geometry name such as its axial position
    # `bearing5.z` may remain: docs/shaft-design.md)
    assert not any(n.startswith(("bearing5.k_", "bearing5.c_")) for n in names)
    with pytest.raises(ValueError, match=r"bearing5.k_radial'.*IsotropicBearing.*no diagonal 'k'"):
        jg.sensitivity.resolve_parameters("bearing5.k_radial", model, jg.LevelFlight(0.0))
    # the fifth bearing's metrics are known metrics of this model (not of a four-bearing one)
    jg.sensitivity.metric_function(model, jg.LevelFlight(0.0), ["bearing5_radial_mean"],
                                   ["bearing1.k_radial"])
    with pytest.raises(ValueError, match="unknown metric 'bearing6_x_mean'"):
        jg.sensitivity.metric_function(model, jg.LevelFlight(0.0), ["bearing6_x_mean"],
                                       ["bearing1.k_radial"])


@pytest.mark.slow
def test_five_bearing_model_summaries(five):
    """Per-bearing summaries of all five bearings; the five carry the static load."""
    model = five
    a = 20 * jg.G0
    res = jg.simulate(model, jg.LevelFlight(a), duration=0.004, transient=0.002)
    assert res.result == jg.RESULTS.successful
    s = jg.summarize(res)
    assert tuple(s) == jg.summary_names(5)
    for i in range(1, 6):
        np.testing.assert_allclose(float(s[f"bearing{i}_x_mean"]),
                                   float(jnp.mean(res.bearing_loads[:, i - 1, 0])), rtol=1e-12)
    assert float(s["bearing5_z_mean"]) == 0.0  # floating: no axial load
    assert abs(float(s["bearing5_radial_mean"])) > 100.0  # it does carry radial load
    mass = sum(float((sub.R.T @ sub.M @ sub.R)[0, 0]) for sub in model.substructures)
    # in the static equilibrium the solve starts from, the five bearings carry the shafts'
    # d'Alembert load (the window means also hold the vibration's inertia, which a 4 ms
    # window does not average out)
    q_s = res.q_static
    F = sum(np.asarray(b.load(q_s, jnp.zeros_like(q_s)))[:3] for b in model.bearings)
    np.testing.assert_allclose(F, -mass * np.array([a, jg.G0, 0.0]), rtol=0,
                               atol=1e-6 * mass * jg.G0)
