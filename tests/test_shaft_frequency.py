"""The frequency-margin constraint follows the lowest mode, whatever its shape (fast tier).

Moving the driven shaft's bearing 3 by 20 mm (inside the design study's bounds) takes the
driven shaft through a veering of its two lowest bending modes on rigid supports: the shape
of the nominal first mode is then mostly that of the second mode (MAC 0.68 against 0.32). A
constraint that followed the nominal first mode, by its shape or by its index in the nominal
ordering of shapes, would check the 909 Hz mode; the first natural frequency is 747 Hz.
`FrequencyMargin` takes every mode and a smooth maximum of the per-mode margins, so it
checks the lowest. The reference is an independent NumPy build of the moved shaft
(`shaft_fe` + `condense_shaft`) and `scipy.linalg.eigh`.
"""

from types import SimpleNamespace

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import jaxgear as jg
from jaxgear import geometry as geo
from jaxgear.design import _bending_frequencies
from jaxgear.fe.shaft import condense_shaft, shaft_fe


def _plane_modes(shaft):
    """NumPy: x–z bending modes of the condensed shaft, bearing translations held."""
    fe = shaft_fe([(s.length, s.d_outer, s.d_inner) for s in shaft.segments], shaft.material.E,
                  shaft.material.nu, shaft.material.rho,
                  required_z=[n.z for n in shaft.nodes] + [d.z for d in shaft.disks],
                  max_element_length=shaft.element_length)
    sub = condense_shaft(fe, [(n.name, n.kind, n.z) for n in shaft.nodes],
                         [(d.name, d.z, d.mass, d.Id, d.Ip) for d in shaft.disks],
                         name="driven", origin=(0.0, 0.0, 0.0))
    brg = {n.name for n in shaft.nodes if n.kind == "bearing"}
    keep = [j for i, n in enumerate(sub.node_names)
            for j in ((6 * i, 6 * i + 4) if n not in brg else (6 * i + 4,))]
    K = np.asarray(sub.stiffness)[np.ix_(keep, keep)]
    M = np.asarray(sub.M)[np.ix_(keep, keep)]
    lam, V = scipy.linalg.eigh(0.5 * (K + K.T), 0.5 * (M + M.T))
    return np.sqrt(lam) / (2 * np.pi), V, M


def test_frequency_margin_follows_the_lowest_mode_through_a_veering(agb_coarse):
    _, model = agb_coarse
    key = geo.geometry_keys(model, "bearing3.z")
    z_new = geo.nominal_value(model, key) + 0.020
    _, V0, _ = _plane_modes(model.case.driven_shaft)
    f1, V1, M1 = _plane_modes(geo.rebuild_case(model, {key: z_new}).driven_shaft)
    # the nominal first mode's shape now lives mostly in the second mode
    mac = (V0[:, 0] @ M1 @ V1[:, :2]) ** 2 / ((V0[:, 0] @ M1 @ V0[:, 0]) * np.sum(V1[:, :2] * (M1 @ V1[:, :2]), 0))
    assert mac[1] > 0.6 and mac[0] < 0.4, mac
    tracked = f1[int(np.argmax(mac))]
    assert tracked > 1.15 * f1[0]

    moved = eqx.filter_jit(lambda m, z: geo.with_geometry(m, {key: z}, basis="nominal"))(
        model, jnp.asarray(z_new))
    f_jax = np.asarray(eqx.filter_jit(_bending_frequencies)(moved, 1))
    np.testing.assert_allclose(f_jax, f1, rtol=1e-8)
    c = jg.FrequencyMargin("driven", margin=0.2)
    for f_mesh in (0.7 * f1[0], 0.9 * f1[0]):
        pt = SimpleNamespace(f_modes=(None, jnp.asarray(f_jax)), f_mesh=float(f_mesh))
        g = float(c(pt))
        g_lowest = 1.2 * f_mesh / f1[0] - 1.0
        g_tracked = 1.2 * f_mesh / tracked - 1.0
        # the smooth maximum is the lowest mode's margin (the other modes are far below it)
        assert g_lowest - 1e-8 <= g <= g_lowest + c.temperature * np.log(2) + 1e-8
        assert abs(g - g_tracked) > 0.1
    # at 0.9 f1 the lowest mode violates the margin: the tracked mode would pass it
    assert 1.2 * 0.9 * f1[0] / tracked - 1.0 < 0 < float(c(pt))


def test_frequency_margin_smooth_across_a_crossing():
    """Two modes exchanging the lowest place: the constraint is a continuous, smooth upper
    bound of the exact maximum, within τ ln 2 of it."""
    c = jg.FrequencyMargin("driving", margin=0.1, temperature=0.005)
    ts = np.linspace(-1, 1, 201)
    g = np.asarray([float(c(SimpleNamespace(f_modes=(jnp.asarray([1000.0 + 50 * t, 1000.0 - 50 * t,
                                                                   3000.0]), None),
                                             f_mesh=850.0))) for t in ts])
    exact = 1.1 * 850.0 / (1000.0 - 50 * np.abs(ts)) - 1.0
    assert np.all(g >= exact - 1e-12) and np.all(g <= exact + 0.005 * np.log(2) + 1e-12)
    assert np.max(np.abs(np.diff(g, 2))) < 2e-4  # no kink at t = 0 (the exact max: 9e-4)


def test_bad_temperature():
    with pytest.raises(ValueError, match="temperature=0.0 must be > 0"):
        jg.FrequencyMargin("driven", 0.2, temperature=0.0)


