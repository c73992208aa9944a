"""One-off: record the condensed AGB casing at a coarse mesh BEFORE the fe/casing.py split."""
import json, time
import numpy as np
import jax
jax.config.update("jax_enable_x64", True)
import jaxgear as jg
from jaxgear import _build as B
from jaxgear.fe import casing as C

case = jg.cases.agb()
c = case.casing
shafts = (B._build_shaft(case, "driving"), B._build_shaft(case, "driven"))
inputs = dict(
    center=list(c.center), size=list(c.size), wall=c.wall, end_wall=c.end_wall,
    bore_centers=[list(p) for p in B._bore_centres(case, shafts)],
    bore_radii=list(c.bore_radii), bore_names=[b.casing_node for b in case.bearings],
    measurement_point=list(c.measurement_point), foot_size=[c.foot_size, c.foot_size],
    E=c.material.E, nu=c.material.nu, rho=c.material.rho, mesh_size=0.08,
)
t = time.time()
sub = C.build_box_casing(**inputs, cache=False)
print("build", time.time() - t, "s", sub.K.shape)
path = C._cache_path(None, "casing", {"kind": "box"})  # noqa: just to show the key format
np.savez("tests/data/agb_casing_coarse.npz", K=np.asarray(sub.K), M=np.asarray(sub.M_base),
         L=np.asarray(sub.L_base), node_positions=np.asarray(sub.node_positions),
         node_names=np.array(sub.node_names), node_kinds=np.array(sub.node_kinds))
with open("tests/data/agb_casing_coarse.json", "w") as fh:
    json.dump(inputs, fh, indent=1)
    fh.write("\n")
print(json.dumps(inputs))
