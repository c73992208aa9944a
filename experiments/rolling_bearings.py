"""The reference studies redone with rolling-element bearings (docs/bearings.md).

Three parts, each written to `experiments/out/rolling_bearings/<part>/` (CSV tables and a
Markdown summary `README.md` quoted in experiments/README.md):

- `overload`: the AGB with rolling bearings (`agb_rolling`: 6208 + NU208, NU210 + 6210) over
  the overload envelope −50 … +50 g along body x. Statics at every 10 g (bearing loads, the
  radial stiffness of each bearing from `jax.jacfwd` at the loaded state, Δa, the mean mesh
  force, ISO 281 L10h and the load-distribution L10r), and a vmapped simulation at
  −50, −30, 0, +30, +50 g against the linear-bearing `agb` (casing x acceleration, DTE,
  dynamic bearing-load p2p, life over the window).
- `rig`: the centrifuge rig with four 6204 ball bearings at 0, 10, 20 and 30 g
  (`jaxgear.RotatingBase`, 7.8 m arm) for three operating clearances: 0, 6 µm (normal, CN)
  and 30 µm (large, C4): the line table of the casing x acceleration (mesh harmonics, the
  ball-pass line Z f_c and the shaft lines) and the static radial stiffness, over the case's
  80 ms window after 40 ms (`--duration`, `--transient` change it), with the solver steps.
- `quicktry`: the README's rig quick try (level-flight overloads along x, 6 µm) looked at
  closely: the casing RMS over the quick try's 10 ms window and over 160 ms, the 10 ms block
  RMS (the modulation at the driven bearings' ball-pass frequency), the same at 10 g with
  rtol 1e-7, and the driven bearings' stiffness along the mesh's line of action over one
  ball pass at each overload.
- `design`: the bearing design study with the variables a designer chooses: a continuous
  size factor `s` per shaft (every bearing dimension × s, C × s^1.8 ball / s^1.85 roller,
  C0 × s², mass × s³) and the clearance of each bearing, maximising the minimum L10h over
  the overload envelope (statics at −50, −25, 0, 25, 50 g; a smooth minimum) minus a mass
  penalty, with optax (Adam).

The casing is meshed at 40 mm (the coarse model of the tests) to keep the runs short on a
shared machine; the part `--mesh` option changes it. Run from the repository root:

    python experiments/rolling_bearings.py overload|rig|design|all
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import jaxgear as jg
from jaxgear.life import static_life
from jaxgear.metrics import amplitude_spectrum

OUT = pathlib.Path(__file__).resolve().parent / "out" / "rolling_bearings"
ARM_RADIUS = 7.8
SPEEDS_RPM = (0.0, 33.8, 47.9, 58.6)


def _coarse(case, mesh):
    return dataclasses.replace(case, casing=dataclasses.replace(case.casing, mesh_size=mesh))


def _table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(rows_i) + " |" for rows_i in rows]
    return "\n".join(out)


def _write(part, text, csv_rows=None, header=None):
    d = OUT / part
    d.mkdir(parents=True, exist_ok=True)
    (d / "README.md").write_text(text + "\n")
    if csv_rows is not None:
        (d / f"{part}.csv").write_text(",".join(header) + "\n" + "\n".join(
            ",".join(str(v) for v in r) for r in csv_rows) + "\n")
    print(text)


@eqx.filter_jit
def _statics(model, g):
    man = jg.LevelFlight(jnp.stack([g * jg.G0, 0.0, 0.0]))
    q = jg.static_equilibrium(model, man)
    z = jnp.zeros_like(q)
    F = jnp.stack([b.load(q, z) for b in model.bearings])
    kr = []
    for b in model.bearings:
        x, _ = b.relative(q, z)
        K, _ = b.linearise(x)
        kr.append(0.5 * (K[0, 0] + K[1, 1]))
    md = np.asarray(model.mesh_dofs)
    da = model.mesh.mesh.center_distance_offset(q[md])
    Fn = model.mesh.static_force(q[md])
    return F, jnp.stack(kr), da, jnp.linalg.norm(Fn[:3]), static_life(model, man)


def overload(mesh=0.04, duration=0.02, transient=0.01):
    t0 = time.perf_counter()
    rol = jg.build(_coarse(jg.cases.agb_rolling(), mesh))
    lin = jg.build(_coarse(jg.cases.agb_linear(), mesh))
    gs = np.arange(-50.0, 50.1, 10.0)
    rows, csv = [], []
    for g in gs:
        F, kr, da, Fn, life = _statics(rol, jnp.asarray(g))
        Fr = np.hypot(np.asarray(F)[:, 0], np.asarray(F)[:, 1])
        L = [float(life[f"bearing{i}_L10h"]) for i in range(1, 5)]
        Lr = [float(life[f"bearing{i}_L10r"]) for i in range(1, 5)]
        rows.append([f"{g:+.0f}"] + [f"{v / 1e3:.2f}" for v in Fr]
                    + [f"{float(k) / 1e6:.0f}" for k in kr] + [f"{float(da) * 1e6:.2f}"]
                    + [f"{v:.0f}" for v in L] + [f"{v:.0f}" for v in Lr])
        csv.append([g, *Fr, *np.asarray(kr), float(da), float(Fn), *L, *Lr])
    head = (["g"] + [f"Fr{i} kN" for i in range(1, 5)] + [f"k{i} MN/m" for i in range(1, 5)]
            + ["Δa µm"] + [f"L10h_{i} h" for i in range(1, 5)] + [f"L10r_{i} h" for i in range(1, 5)])
    text = [(f"## AGB with rolling bearings: statics over the overload envelope "
            f"(casing mesh {mesh * 1e3:.0f} mm)\n"),
            _table(head, rows), ""]
    # dynamics at five overloads, rolling vs linear (one vmapped program each)
    gd = jnp.asarray([-50.0, -30.0, 0.0, 30.0, 50.0])
    kw = {"duration": duration, "transient": transient}
    dyn = {}
    for name, m in (("linear", lin), ("rolling", rol)):
        t1 = time.perf_counter()
        sw = jg.sweep(m, accel_g=gd, **kw)
        jax.block_until_ready(sw.summary)
        lm = (eqx.filter_vmap(lambda r, m=m: jg.life_metrics(m, r))(sw.responses)
              if name == "rolling" else {})
        dyn[name] = (sw, lm, time.perf_counter() - t1)
    drows = []
    for j, g in enumerate(np.asarray(gd)):
        r = []
        for name in ("linear", "rolling"):
            s = dyn[name][0].summary
            r += [f"{float(s['casing_accel_x_rms'][j]):.3g}", f"{float(s['dte_std'][j]) * 1e6:.3f}",
                  f"{float(s['center_distance_offset_mean'][j]) * 1e6:.2f}",
                  f"{float(s['bearing1_radial_p2p'][j]):.0f}"]
        lm = dyn["rolling"][1]
        r += [f"{float(lm['bearing1_L10h'][j]):.0f}", f"{float(lm['bearing3_L10h'][j]):.0f}",
              f"{float(lm['bearing1_contact_stress_max'][j]) / 1e9:.2f}"]
        drows.append([f"{g:+.0f}"] + r)
    dh = ["g", "lin a_x rms m/s²", "lin DTE std µm", "lin Δa µm", "lin Fr1 p2p N",
          "rol a_x rms m/s²", "rol DTE std µm", "rol Δa µm", "rol Fr1 p2p N",
          "rol L10h_1 h (window)", "rol L10h_3 h", "rol p_max,1 GPa"]
    text += [(f"### Dynamics ({duration * 1e3:.0f} ms window after {transient * 1e3:.0f} ms; "
             f"sweep wall time linear {dyn['linear'][2]:.0f} s, rolling {dyn['rolling'][2]:.0f} s "
             "incl. compilation)\n"), _table(dh, drows), "",
             f"total {time.perf_counter() - t0:.0f} s (shared machine)"]
    _write("overload", "\n".join(text), csv, ["g", *[h.split()[0] for h in head[1:]]])


def rig(mesh=0.04, duration=None, transient=None, clearances=(0.0, 6e-6, 30e-6)):
    t0 = time.perf_counter()
    base = _coarse(jg.cases.centrifuge_rig_rolling(), mesh)
    speeds = jnp.asarray(SPEEDS_RPM, dtype=float)
    maneuvers = eqx.filter_vmap(lambda s: jg.RotatingBase(ARM_RADIUS, speed_rpm=s))(speeds)
    kw = {k: v for k, v in (("duration", duration), ("transient", transient)) if v is not None}
    model0 = jg.build(base)
    b0 = model0.bearings[0]
    f_bp = b0.n_elements * abs(float(b0.cage_speed)) / (2 * math.pi)
    lines = {"f_s1": model0.f_shaft1, "f_s2": model0.f_shaft2, "Z f_c (driving)": f_bp,
             "Z f_c (driven)": f_bp * model0.f_shaft2 / model0.f_shaft1, "f_m": model0.f_mesh,
             "2 f_m": 2 * model0.f_mesh}
    rows = []
    for c in clearances:
        m = eqx.tree_at(lambda m: [b.clearance for b in m.bearings], model0,
                        [jnp.asarray(0.5 * c)] * 4)
        t1 = time.perf_counter()
        sw = jg.sweep(m, maneuvers=maneuvers, throw=False, **kw)
        jax.block_until_ready(sw.summary)
        okcode = np.asarray(jax.tree_util.tree_leaves(jg.RESULTS.successful)[0])
        ok = np.asarray(jax.tree_util.tree_leaves(sw.responses.result)[0]) == okcode
        R = jax.tree_util.tree_map(np.asarray, sw.responses)
        ts = R.ts[0]
        fs = 1.0 / (ts[1] - ts[0])
        f, a = amplitude_spectrum(R.accel_measurement[:, :, 0], fs)
        for i, g in enumerate(np.asarray(sw.overload_g)):
            if not ok[i]:
                msg = jg.result_message(jax.tree_util.tree_map(lambda x, i=i: x[i],
                                                               sw.responses.result))
                rows.append([f"{c * 1e6:.0f}", f"{g:.1f}", f"failed: {msg}"]
                            + [""] * (len(lines) + 3))
                continue
            amps = []
            for fl in lines.values():
                j = int(np.argmin(np.abs(f - fl)))
                amps.append(a[i, max(j - 1, 0): j + 2].max())
            q = R.q[i].mean(0)
            kr = []
            for b in m.bearings[:1]:
                x, _ = b.relative(jnp.asarray(q), jnp.asarray(q))
                kr.append(float(b.linearise(x)[0][0, 0]))
            rows.append([f"{c * 1e6:.0f}", f"{g:.1f}"] + [f"{v:.3g}" for v in amps]
                        + [f"{float(sw.summary['casing_accel_x_rms'][i]):.3g}",
                           f"{float(sw.summary['center_distance_offset_mean'][i]) * 1e6:.3f}",
                           f"{kr[0] / 1e6:.1f}", str(int(np.asarray(R.num_steps)[i]))])
        print(f"clearance {c * 1e6:.0f} µm: {time.perf_counter() - t1:.0f} s")
    head = ["clearance µm", "g"] + [f"{k} ({v:.0f} Hz) m/s²" for k, v in lines.items()] + [
        "a_x rms m/s²", "Δa µm", "k_xx,1 MN/m", "steps"]
    st = base.settings
    win = (kw.get("duration", st.duration), kw.get("transient", st.transient))
    text = (f"## Centrifuge rig with 6204 ball bearings: casing x acceleration lines "
            f"(casing mesh {mesh * 1e3:.0f} mm, {win[0] * 1e3:.0f} ms window after "
            f"{win[1] * 1e3:.0f} ms)\n\n" + _table(head, rows)
            + f"\n\ntotal {time.perf_counter() - t0:.0f} s (shared machine)")
    _write("rig", text, [r for r in rows], head)


def quicktry(mesh=0.04, gs=(0.0, 5.0, 7.5, 10.0, 12.5, 15.0, 20.0, 30.0)):
    t0 = time.perf_counter()
    model = jg.build(_coarse(jg.cases.centrifuge_rig(), mesh))
    G = jg.G0

    def blocks(a, fs):
        nb = round(0.01 * fs)
        return [float(np.sqrt(np.mean(a[k:k + nb] ** 2))) for k in range(0, a.size - nb + 1, nb)]

    def run(m, g, **kw):
        R = jax.tree_util.tree_map(np.asarray, jg.sweep(m, accel_g=jnp.asarray(g), **kw).responses)
        return R.ts[0], R.accel_measurement[:, :, 0], np.asarray(R.num_steps)

    rows = []
    _, a10, _ = run(model, [0.0, 10.0, 20.0, 30.0], duration=0.01)  # the quick try
    short = dict(zip((0.0, 10.0, 20.0, 30.0), np.sqrt(np.mean(a10**2, axis=1))))
    ts, a, _ = run(model, list(gs), duration=0.16, transient=0.04)
    fs = 1.0 / (ts[1] - ts[0])
    for i, g in enumerate(gs):
        b = blocks(a[i], fs)
        rows.append([f"{g:g}", f"{short[g] / G:.4f} g" if g in short else "",
                     f"{np.sqrt(np.mean(a[i] ** 2)) / G:.4f} g", f"{min(b):.3g}–{max(b):.3g}"])
    # the solver tolerance at 10 g
    case = _coarse(jg.cases.centrifuge_rig(), mesh)
    tight = jg.build(dataclasses.replace(
        case, settings=dataclasses.replace(case.settings, rtol=1e-7, atol=1e-9)))
    _, a1, n1 = run(model, [10.0], duration=0.16, transient=0.04)
    _, a2, n2 = run(tight, [10.0], duration=0.16, transient=0.04)
    r1, r2 = (float(np.sqrt(np.mean(x**2))) for x in (a1, a2))
    # the stiffness of the driven bearings along the line of action over one ball pass
    md = np.asarray(model.mesh_dofs)
    b3 = model.bearings[2]
    Tbp = 2 * math.pi / (b3.n_elements * abs(float(b3.cage_speed)))
    kt = eqx.filter_jit(lambda b, x, t: jax.jacfwd(lambda x: b.force(x, jnp.zeros(6), t))(x))
    krows = []
    for g in gs:
        q = jg.static_equilibrium(model, jg.LevelFlight(g * G))
        Fm = np.asarray(model.mesh.static_force(q[md]))[:2]
        n = Fm / np.linalg.norm(Fm)
        x, _ = b3.relative(q, jnp.zeros_like(q))
        F = np.asarray(b3.force(x, jnp.zeros(6), 0.0))[:2]
        k = np.array([n @ np.asarray(kt(b3, x, t))[:2, :2] @ n
                      for t in np.linspace(0.0, Tbp, 33)[:-1]]) / 1e6
        krows.append([f"{g:g}", f"{math.degrees(math.atan2(F[1], F[0])):.1f}",
                      f"{math.degrees(math.atan2(n[1], n[0])):.1f}", f"{k.mean():.1f}",
                      f"±{50 * (k.max() - k.min()) / k.mean():.1f} %"])
    text = ("## Rig quick try (level flight, 6 µm): casing x acceleration RMS\n\n"
            + _table(["g", "RMS 10 ms window", "RMS 160 ms window", "10 ms block RMS m/s²"], rows)
            + f"\n\n10 g, 160 ms: rtol 1e-5 {r1:.6g} m/s² ({int(n1[0])} steps), rtol 1e-7 "
            f"{r2:.6g} m/s² ({int(n2[0])} steps), time histories differ by "
            f"{float(np.sqrt(np.mean((a1 - a2) ** 2))) / r2:.1e} of the RMS\n\n"
            + _table(["g", "bearing 3 load °", "mesh force on pinion °", "k along LoA MN/m",
                      "modulation"], krows)
            + f"\n\ntotal {time.perf_counter() - t0:.0f} s (shared machine)")
    _write("quicktry", text)


# ------------------------------------------------------------------------------ design
def _scaled(b, s, C_exp):
    """Bearing `b` with every dimension × s, C × s^C_exp, C0 × s² (geometric similarity)."""
    return eqx.tree_at(
        lambda b: (b.pitch_diameter, b.element_diameter, b.length, b.C, b.C0),
        b, (b.pitch_diameter * s, b.element_diameter * s, b.length * s, b.C * s**C_exp,
            b.C0 * s**2)).with_geometry()


def design(mesh=0.04, steps=40, lr=0.05, mass_weight=0.5):
    import optax

    t0 = time.perf_counter()
    case = dataclasses.replace(_coarse(jg.cases.agb_rolling(), mesh), casing=jg.RigidCasing())
    model = jg.build(case)
    shaft_of = [0, 0, 1, 1]
    C_exp = [1.8 if b.kind == "ball" else 1.85 for b in model.bearings]
    gs = jnp.asarray([-50.0, -25.0, 0.0, 25.0, 50.0])
    L_ref = 1000.0  # h: the life scale of the objective

    def params_to_model(p):
        s = jnp.exp(p["log_s"])
        cl = 1e-6 * p["clearance_um"]
        bs = [_scaled(b, s[shaft_of[i]], C_exp[i]) for i, b in enumerate(model.bearings)]
        bs = [eqx.tree_at(lambda b: b.clearance, b, 0.5 * cl[i]) for i, b in enumerate(bs)]
        return eqx.tree_at(lambda m: m.bearings, model, tuple(bs)), s

    def min_life(p):
        m, s = params_to_model(p)
        # a Python loop over the overloads (unrolled in the jit; no batched solves)
        lives = jnp.stack([jnp.stack([static_life(
            m, jg.LevelFlight(jnp.stack([g * jg.G0, 0.0, 0.0])))[f"bearing{i}_L10r"]
            for i in range(1, 5)]) for g in gs])
        lg = jnp.log(lives / L_ref).reshape(-1)
        soft_min = -jax.nn.logsumexp(-8.0 * lg) / 8.0  # smooth min of log-lives
        return soft_min, (lives, s)

    def loss(p):
        sm, (lives, s) = min_life(p)
        mass = jnp.sum(s**3) / 2.0  # relative bearing mass (1 at s = 1)
        return -sm + mass_weight * mass, (lives, s, mass)

    p = {"log_s": jnp.zeros(2), "clearance_um": jnp.asarray([10.0, 20.0, 20.0, 10.0])}
    opt = optax.adam(lr)
    state = opt.init(p)
    step = eqx.filter_jit(jax.value_and_grad(loss, has_aux=True))
    hist = []
    for k in range(steps):
        (val, (lives, s, mass)), g = step(p)
        hist.append((k, float(val), float(jnp.min(lives)), *np.asarray(s), float(mass),
                     *np.asarray(p["clearance_um"])))
        upd, state = opt.update(g, state, p)
        p = optax.apply_updates(p, upd)
        p["clearance_um"] = jnp.clip(p["clearance_um"], -10.0, 60.0)
        p["log_s"] = jnp.clip(p["log_s"], math.log(0.6), math.log(1.6))
    (val, (lives, s, mass)), _ = step(p)
    hist.append((steps, float(val), float(jnp.min(lives)), *np.asarray(s), float(mass),
                 *np.asarray(p["clearance_um"])))
    head = ["step", "loss", "min L10r h", "s_driving", "s_driven", "mass", "c1 µm", "c2 µm",
            "c3 µm", "c4 µm"]
    pick = [h for h in hist if h[0] in (0, 1, 5, 10, 20, 40, steps // 2, steps - 1, steps)]
    rows = [[f"{v:.4g}" if isinstance(v, float) else str(v) for v in h] for h in pick]
    text = (f"## Bearing design study (rigid ground, statics at {np.asarray(gs).tolist()} g; "
            f"objective −softmin log(L10r/{L_ref:.0f} h) + {mass_weight} × relative mass; "
            f"Adam lr {lr}, {steps} steps)\n\n" + _table(head, rows)
            + "\n\nfinal lives (h) per overload × bearing:\n\n"
            + _table(["g"] + [f"L10r_{i}" for i in range(1, 5)],
                     [[f"{float(g):+.0f}"] + [f"{float(v):.0f}" for v in lives[j]]
                      for j, g in enumerate(gs)])
            + f"\n\ntotal {time.perf_counter() - t0:.0f} s (shared machine)")
    _write("design", text, hist, head)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("part", choices=["overload", "rig", "quicktry", "design", "all"])
    ap.add_argument("--mesh", type=float, default=0.04)
    ap.add_argument("--duration", type=float, default=None,
                    help="rig: kept window, s (default: the case's, 0.08)")
    ap.add_argument("--transient", type=float, default=None,
                    help="rig: discarded transient, s (default: the case's, 0.04)")
    a = ap.parse_args()
    for part in (["overload", "rig", "design"] if a.part == "all" else [a.part]):
        kw = {"duration": a.duration, "transient": a.transient} if part == "rig" else {}
        {"overload": overload, "rig": rig, "quicktry": quicktry,
         "design": design}[part](mesh=a.mesh, **kw)
