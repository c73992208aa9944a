"""Casing superelements: a solid casing reduced to RBE3 condensation nodes (build time).

Three ways to get a casing as a :class:`jaxgear.substructure.ReducedSubstructure`:

- :func:`build_box_casing` meshes a hollow rectangular box with bearing bores in its end walls
  and mounting-foot pads on its bottom face, assembles 3D linear elasticity with
  scikit-fem and condenses it to one distributing (RBE3-like) node per bore plus a
  measurement node;
- :func:`casing_from_mesh` does the same for a user's tetrahedral or hexahedral mesh (any
  format meshio reads) with named node sets;
- :func:`casing_from_matrices` reads already-reduced K and M (Matrix Market) at named 6-DOF
  nodes.

and :func:`casing_superelement` builds the one a case's casing spec
(:class:`jaxgear.case.CasingSpec`) asks for. The pieces live in their own modules, public so
that the same mesh, element and assembly code can be checked against closed forms
(tests/fe/test_casing.py): :mod:`~jaxgear.fe.box_mesh` (the parametric mesher),
:mod:`~jaxgear.fe.solid` (assembly), :mod:`~jaxgear.fe.coupling` (RBE3 seats),
:mod:`~jaxgear.fe.reduction` (condensation of the grounded solid), :mod:`~jaxgear.fe.cache`
(disk cache), :mod:`~jaxgear.fe.importers` (meshio meshes, Matrix Market files). The theory
is in docs/casing.md.

Elements: triquadratic 27-node hexahedra (``skfem.ElementHex2``) on straight-edged
(trilinear-geometry) hexahedra for the box; quadratic tetrahedra (``ElementTetP2``) or
``ElementHex2`` on imported linear meshes. One quadratic element through a wall captures its
bending: the solid cantilever of tests/fe/test_casing.py, one element through its depth,
matches Timoshenko beam theory to 1.4 % (tip deflection; the fully clamped root makes it
slightly stiff).

Measured figures (``experiments/casing_convergence.py``; 2-core CPU shared with other jobs,
load average 6–9, float64, scipy 1.17 SuperLU): the accessory-gearbox casing (box
0.30 × 0.22 × 0.16 m centred at (0.088, 0, 0.08) m, walls 8 mm, end walls 12 mm, bores of
radius 31, 31, 50, 50 mm at (0, 0, 0.006), (0, 0, 0.154), (0.176, 0, 0.006),
(0.176, 0, 0.154) m, 40 × 40 mm corner feet, aluminium E = 71 GPa, ν = 0.33,
ρ = 2800 kg/m³), reduced to 4 bearing nodes + 1 measurement node = **30 condensed DOFs**:

=========  =========  ==========  =====================  =========================
mesh_size  27-node    FE DOFs     build + condensation   bore-1 seat k_x / k_y
(m)        hexahedra              (s)                    (N/m, 1/(K*⁻¹)_ii)
=========  =========  ==========  =====================  =========================
0.030        684       25 614       7                    4.510e8 / 7.171e8
0.020       1188       43 938       8                    4.485e8 / 7.095e8
0.015       1744       64 206      16  (default)         4.475e8 / 7.083e8
0.012       2518       92 250      22                    4.470e8 / 7.075e8
=========  =========  ==========  =====================  =========================

A cached rebuild (same inputs, ``.npz`` from the disk cache) takes < 0.01 s. The seat
stiffnesses at the default size are within 0.15 % of those at 0.012 m; the first condensed
natural frequency is 1060 Hz at every size from 0.02 m down.
"""

from __future__ import annotations

import functools
import hashlib
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..case import BoxCasing, CasingSpec, MatrixCasing, MeshCasing, RigidCasing
from ..substructure import NODE_KINDS, ReducedSubstructure
from .box_mesh import box_casing_mesh, box_params, pad_points
from .cache import cached_substructure, condensed_arrays, substructure_from_arrays
from .checks import PathLike, RealMatrix, RealVector, check_node_names, material, positive, vector
from .condense import rigid_body_vectors
from .coupling import measurement_facets, point_coupling, surface_coupling
from .importers import named_node_set, read_matrix_market, read_mesh, volume_mesh
from .reduction import condense_grounded
from .solid import assemble_solid, vertex_set_points

