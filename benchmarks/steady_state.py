"""Periodic steady state against time integration, and a 200-speed sweep (docs/steady-state.md).

    python benchmarks/steady_state.py single [--mesh-size-mm 20] [--out FILE]
    python benchmarks/steady_state.py sweep  [--mesh-size-mm 20] [--speeds 200] [--out FILE]
    python benchmarks/steady_state.py hb     [--out FILE]

`--single-thread` (any of them): XLA's CPU runtime on one thread (`PJRT_NPROC=1`, set before
JAX starts; both sides of every comparison run under it). With the default thread pool on
a 2-core machine the independent operations of one step are handed between threads, and
the time integration's warm time moves between two levels (≈ 150 and ≈ 240 ms on the AGB,
from one call to the next in the same process): one thread gives steadier figures.

`single`: the `agb_linear` case without runouts (mesh-periodic) at its operating point. The
reference is a tight steady state (adaptive period integration to 1e-10, Newton to 1e-9),
which tests/test_steady.py checks against a long time integration. Compared with it on DTE RMS
and the four bearing radial loads (mean and p2p; largest relative difference):

- the steady state at default settings (`jg.steady_state(model)`); its difference from the
  reference is its error e_ss;
- time integrations (`jg.simulate` from the static state, one mesh period kept at 64 samples)
  at each tolerance of `--rtols` (atol scaled in proportion from the case's 1e-4 / 1e-6),
  over the transients of `--transient-periods` (whole mesh periods), until the error reaches
  e_ss or stops falling (the integration's own error floor); the shortest transient reaching
  it is then found by bisection to ~2.5 %. "The time integration reaching the same accuracy"
  is the fastest of these (tolerance, transient) pairs that reaches e_ss. `--target` (default
  1e-4) is reported as well, as a second, looser accuracy.

Both sides against the same reference, timed warm (compiled; best of `--repeats` runs,
interleaved, in the same process).

`sweep`: `jg.speed_sweep` over `--speeds` speeds from 500 to 10 000 r/min (sweep up), timed
warm (a first sweep over every tenth speed compiles the variants it needs: the fixed step
count doubles at low speed; anything still compiled in the timed sweep counts in it), with
the monodromy matrix carried from speed to speed (`reuse_monodromy=True`, the default);
`--compare` first times the sweep that forms one at every speed (`reuse_monodromy=False`)
and reports how far the two agree.

The `single` output also holds the warm times of the parts of one steady state (`parts_s`:
set-up, one period, the monodromy matrix, the Rayleigh–Ritz check).

`hb`: shooting against an alternating-frequency/time harmonic balance (AFT-HB) on the
single-DOF gear pair with backlash (`jg.steady.BacklashOscillator`), in contact and with
contact loss: the amplitude error against a 4096-step shooting reference (started from a
state settled by 400 periods of integration, so on the physical branch) for 64…512 fixed
steps per period and for H = 8…64 harmonics (4H time samples per period; Newton from the
reference's own Fourier coefficients × 1.001).

Results are printed as JSON lines and appended to `--out` (default none).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time

if "--single-thread" in sys.argv:  # must be set before JAX creates its CPU client
    os.environ["PJRT_NPROC"] = "1"

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np

import jaxgear as jg
from jaxgear.steady import without_runouts

KEYS = ["dte_rms", *(f"bearing{i}_radial_mean" for i in range(1, 5)),
        *(f"bearing{i}_radial_p2p" for i in range(1, 5))]


def _model(mesh_mm: float):
    case = jg.cases.agb_linear()
    case = dataclasses.replace(case, casing=dataclasses.replace(case.casing,
                                                                mesh_size=mesh_mm * 1e-3))
    return without_runouts(jg.build(case))


def _rel(a, b):
    return max(abs(float(a[k]) - float(b[k])) / abs(float(b[k])) for k in KEYS)


def _breakdown(model, man, repeats):
    """Warm times of the parts of one steady state, each its own compiled call."""
    import equinox as eqx
    import jax.numpy as jnp

    from jaxgear import steady as S

    _, st = S._settings(model, man, "keep", 64, 64, 1e-7, 1e-7, 1e-8, 1e-8, 12, 200_000, "b")
    per = 1.0 / model.f_mesh
    sys_ = eqx.filter_jit(S._system)
    s = sys_(model, man)
    y0 = jnp.zeros(2 * model.n_modes)

    def pmap(y, a):
        return S._fixed_steps(S._gearbox_field, y, a, 0.0, per, st.steps)

    fns = {"setup (reduced system, static state)": (sys_, (model, man)),
           "one period": (eqx.filter_jit(pmap), (y0, (man, s))),
           "monodromy matrix (jacfwd, all columns)":
               (eqx.filter_jit(jax.jacfwd(pmap)), (y0, (man, s))),
           "Rayleigh-Ritz check (12 jvp columns)":
               (eqx.filter_jit(lambda y, a, W: jax.vmap(
                   lambda w: jax.jvp(lambda z: pmap(z, a), (y,), (w,))[1], in_axes=1,
                   out_axes=1)(W)), (y0, (man, s), jnp.eye(2 * model.n_modes)[:, :12]))}
    out = {}
    for name, (f, a) in fns.items():
        jax.block_until_ready(f(*a))
        ts = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(f(*a))
            ts.append(time.perf_counter() - t0)
        out[name] = min(ts)
    return out


def _ti_rtol(model, man, tr, rtol):
    """`_ti` with the case's tolerances scaled to `rtol` (atol in the same proportion)."""
    import diffrax as dfx

    s = model.settings
    f_m = model.f_mesh
    ctl = dfx.PIDController(rtol=rtol, atol=s.atol * rtol / s.rtol, pcoeff=0.3, icoeff=0.4,
                            dtmax=0.25 / f_m)
    return jg.simulate(model, man, transient=tr, duration=1 / f_m, sample_rate=64 * f_m,
                       max_steps=10_000_000, stepsize_controller=ctl)


