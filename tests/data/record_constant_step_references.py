"""Record the constant-step regression references of tests/test_reference_regression.py.

The references must come from the code before the model was made of composable parts (commit
8e3cf2a). Run this file with that code on the path, from a checkout of it:

    git worktree add --detach /tmp/jaxgear-8e3cf2a 8e3cf2a
    cd /tmp/jaxgear-8e3cf2a
    PYTHONPATH=$PWD python <this repository>/tests/data/record_constant_step_references.py

It writes `agb_sweep_constant_step_reference.json` and `rig_sweep_constant_step_reference.json`
next to this file: the summaries of the AGB overload sweep (11 cases, the full casing, the
case's duration) and of the rig's arm-speed sweep, integrated with the default solver
(Tsit5) at a CONSTANT step (`diffrax.ConstantStepSize`, `dt0` below), so that the step sequence
does not depend on the last bits of the arithmetic and the comparison shows whether the
equations are the same to round-off.

The step is 1/N of the mesh period with N the smallest power of two for which the highest
retained circular frequency ω_max of the model gives ω_max·dt ≤ 0.5 (Tsit5's stability region
reaches ≈ 3.4 along the imaginary axis and ≈ 3.5 along the negative real axis, so this is well
inside it, and the local error of every retained mode is below (ω dt)⁶/720 ≈ 2e-5).

The pre-refactor case reader does not know the gear-body bore and tip/root diameter keys of
the saved cases; they hold the old defaults (bore diameter = root radius, i.e. a gear-body
inner radius of half the root radius; tip and root diameters 0 = from the profile), so they are
dropped for that reader, as is the run-default load factor (`operating.load_factor_g`, not used
by a sweep), and its name of the box casing type is `BoxCasing`.
"""

import json
import math
import pathlib
import re
import sys
import tempfile

import jax

jax.config.update("jax_enable_x64", True)

import diffrax as dfx
import equinox as eqx
import jax.numpy as jnp
import numpy as np

import jaxgear as jg

DATA = pathlib.Path(__file__).resolve().parent
NEW_KEYS = ("bore_diameter1_mm", "bore_diameter2_mm", "tip_diameter1_mm", "tip_diameter2_mm",
            "root_diameter1_mm", "root_diameter2_mm", "load_factor_g")


def load(name: str):
    path = DATA / f"{name}.toml"
    text = path.read_text()
    dropped = []
    while True:
        try:
            with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as fh:
                fh.write(text)
            return jg.load_case(fh.name)
        except jg.CaseError as e:  # the pre-refactor reader: the keys it does not know
            m = re.search(r"unknown field\(s\) \[([^]]*)\]", str(e))
            if 'type = "box"' in text:
                text = text.replace('type = "box"', 'type = "BoxCasing"')  # its type name
            elif m:
                keys = [k.strip().strip("'") for k in m.group(1).split(",")]
                if not set(keys) <= set(NEW_KEYS):
                    raise
                dropped += keys
                text = "".join(line for line in text.splitlines(keepends=True)
                               if line.split("=")[0].strip() not in keys)
            else:
                raise
            print(f"{name}: for this reader: dropped {dropped}", flush=True)


def constant_step(model) -> float:
    """dt = T_m / N, N the smallest power of two with ω_max dt <= 0.5 (module docstring)."""
    w_max = float(np.max(np.asarray(model.basis_omega)))
    n = 2 ** math.ceil(math.log2(w_max / (0.5 * model.f_mesh)))
    return 1.0 / (model.f_mesh * n)


def record(name: str, sweep_kw: dict, extra: dict) -> None:
    model = jg.build(load(name))
    dt = constant_step(model)
    print(f"{name}: {model.n_modes} modes, f_max = {np.max(np.asarray(model.basis_omega)) / 6.283185307179586:.0f} Hz, "
          f"dt0 = {dt:.4e} s = T_m / {round(1.0 / (dt * model.f_mesh))}", flush=True)
    sw = jg.sweep(model, keep_responses=False, stepsize_controller=dfx.ConstantStepSize(),
                  dt0=dt, max_steps=10**6, **sweep_kw)
    summary = {k: np.asarray(v).tolist() for k, v in sw.summary.items()}
    out = {"case": f"{name}.toml", "code": jg.__file__, "dt0": dt,
           "omega_max": float(np.max(np.asarray(model.basis_omega))),
           "n_modes": model.n_modes, **extra, "summary": summary}
    target = DATA / f"{name.split('_')[0]}_sweep_constant_step_reference.json"
    target.write_text(json.dumps(out, indent=1) + "\n")
    print(f"{target.name}: dt0 = {dt:.6e} s, {model.n_modes} modes, ω_max dt = "
          f"{out['omega_max'] * dt:.3f}")


def main() -> int:
    accel = [float(g) for g in range(-50, 51, 10)]
    record("agb_reference_case", {"accel_g": jnp.asarray(accel)}, {"accel_g": accel})
    speeds = [0.0, 33.8, 47.9, 58.6]
    man = eqx.filter_vmap(lambda s: jg.RotatingBase(7.8, speed_rpm=s))(jnp.asarray(speeds))
    record("rig_reference_case", {"maneuvers": man}, {"speeds_rpm": speeds})
    return 0


if __name__ == "__main__":
    sys.exit(main())