__all__ = [
    "build_box_casing",
    "casing_from_matrices",
    "casing_from_mesh",
    "casing_superelement",
]


def build_box_casing(
    *,
    center: RealVector,
    size: RealVector,
    wall: float,
    end_wall: float,
    bore_centers: RealMatrix,
    bore_radii: RealVector,
    bore_names: Sequence[str],
    measurement_point: RealVector,
    foot_size: RealVector,
    E: float,
    nu: float,
    rho: float,
    mesh_size: float = 0.015,
    n_modes: int = 0,
    measurement_radius: float = 0.015,
    cache_dir: PathLike | None = None,
    cache: bool = True,
    name: str = "casing",
) -> ReducedSubstructure:
    """Solid box casing condensed to its bearing bores and a measurement node (docs/casing.md).

    Geometry (body frame, m): a hollow rectangular box of outer size `size = (Lx, Ly, Lz)`
    centred at `center`; side walls (normal to x and y) of thickness `wall`, end walls
    (normal to z) of thickness `end_wall`. Bore `i` is a through hole of radius
    `bore_radii[i]` in the end wall that contains `bore_centers[i]` (its z must lie within
    that end wall's thickness); the bearing seat is the hole's cylindrical surface. Mounting
    feet: four pads of extent `foot_size = (f_x, f_z)` at the corners of the bottom face
    `y = y_min`; **every FE point (vertices, edge, face points of the quadratic elements)
    on the bottom face inside a pad is fixed** (zero displacement relative to the base) — see
    :func:`jaxgear.fe.box_mesh.box_casing_mesh` for the mesh.

    Condensation nodes (6 DOF each, `ux, uy, uz, θx, θy, θz`, node-major), in order: one
    ``"bearing"`` node per bore, named `bore_names[i]`, at `bore_centers[i]`, RBE3-coupled to
    its seat surface; then the ``"measurement"`` node at `measurement_point`, RBE3-coupled to
    the boundary facets whose centroids lie within `measurement_radius` of it (the nearest
    facet if none does), closed by every boundary facet whose vertices all belong to those
    facets — put it on the outer surface of the input-end bearing housing.
    Weights are the consistent surface weights of :func:`jaxgear.fe.coupling.surface_coupling`; reduction by
    :func:`jaxgear.fe.reduction.condense_grounded` (`K* = (W K⁻¹ Wᵀ)⁻¹`, `M* = Tᵀ M T`, `L = Tᵀ M R_full`,
    optional Craig–Bampton fixed-interface modes appended after the node DOFs).

    The result is cached on disk (`.npz`) under `cache_dir` (default
    :func:`jaxgear.fe.cache.default_cache_dir`), keyed by a hash of all arguments and
    :data:`jaxgear.fe.cache.CODE_VERSION`;
    `cache=False` skips the cache.

    **Arguments:**

    - `center`: box centre, m, shape `(3,)`. `size`: outer size `(Lx, Ly, Lz)`, m.
    - `wall`: side-wall thickness, m, `0 < wall < min(Lx, Ly)/2`.
    - `end_wall`: end-wall thickness, m, `0 < end_wall < Lz/2`.
    - `bore_centers`: shape `(n_b, 3)`, m. `bore_radii`: shape `(n_b,)`, m; a bore must lie
      inside the inner faces of the side walls; bores of one end wall must not overlap and
      must be apart by more than the sum of their radii along x or along y (mesher).
    - `bore_names`: `n_b` distinct names (not ``"measurement"``).
    - `measurement_point`: m, shape `(3,)`; `measurement_radius`: m.
    - `foot_size`: `(f_x, f_z)`, m, each at most half the box size along that axis.
    - `E`: Young's modulus, Pa; `nu`: Poisson's ratio; `rho`: density, kg/m³.
    - `mesh_size`: target element size, m (one quadratic element through walls thinner than
      this).
    - `n_modes`: Craig–Bampton fixed-interface modes to append (0 = Guyan-type only).
    - `cache_dir`, `cache`, `name`: cache location, switch, substructure label.

    **Returns:** a grounded :class:`jaxgear.substructure.ReducedSubstructure` with
    `6 (n_b + 1) + n_modes` DOFs, no disks, `G_base = 0`, `density_scale = 1`.
    """
    names = list(bore_names)
    check_node_names(names + ["measurement"])
    E, nu, rho = material(E, nu, rho)
    mp = vector("measurement_point", measurement_point, 3)
    mr = positive("measurement_radius", measurement_radius)
    if int(n_modes) != n_modes or n_modes < 0:
        raise ValueError(f"n_modes={n_modes!r} must be a non-negative integer")
    geo = {
        "center": center,
        "size": size,
        "wall": wall,
        "end_wall": end_wall,
        "bore_centers": bore_centers,
        "bore_radii": bore_radii,
        "foot_size": foot_size,
        "mesh_size": mesh_size,
    }
    p = box_params(**geo, bore_names=names)  # validate before touching the cache
    inputs = {
        "kind": "box",
        "geometry": geo,
        "bore_names": names,
        "measurement_point": mp,
        "measurement_radius": mr,
        "E": E,
        "nu": nu,
        "rho": rho,
        "n_modes": int(n_modes),
    }

    def build():
        bm = box_casing_mesh(**geo, bore_names=names)
        mf = measurement_facets(bm.mesh, mp, mr, p["h"])
        model = assemble_solid(bm.mesh, E=E, nu=nu, rho=rho)
        couplings = [
            surface_coupling(model, f, c, name=nm, kind="bearing")
            for f, c, nm in zip(bm.seat_facets, p["bore_centers"], names)
        ]
        couplings.append(surface_coupling(model, mf, mp, name="measurement", kind="measurement"))
        fixed = pad_points(model.points, bm.pads, p["lo"][1], p["scale"])
        red = condense_grounded(model, couplings, fixed, n_modes=int(n_modes))
        return condensed_arrays(couplings, red, int(n_modes))

    return cached_substructure(cache, cache_dir, name, inputs, build)