def _scan_transients(model, man, ref, rtol, periods, targets):
    """Errors of the time integration at `rtol` over the transients `periods` (mesh periods,
    ascending) until every target is reached or the error stops falling (the integration's
    own floor); then, for each target, the shortest whole number of periods reaching it
    (bisection between the last grid point above and the first below)."""
    f_m = model.f_mesh
    err_at = {}

    def err(n):
        if n not in err_at:
            r = _ti_rtol(model, man, n / f_m, rtol)
            err_at[n] = (_rel(jg.summarize(r), ref), int(r.num_steps))
            print(json.dumps({"rtol": rtol, "transient_periods": n,
                              "rel_err": err_at[n][0], "steps": err_at[n][1]}), flush=True)
        return err_at[n][0]

    best, stall = math.inf, 0
    for n in periods:
        e = err(n)
        if all(min(v[0] for v in err_at.values()) <= t for t in targets):
            break
        stall = stall + 1 if e > 0.8 * best else 0
        best = min(best, e)
        if stall >= 3:  # the integration's own error floor: a longer transient does not help
            break
    found = {}
    for t in targets:
        ok = sorted(n for n, (e, _) in err_at.items() if e <= t)
        if not ok:
            found[t] = None
            continue
        hi = ok[0]
        lo = max([n for n in err_at if n < hi], default=0)
        while hi - lo > max(2, hi // 40):  # to ~2.5 % of the transient
            mid = (lo + hi) // 2
            if err(mid) <= t:
                hi = mid
            else:
                lo = mid
        found[t] = hi
    return found, {n: v for n, v in sorted(err_at.items())}


def single(args):
    load0 = os.getloadavg()[0]
    model = _model(args.mesh_size_mm)
    man = jg.LevelFlight()
    tight = jg.steady_state(model, man, steps_per_mesh_period=None, method="newton", rtol=1e-9,
                            atol=1e-9, ode_rtol=1e-10, ode_atol=1e-10)
    ref = jg.summarize(tight.response)
    ss = jg.steady_state(model, man)  # compile
    err_ss = _rel(jg.summarize(ss.response), ref)
    f_m = model.f_mesh
    # the time integration must reach the steady state's own error (and, for comparison with
    # the earlier figures, --target)
    targets = sorted({err_ss, args.target}) if args.target else [err_ss]
    periods = args.transient_periods
    scans, found = {}, {}
    for rtol in args.rtols:
        fnd, errs = _scan_transients(model, man, ref, rtol, periods, targets)
        scans[rtol] = errs
        for t, n in fnd.items():
            if n is not None:
                found.setdefault(t, []).append((rtol, n))
    # timing: the steady state and every (rtol, shortest transient) that reached a target,
    # interleaved, best of --repeats, warm
    cands = sorted({c for v in found.values() for c in v})
    for rtol, n in cands:  # warm
        jax.block_until_ready(_ti_rtol(model, man, n / f_m, rtol).q)
    t_ss, t_ad, t_ti = [], [], {c: [] for c in cands}
    jax.block_until_ready(jg.steady_state(model, man, monodromy="jacfwd").metrics)  # warm
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        s = jg.steady_state(model, man)
        jax.block_until_ready(s.metrics)
        t_ss.append(time.perf_counter() - t0)
        t0 = time.perf_counter()  # the same with the monodromy matrix by forward-mode AD
        s = jg.steady_state(model, man, monodromy="jacfwd")
        jax.block_until_ready(s.metrics)
        t_ad.append(time.perf_counter() - t0)
        for rtol, n in cands:
            t0 = time.perf_counter()
            r = _ti_rtol(model, man, n / f_m, rtol)
            jax.block_until_ready(r.q)
            t_ti[(rtol, n)].append(time.perf_counter() - t0)
    per_target = {}
    for t in targets:
        rows = [{"rtol": rtol, "transient_periods": n, "transient_s": n / f_m,
                 "rel_err": scans[rtol][n][0], "steps": scans[rtol][n][1],
                 "time_s": min(t_ti[(rtol, n)])} for rtol, n in found.get(t, [])]
        fastest = min(rows, key=lambda r: r["time_s"]) if rows else None
        per_target[f"{t:.3g}"] = {"candidates": rows, "fastest": fastest,
                                  "speedup": fastest["time_s"] / min(t_ss) if fastest else None}
    parts = _breakdown(model, man, args.repeats)
    return {"figure": "steady_vs_time_integration", "case": "agb_linear", "parts_s": parts,
            "mesh_size_mm": args.mesh_size_mm, "n_dof": model.n_dof, "n_modes": model.n_modes,
            "f_mesh_Hz": f_m, "iterations": int(ss.orbit.newton_steps),
            "jacobians": int(ss.orbit.jacobians),
            "max_floquet_multiplier": float(np.max(np.abs(np.asarray(ss.orbit.multipliers)))),
            "steady_rel_err": err_ss, "steady_s": min(t_ss), "steady_all_s": t_ss,
            "steady_jacfwd_s": min(t_ad),
            "targets": per_target,
            "scans": {str(r): {str(n): v for n, v in e.items()} for r, e in scans.items()},
            "cpus": os.cpu_count(), "single_thread": bool(args.single_thread),
            "load_start": load0, "load_end": os.getloadavg()[0]}


def sweep(args):
    model = _model(args.mesh_size_mm)
    man = jg.LevelFlight()
    rpm = np.linspace(500.0, 10_000.0, args.speeds)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    # compile: every tenth speed reaches every fixed-step variant (the doubling at low
    # speed); a path the warm run still compiles (the fallback after a jump) counts in it
    kw = {"method": args.method, "predictor": args.predictor}
    jg.speed_sweep(model, rpm[::10], man, **kw, reuse_monodromy=True)
    t_compile = time.perf_counter() - t0
    out = {"figure": "speed_sweep", "case": "agb_linear", "mesh_size_mm": args.mesh_size_mm,
           "speeds": args.speeds, "method": args.method, "predictor": args.predictor,
           "n_dof": model.n_dof, "n_modes": model.n_modes, "first_call_s": t_compile,
           "cpus": os.cpu_count(), "load_start": load0}
    runs = ([("fresh", False)] if args.compare else []) + [("reuse", True)]
    ref = None
    for name, reuse in runs:
        t0 = time.perf_counter()
        sw = jg.speed_sweep(model, rpm, man, **kw, reuse_monodromy=reuse)
        dt = time.perf_counter() - t0
        out[name] = {"warm_s": dt, "per_speed_s": dt / args.speeds,
                     "monodromy_matrices": int(sw.jacobians.sum()),
                     "failures": [(round(r), w[:40]) for r, w in sw.failures],
                     "converged": int(sw.converged.sum()), "jumped": int(sw.jumped.sum()),
                     "unstable": int((~sw.stable).sum()), "load": os.getloadavg()[0]}
        if ref is None:
            ref = sw
        else:  # the two sweeps agree (the carried matrix changes the iterations only)
            ok = ref.converged & sw.converged
            out[name]["max_rel_diff_dte_std_vs_fresh"] = float(np.max(
                np.abs(sw.metrics["dte_std"][ok] - ref.metrics["dte_std"][ok])
                / np.abs(ref.metrics["dte_std"][ok])))
            out[name]["max_abs_diff_max_multiplier"] = float(np.max(
                np.abs(sw.max_multiplier[ok] - ref.max_multiplier[ok])))
            out[name]["stability_disagreements"] = int(np.sum(sw.stable[ok] != ref.stable[ok]))
        print(json.dumps({name: out[name]}), flush=True)
    out["load_end"] = os.getloadavg()[0]
    return out


def _osc_field(t, y, o):
    return o.vector_field(t, y)


def _hb_residual(c, o, H, N):
    """AFT residual of ẍ + 2ζẋ + D(x) = F_m + F_a cos Ωt for x = a0 + Σ a_k cos kΩt + b_k sin kΩt:
    D evaluated at N time samples, projected back on the harmonics."""
    import jax.numpy as jnp

    k = jnp.arange(1, H + 1, dtype=float)
    th = 2 * jnp.pi * jnp.arange(N) / N
    C, S = jnp.cos(jnp.outer(th, k)), jnp.sin(jnp.outer(th, k))
    a0, a, b = c[0], c[1:H + 1], c[H + 1:]
    w = o.omega
    f = o.restoring(a0 + C @ a + S @ b)
    fa, fb = 2 * C.T @ f / N, 2 * S.T @ f / N
    ra = -(k * w) ** 2 * a + 2 * o.zeta * k * w * b + fa - o.f_amp * (k == 1)
    rb = -(k * w) ** 2 * b - 2 * o.zeta * k * w * a + fb
    return jnp.concatenate([(jnp.mean(f) - o.f_mean)[None], ra, rb])


def hb(args):
    import equinox as eqx
    import jax.numpy as jnp

    from jaxgear.steady import BacklashOscillator, _fixed_steps, _osc_settle, periodic_orbit

    base = {"zeta": 0.05, "b": 1.0, "eps": 0.01, "f_mean": 0.1}

    def shoot(o, y, n):
        orb = periodic_orbit(_osc_field, y, o, period=o.period, rtol=1e-12, atol=1e-12,
                             fixed_steps=n)
        return orb, _fixed_steps(_osc_field, orb.y0, o, 0.0, o.period, 4096, every=1)[:, 0]

    def hb_solve(o, c0, H, iters=8):
        def step(c, _):
            r = _hb_residual(c, o, H, 4 * H)
            return c - jnp.linalg.solve(jax.jacfwd(_hb_residual)(c, o, H, 4 * H), r), \
                jnp.max(jnp.abs(r))
        return jax.lax.scan(step, c0, None, length=iters)

    def amp(x):
        return 0.5 * float(np.max(x) - np.min(x))

    rows = []
    for w, fa, regime in ((0.7, 0.02, "contact"), (0.85, 0.02, "contact"),
                          (0.8, 0.04, "contact loss"), (0.75, 0.04, "contact loss")):
        o = BacklashOscillator(**base, f_amp=fa, omega=w)
        y_set = _osc_settle(o, jnp.array([1.1, 0.0]), 400)
        ref, xs = eqx.filter_jit(shoot)(o, y_set, 4096)
        a_ref = amp(np.asarray(xs))
        row = {"omega": w, "f_amp": fa, "regime": regime, "x_min": float(np.min(xs)),
               "ref_converged": bool(ref.converged), "shooting": {}, "hb": {}}
        for n in (64, 128, 256, 512):
            orb, x = eqx.filter_jit(shoot)(o, ref.y0 * 1.001, n)
            row["shooting"][n] = {"rel_err": abs(amp(np.asarray(x)) - a_ref) / a_ref,
                                  "converged": bool(orb.converged)}
        X = np.fft.rfft(np.asarray(xs)) / xs.shape[0]
        for H in (8, 16, 32, 64):
            c0 = jnp.asarray(np.concatenate([[X[0].real], 2 * X[1:H + 1].real,
                                             -2 * X[1:H + 1].imag])) * 1.001
            c, res = jax.jit(lambda o, c0, H=H: hb_solve(o, c0, H))(o, c0)
            c = np.asarray(c)
            k = np.arange(1, H + 1)
            th = 2 * np.pi * np.arange(4096) / 4096
            x = c[0] + np.cos(np.outer(th, k)) @ c[1:H + 1] + np.sin(np.outer(th, k)) @ c[H + 1:]
            row["hb"][H] = {"rel_err": abs(amp(x) - a_ref) / a_ref,
                            "final_residual": float(np.asarray(res)[-1])}
        rows.append(row)
        print(json.dumps(row), flush=True)
    return {"figure": "shooting_vs_harmonic_balance", "rows": rows}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("what", choices=("single", "sweep", "hb"))
    p.add_argument("--mesh-size-mm", type=float, default=20.0)
    p.add_argument("--speeds", type=int, default=200)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--target", type=float, default=1e-4,
                   help="single: a second target error besides the steady state's own (0: none)")
    p.add_argument("--rtols", type=lambda s: [float(x) for x in s.split(",")],
                   default=[1e-4, 1e-5, 1e-6, 1e-7],
                   help="single: tolerances of the time integrations scanned")
    p.add_argument("--transient-periods", type=lambda s: [int(x) for x in s.split(",")],
                   default=[40, 60, 80, 100, 120, 150, 180, 210, 250, 300, 350, 400, 500, 600,
                            800], help="single: transients scanned, in mesh periods")
    p.add_argument("--method", choices=("newton", "chord"), default="chord")
    p.add_argument("--predictor", choices=("secant", "previous"), default="secant")
    p.add_argument("--compare", action="store_true",
                   help="sweep: also time the sweep that forms a monodromy matrix at every speed")
    p.add_argument("--single-thread", action="store_true",
                   help="XLA's CPU runtime on one thread (PJRT_NPROC=1), both sides")
    p.add_argument("--out", default=None)
    args = p.parse_args()
    r = {"single": single, "sweep": sweep, "hb": hb}[args.what](args)
    line = json.dumps(r)
    print(line, flush=True)
    if args.out:
        with open(args.out, "a", encoding="utf-8") as fh:
            fh.write(line + "\n")


if __name__ == "__main__":
    main()