def casing_from_mesh(
    path: PathLike,
    *,
    bore_node_sets: Mapping[str, str],
    measurement_node_set: str | None,
    fixed_node_set: str,
    E: float,
    nu: float,
    rho: float,
    node_positions: Mapping[str, RealVector] | None = None,
    unit_scale: float = 1.0,
    quadratic: bool = True,
    n_modes: int = 0,
    cache_dir: PathLike | None = None,
    cache: bool = True,
    name: str = "casing",
) -> ReducedSubstructure:
    """A user's solid casing mesh, condensed like :func:`build_box_casing` (docs/casing.md).

    The file is read with meshio; its volume cells must be of one type, ``tetra`` or
    ``hexahedron`` (linear geometry; the field is quadratic, P2 / 27-node, unless
    `quadratic=False`). Node sets are looked up by name, in this order:

    1. meshio ``point_sets`` (e.g. Abaqus ``*NSET``);
    2. meshio ``cell_sets`` — the set is all points of the cells in it (e.g. an Abaqus
       ``*ELSET`` of surface quads/triangles, a gmsh 4 physical surface group);
    3. gmsh 2.2 physical names (``field_data`` name → tag, cells with that
       ``gmsh:physical`` tag).

    Coupling of a condensation node to a set: the boundary facets of the volume mesh whose
    vertices all belong to the set, with the consistent surface weights of
    :func:`jaxgear.fe.coupling.surface_coupling`; if the set contains no whole boundary facet, equal weights on
    its vertices. The fixed set holds every FE point of the set: its vertices, and the
    edge/face points of quadratic elements whose edge/face has all its vertices in the set
    (so one element spanning the gap between two separate fixed regions is fixed across it:
    keep such regions at least two elements apart). The condensation node of a
    set sits at `node_positions[name]` if given, else at the weighted centroid of its
    coupled points (on the axis of a cylindrical seat).

    **Arguments:**

    - `path`: mesh file (any format meshio reads); coordinates times `unit_scale` are m.
    - `bore_node_sets`: condensation-node name → node-set name, one ``"bearing"`` node each,
      in order.
    - `measurement_node_set`: node-set name of the ``"measurement"`` node (appended last), or
      `None` for none.
    - `fixed_node_set`: node-set name of the fixed (foot) points.
    - `E`, `nu`, `rho`: Pa, –, kg/m³.
    - `node_positions`: optional positions (m, body frame) of condensation nodes by name.
    - `unit_scale`: factor from mesh units to m (1e-3 for a mesh in mm).
    - `quadratic`, `n_modes`, `cache_dir`, `cache`, `name`: as in :func:`build_box_casing`
      (the cache key includes a hash of the file's bytes).

    **Returns:** a grounded :class:`jaxgear.substructure.ReducedSubstructure`.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise ValueError(f"cannot read mesh file {os.fspath(path)!r}: {err}") from None
    E, nu, rho = material(E, nu, rho)
    scale = positive("unit_scale", unit_scale)
    bores = dict(bore_node_sets)
    if not bores:
        raise ValueError("bore_node_sets is empty: give at least one bearing bore node set")
    names = list(bores) + (["measurement"] if measurement_node_set is not None else [])
    check_node_names(names)
    positions = {} if node_positions is None else dict(node_positions)
    for k in positions:
        if k not in names:
            raise ValueError(f"node_positions names {k!r}, which is not a node ({names})")
    if int(n_modes) != n_modes or n_modes < 0:
        raise ValueError(f"n_modes={n_modes!r} must be a non-negative integer")
    inputs = {
        "kind": "mesh",
        "file_sha256": hashlib.sha256(data).hexdigest(),
        "bores": bores,
        "measurement": measurement_node_set,
        "fixed": fixed_node_set,
        "E": E,
        "nu": nu,
        "rho": rho,
        "positions": {k: vector(f"node_positions[{k!r}]", v, 3) for k, v in positions.items()},
        "unit_scale": scale,
        "quadratic": bool(quadratic),
        "n_modes": int(n_modes),
    }

    def build():
        m = read_mesh(path)
        mesh, remap = volume_mesh(m, path, scale)
        model = assemble_solid(mesh, E=E, nu=nu, rho=rho, quadratic=quadratic)

        def vertices(set_name):
            v = remap[named_node_set(m, set_name, path)]
            v = v[v >= 0]
            if v.size == 0:
                raise ValueError(
                    f"mesh file {os.fspath(path)!r}: node set {set_name!r} has no node of the "
                    "volume mesh"
                )
            return v

        bf = mesh.boundary_facets()
        couplings = []
        for nm, set_name in list(bores.items()) + (
            [("measurement", measurement_node_set)] if measurement_node_set is not None else []
        ):
            v = vertices(set_name)
            mask = np.zeros(mesh.nvertices, dtype=bool)
            mask[v] = True
            facets = bf[np.all(mask[mesh.facets[:, bf]], axis=0)]
            kind = "measurement" if nm == "measurement" else "bearing"
            if facets.size:
                c = surface_coupling(model, facets, np.zeros(3), name=nm, kind=kind)
            else:
                c = point_coupling(
                    model, model.basis.nodal_dofs[0, v], np.zeros(3), name=nm, kind=kind
                )
            pos = positions.get(nm)
            pos = c.weights @ model.points[c.points] if pos is None else vector(nm, pos, 3)
            couplings.append(c._replace(position=np.asarray(pos, dtype=float)))
        fixed = vertex_set_points(model, vertices(fixed_node_set))
        red = condense_grounded(model, couplings, fixed, n_modes=int(n_modes))
        return condensed_arrays(couplings, red, int(n_modes))

    return cached_substructure(cache, cache_dir, name, inputs, build)


def casing_from_matrices(
    K_path: PathLike,
    M_path: PathLike,
    nodes: Sequence[tuple[str, str, RealVector]],
    *,
    n_modes: int = 0,
    grounded: bool = True,
    name: str = "casing",
) -> ReducedSubstructure:
    """Already-reduced casing matrices from a commercial FE code (Matrix Market files).

    `K` and `M` are the condensed stiffness (N/m, N·m/rad, N/rad) and mass (kg, kg·m, kg·m²)
    at the 6-DOF condensation nodes `nodes` (DOF `6 i + j` = DOF `j` of node `i`, order
    `ux, uy, uz, θx, θy, θz`, body frame), optionally followed by `n_modes` modal coordinates.
    Checks (each failure is a ValueError naming the file): readable, real, square, of size
    `6 n_nodes + n_modes`, symmetric to rtol 1e-8 (of the largest entry), `M` positive
    definite, `K` positive definite if `grounded` else positive semi-definite (eigenvalues
    ≥ -1e-9 · the largest).

    The body-load influence is taken as $L = M^* R^*$ with `R*` the rigid-body vectors of the
    nodes about the body origin (zero rows for modal coordinates). This is exact when rigid
    motion of the nodes is a motion of the reduction basis, i.e. for a free (ungrounded)
    reduced structure; for a grounded casing it neglects the share of the inertial load that
    the supports take directly (export `L = Tᵀ M R_full` from the FE code if you have it).

    **Arguments:**

    - `K_path`, `M_path`: Matrix Market files (``scipy.io.mmread``).
    - `nodes`: `[(name, kind, (x, y, z)), ...]`, kinds from ``NODE_KINDS``, positions in m.
    - `n_modes`: number of trailing modal coordinates.
    - `grounded`: whether the casing is fixed to the airframe in the reduced model.
    - `name`: substructure label.

    **Returns:** a :class:`jaxgear.substructure.ReducedSubstructure`.
    """
    K_path, M_path = Path(K_path), Path(M_path)
    if int(n_modes) != n_modes or n_modes < 0:
        raise ValueError(f"n_modes={n_modes!r} must be a non-negative integer")
    names, kinds, pos = [], [], []
    for i, node in enumerate(nodes):
        try:
            nm, kind, xyz = node
        except (TypeError, ValueError):
            raise ValueError(f"nodes[{i}]={node!r} must be (name, kind, (x, y, z))") from None
        if kind not in NODE_KINDS:
            raise ValueError(f"nodes[{i}] {nm!r}: kind {kind!r} is not one of {NODE_KINDS}")
        names.append(nm)
        kinds.append(kind)
        pos.append(vector(f"nodes[{i}] position", xyz, 3))
    if not names:
        raise ValueError("nodes is empty: give at least one condensation node")
    check_node_names(names)
    n = 6 * len(names) + int(n_modes)
    K = read_matrix_market(K_path, "K")
    M = read_matrix_market(M_path, "M")
    for A, p, what in ((K, K_path, "K"), (M, M_path, "M")):
        if A.shape != (n, n):
            raise ValueError(
                f"{what} file {os.fspath(p)!r}: shape {A.shape} does not match {len(names)} "
                f"nodes × 6 DOF + {int(n_modes)} modes = {n}"
            )
    lm = np.linalg.eigvalsh(M)
    if not lm[0] > 1e-12 * max(lm[-1], 0.0):
        raise ValueError(
            f"M file {os.fspath(M_path)!r}: matrix is not positive definite (smallest "
            f"eigenvalue {lm[0]:.3g}, largest {lm[-1]:.3g})"
        )
    lk = np.linalg.eigvalsh(K)
    if grounded and not lk[0] > 1e-12 * max(lk[-1], 0.0):
        raise ValueError(
            f"K file {os.fspath(K_path)!r}: a grounded casing needs a positive definite K "
            f"(smallest eigenvalue {lk[0]:.3g}, largest {lk[-1]:.3g})"
        )
    if not grounded and lk[0] < -1e-9 * max(lk[-1], 0.0):
        raise ValueError(
            f"K file {os.fspath(K_path)!r}: matrix is not positive semi-definite (smallest "
            f"eigenvalue {lk[0]:.3g}, largest {lk[-1]:.3g})"
        )
    R = np.zeros((n, 6))
    R[: 6 * len(names)] = rigid_body_vectors(np.array(pos))
    arr = {
        "K": K,
        "M": M,
        "L": M @ R,
        "node_names": np.array(names),
        "node_kinds": np.array(kinds),
        "node_positions": np.array(pos),
        "n_modes": np.array(int(n_modes)),
        "grounded": np.array(bool(grounded)),
    }
    return substructure_from_arrays(arr, name)


@functools.singledispatch
def casing_superelement(
    spec: CasingSpec,
    *,
    bore_centers: RealMatrix,
    bore_names: Sequence[str],
    cache_dir: PathLike | None = None,
) -> ReducedSubstructure | None:
    """The condensed casing that a case's casing spec asks for (docs/casing.md).

    Dispatches on the spec's type: :class:`~jaxgear.case.BoxCasing` →
    :func:`build_box_casing`, :class:`~jaxgear.case.MeshCasing` → :func:`casing_from_mesh`,
    :class:`~jaxgear.case.MatrixCasing` → :func:`casing_from_matrices`,
    :class:`~jaxgear.case.RigidCasing` → `None` (no casing: the bearings join rigid
    ground). A new casing spec type registers its builder with
    ``@casing_superelement.register(MySpec)``.

    **Arguments:**

    - `spec`: the casing spec (SI; file paths already resolved).
    - `bore_centers`: one bore centre per bearing, m, shape `(n_b, 3)` (the shafts' bearing
      nodes; used by the box casing).
    - `bore_names`: one condensation-node name per bearing (the bearings' `casing_node`).
    - `cache_dir`: disk-cache folder (default :func:`jaxgear.fe.cache.default_cache_dir`).

    **Returns:** a grounded :class:`~jaxgear.substructure.ReducedSubstructure` with one
    ``"bearing"`` node per bore (and the ``"measurement"`` node), or `None` for rigid ground.
    A casing meshed from a material (box, mesh) carries its Young's modulus as its one
    stiffness parameter (`ReducedSubstructure.with_modulus`); a matrix casing has none.
    """
    raise TypeError(
        f"no casing superelement builder for {type(spec).__name__}; register one with "
        "@jaxgear.fe.casing.casing_superelement.register"
    )


@casing_superelement.register(BoxCasing)
def _box(spec: BoxCasing, *, bore_centers, bore_names, cache_dir=None):
    # the casing material's modulus is the substructure's one stiffness parameter
    return build_box_casing(
        center=spec.center,
        size=spec.size,
        wall=spec.wall,
        end_wall=spec.end_wall,
        bore_centers=bore_centers,
        bore_radii=spec.bore_radii,
        bore_names=bore_names,
        measurement_point=spec.measurement_point,
        foot_size=(spec.foot_size, spec.foot_size),
        E=spec.material.E,
        nu=spec.material.nu,
        rho=spec.material.rho,
        mesh_size=spec.mesh_size,
        cache_dir=cache_dir,
    ).with_modulus(spec.material.E)


@casing_superelement.register(MeshCasing)
def _mesh(spec: MeshCasing, *, bore_centers, bore_names, cache_dir=None):
    return casing_from_mesh(
        spec.path,
        bore_node_sets=dict(zip(bore_names, spec.bore_node_sets, strict=True)),
        measurement_node_set=spec.measurement_node_set,
        fixed_node_set=spec.fixed_node_set,
        E=spec.material.E,
        nu=spec.material.nu,
        rho=spec.material.rho,
        cache_dir=cache_dir,
    ).with_modulus(spec.material.E)


@casing_superelement.register(MatrixCasing)
def _matrix(spec: MatrixCasing, *, bore_centers, bore_names, cache_dir=None):
    pos = np.asarray(spec.node_positions, dtype=float).reshape(-1, 3)
    nodes = [(n, k, tuple(p)) for n, k, p in zip(spec.node_names, spec.node_kinds, pos)]
    return casing_from_matrices(spec.K_path, spec.M_path, nodes)


@casing_superelement.register(RigidCasing)
def _rigid(spec: RigidCasing, *, bore_centers, bore_names, cache_dir=None):
    return None

