"""Parametric mesher of the box casing: straight-edged hexahedra with bores and foot pads.

A hollow rectangular box with bearing bores through its end walls (O-grids around each
bore) and four mounting-foot pads on its bottom face, meshed for triquadratic 27-node
elements (docs/casing.md). Build-time NumPy code; :func:`jaxgear.fe.casing.build_box_casing`
assembles and condenses it.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import meshio
import numpy as np
import skfem
import skfem.io.meshio

from .checks import RealMatrix, RealVector, positive, vector

__all__ = ["BoxCasingMesh", "box_casing_mesh", "box_params", "pad_points"]


class BoxCasingMesh(NamedTuple):
    """A hexahedral mesh of the box casing and its named boundary regions.

    - `mesh`: ``skfem.MeshHex1`` (straight-edged hexahedra), coordinates in m.
    - `seat_facets`: per bore, the indices of the boundary facets (quads) that form its
      cylindrical seat (the hole's surface through the end-wall thickness).
    - `pads`: the four foot pads actually meshed, shape `(4, 4)`, rows
      `(x_min, x_max, z_min, z_max)` in m, on the bottom face `y = y_min`.
    - `bore_polygons`: per bore, the seat-circle vertices in the xy plane, shape `(n_k, 2)`,
      counter-clockwise (the hole is this polygon; its area is used by the mass check).
    """

    mesh: skfem.Mesh
    seat_facets: tuple[np.ndarray, ...]
    pads: np.ndarray
    bore_polygons: tuple[np.ndarray, ...]


def _grid_1d(lines: Sequence[float], h: float, min_div: Mapping[tuple[float, float], int]):
    """Sorted grid through all `lines`, each interval cut into ⌈length/h⌉ (≥ min_div) parts."""
    lines = np.unique(np.asarray(lines, dtype=float))
    pts = [lines[:1]]
    for a, b in itertools.pairwise(lines):
        n = max(1, int(np.ceil((b - a) / h - 1e-9)), min_div.get((a, b), 1))
        pts.append(np.linspace(a, b, n + 1)[1:])
    return np.concatenate(pts)


def _snap(value: float, candidates: np.ndarray, tol: float) -> float:
    if candidates.size == 0:
        return value
    i = int(np.argmin(np.abs(candidates - value)))
    return float(candidates[i]) if abs(candidates[i] - value) <= tol else value


def box_casing_mesh(
    *,
    center: RealVector,
    size: RealVector,
    wall: float,
    end_wall: float,
    bore_centers: RealMatrix,
    bore_radii: RealVector,
    foot_size: RealVector,
    mesh_size: float,
    bore_names: Sequence[str] | None = None,
) -> BoxCasingMesh:
    """Structured hexahedral mesh of a hollow box casing with bores in its end walls.

    Construction (all in the body frame, m): a tensor grid in x and y through the outer faces,
    the inner faces of the side walls, the foot-pad edges and, per bore, a rectangular block
    around the bore centre (at least three cells per half side, so ≥ 24 nodes on the circle).
    Inside each block the tensor cells are replaced by an O-grid: the block perimeter nodes
    are joined by straight lines to nodes on the bore circle (⌈gap/h⌉ layers), so that the
    hole is a polygon inscribed in the circle and the mesh is conforming. The 2D mesh is extruded along z: the end-wall layers use the full cross-section
    less their own bores' holes, the layers between the end walls only the ring of side-wall
    cells. Every interval is cut into ⌈length / mesh_size⌉ parts (so a wall of thickness ≤
    mesh_size is one element thick). Blocks lie inside the inner faces of the side walls;
    coaxial bores (one per end wall) share their block; two bores in the same end wall get
    blocks split halfway across their gap. Foot-pad edges snap to an existing grid line
    closer than min(0.1·mesh_size, 0.05·pad extent), to avoid sliver cells (the meshed pads
    are returned); otherwise the pads are meshed exactly, since their size sets the support
    stiffness.

    Foot pads: four rectangles on the bottom face `y = y_min`, one at each corner, of extent
    `foot_size = (f_x, f_z)` along x and z.

    **Arguments:** see :func:`jaxgear.fe.casing.build_box_casing` (same names and units).

    **Returns:** a :class:`BoxCasingMesh`.
    """
    p = box_params(
        center=center,
        size=size,
        wall=wall,
        end_wall=end_wall,
        bore_centers=bore_centers,
        bore_radii=bore_radii,
        foot_size=foot_size,
        mesh_size=mesh_size,
        bore_names=bore_names,
    )
    h = p["h"]
    X0, Y0, Z0 = p["lo"]
    X1, Y1, Z1 = p["hi"]
    w, e = p["wall"], p["end_wall"]
    xi0, xi1, yi0, yi1 = X0 + w, X1 - w, Y0 + w, Y1 - w
    bc, br, bwall = p["bore_centers"], p["bore_radii"], p["bore_wall"]
    nb = br.size

    # -- group coaxial bores; one block per group -------------------------------------------
    group = -np.ones(nb, dtype=int)
    gcent, grad, gwalls = [], [], []
    for i in range(nb):
        for g, c in enumerate(gcent):
            if np.hypot(*(bc[i, :2] - c)) <= 1e-9 * p["scale"]:
                group[i] = g
                grad[g] = max(grad[g], br[i])
                gwalls[g].add(bwall[i])
                break
        else:
            group[i] = len(gcent)
            gcent.append(bc[i, :2].copy())
            grad.append(br[i])
            gwalls.append({bwall[i]})
    ng = len(gcent)
    blocks = []
    for g in range(ng):
        cx, cy = gcent[g]
        d = grad[g] + max(0.5 * grad[g], h)
        blocks.append([max(cx - d, xi0), min(cx + d, xi1), max(cy - d, yi0), min(cy + d, yi1)])
    for g in range(ng):
        for k in range(g + 1, ng):
            if not (gwalls[g] & gwalls[k]):
                continue
            bg, bk = blocks[g], blocks[k]
            if bg[1] <= bk[0] or bk[1] <= bg[0] or bg[3] <= bk[2] or bk[3] <= bg[2]:
                continue
            dx, dy = gcent[k] - gcent[g]
            sx = abs(dx) - grad[g] - grad[k]
            sy = abs(dy) - grad[g] - grad[k]
            # validation guarantees max(sx, sy) > 0
            if sx >= sy:
                lo, hi = (g, k) if dx > 0 else (k, g)
                cut = gcent[lo][0] + grad[lo] + 0.5 * sx
                blocks[lo][1] = min(blocks[lo][1], cut)
                blocks[hi][0] = max(blocks[hi][0], cut)
            else:
                lo, hi = (g, k) if dy > 0 else (k, g)
                cut = gcent[lo][1] + grad[lo] + 0.5 * sy
                blocks[lo][3] = min(blocks[lo][3], cut)
                blocks[hi][2] = max(blocks[hi][2], cut)

    # -- snap block edges outward to the inner wall faces when the gap is a sliver ----------
    for g in range(ng):
        b = blocks[g]
        if b[0] - xi0 < 0.5 * h and b[0] > xi0 and _free_x(blocks, g, xi0, b[0], gwalls):
            b[0] = xi0
        if xi1 - b[1] < 0.5 * h and b[1] < xi1 and _free_x(blocks, g, b[1], xi1, gwalls):
            b[1] = xi1
        if b[2] - yi0 < 0.5 * h and b[2] > yi0 and _free_y(blocks, g, yi0, b[2], gwalls):
            b[2] = yi0
        if yi1 - b[3] < 0.5 * h and b[3] < yi1 and _free_y(blocks, g, b[3], yi1, gwalls):
            b[3] = yi1

    # -- grid lines ----------------------------------------------------------------------------
    fx, fz = p["foot_size"]
    xfix = [X0, xi0, xi1, X1] + [b[0] for b in blocks] + [b[1] for b in blocks]
    xfix += [c[0] for c in gcent]
    yfix = [Y0, yi0, yi1, Y1] + [b[2] for b in blocks] + [b[3] for b in blocks]
    yfix += [c[1] for c in gcent]
    zfix = [Z0, Z0 + e, Z1 - e, Z1]
    xa = np.unique(np.asarray(xfix))
    za = np.unique(np.asarray(zfix))
    px0 = _snap(X0 + fx, xa, min(0.1 * h, 0.05 * fx))
    px1 = _snap(X1 - fx, xa, min(0.1 * h, 0.05 * fx))
    pz0 = _snap(Z0 + fz, za, min(0.1 * h, 0.05 * fz))
    pz1 = _snap(Z1 - fz, za, min(0.1 * h, 0.05 * fz))
    pads = np.array(
        [[X0, px0, Z0, pz0], [px1, X1, Z0, pz0], [X0, px0, pz1, Z1], [px1, X1, pz1, Z1]]
    )
    min_x, min_y = {}, {}
    for g in range(ng):
        b = blocks[g]
        cx, cy = gcent[g]
        min_x[(b[0], cx)] = min_x[(cx, b[1])] = 3
        min_y[(b[2], cy)] = min_y[(cy, b[3])] = 3
    xs = _grid_1d(xfix + [px0, px1], h, min_x)
    ys = _grid_1d(yfix, h, min_y)
    zs = _grid_1d(zfix + [pz0, pz1], h, {})
    nx, ny = xs.size, ys.size

    def tid(i, j):
        return i * ny + j

    pts2 = [np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)]
    n2 = nx * ny
    # tensor cells (i, j) -> CCW quad
    ii, jj = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), indexing="ij")
    ii, jj = ii.ravel(), jj.ravel()
    tquads = np.stack([tid(ii, jj), tid(ii + 1, jj), tid(ii + 1, jj + 1), tid(ii, jj + 1)], 1)
    xc = 0.5 * (xs[ii] + xs[ii + 1])
    yc = 0.5 * (ys[jj] + ys[jj + 1])
    in_ring = (xc < xi0) | (xc > xi1) | (yc < yi0) | (yc > yi1)

    def block_index(b):
        i0, i1 = (int(np.argmin(np.abs(xs - b[0]))), int(np.argmin(np.abs(xs - b[1]))))
        j0, j1 = (int(np.argmin(np.abs(ys - b[2]))), int(np.argmin(np.abs(ys - b[3]))))
        return i0, i1, j0, j1

    wall_quads = {0: [], 1: []}  # per end wall: extra O-grid quads
    wall_keep = {0: np.ones(len(tquads), bool), 1: np.ones(len(tquads), bool)}
    bore_polys = []
    for i in range(nb):
        g = group[i]
        i0, i1, j0, j1 = block_index(blocks[g])
        inside = (ii >= i0) & (ii < i1) & (jj >= j0) & (jj < j1)
        wall_keep[bwall[i]] &= ~inside
        per = (
            [tid(a, j0) for a in range(i0, i1)]
            + [tid(i1, b) for b in range(j0, j1)]
            + [tid(a, j1) for a in range(i1, i0, -1)]
            + [tid(i0, b) for b in range(j1, j0, -1)]
        )
        per = np.asarray(per)
        P = pts2[0][per]
        c = bc[i, :2]
        # circle node k: the mean of the radial projection of perimeter node k and the
        # angle proportional to arc length along the perimeter (more uniform spacing on the
        # circle than radial projection alone, whose nodes crowd towards the block corners)
        phi_r = np.unwrap(np.arctan2(P[:, 1] - c[1], P[:, 0] - c[0]))
        seg = np.linalg.norm(np.diff(np.vstack([P, P[:1]]), axis=0), axis=1)
        s_arc = np.concatenate([[0.0], np.cumsum(seg)[:-1]]) / seg.sum()
        phi = 0.5 * (phi_r + phi_r[0] + 2.0 * np.pi * s_arc)
        C = c + br[i] * np.stack([np.cos(phi), np.sin(phi)], 1)
        gap = np.linalg.norm(P - C, axis=1).mean()
        nr = max(1, int(np.ceil(gap / h - 1e-9)))
        npz = per.size
        layer_ids = [None] * (nr + 1)
        for jr in range(nr):
            s = jr / nr
            layer_ids[jr] = np.arange(n2, n2 + npz)
            n2 += npz
            pts2.append(C + s * (P - C))
        layer_ids[nr] = per
        for jr in range(nr):
            a, b = layer_ids[jr], layer_ids[jr + 1]
            q = np.stack([a, b, np.roll(b, -1), np.roll(a, -1)], 1)
            wall_quads[bwall[i]].append(q)
        bore_polys.append(C)
    P2 = np.concatenate(pts2)

    def ccw(q):
        xy = P2[q]
        area = 0.5 * np.sum(
            xy[:, :, 0] * np.roll(xy[:, :, 1], -1, 1) - np.roll(xy[:, :, 0], -1, 1) * xy[:, :, 1],
            axis=1,
        )
        q = q.copy()
        q[area < 0] = q[area < 0][:, ::-1]
        return q

    region_quads = {
        "front": ccw(np.concatenate([tquads[wall_keep[0]]] + wall_quads[0])),
        "rear": ccw(np.concatenate([tquads[wall_keep[1]]] + wall_quads[1])),
        "ring": ccw(tquads[in_ring]),
    }
    zc = 0.5 * (zs[:-1] + zs[1:])
    tol = 1e-9 * p["scale"]
    hexes = []
    N2 = P2.shape[0]
    for lev in range(zs.size - 1):
        if zc[lev] < Z0 + e - tol:
            q = region_quads["front"]
        elif zc[lev] > Z1 - e + tol:
            q = region_quads["rear"]
        else:
            q = region_quads["ring"]
        hexes.append(np.concatenate([q + lev * N2, q + (lev + 1) * N2], axis=1))
    hexes = np.concatenate(hexes)
    P3 = np.concatenate([np.concatenate([P2, np.full((N2, 1), z)], axis=1) for z in zs], axis=0)
    used, inv = np.unique(hexes, return_inverse=True)
    hexes = inv.reshape(hexes.shape)
    P3 = P3[used]
    vtk = meshio.Mesh(P3, [("hexahedron", hexes)])
    mesh = skfem.io.meshio.from_meshio(vtk)

    # -- seat facets: boundary quads with all vertices on the bore circle, inside its wall ---
    bf = mesh.boundary_facets()
    fv = mesh.p[:, mesh.facets[:, bf]]  # (3, 4, nbf)
    seats = []
    for i in range(nb):
        rr = np.hypot(fv[0] - bc[i, 0], fv[1] - bc[i, 1])
        za_, zb_ = (Z0, Z0 + e) if bwall[i] == 0 else (Z1 - e, Z1)
        on = np.all(np.abs(rr - br[i]) <= 1e-7 * br[i], axis=0)
        on &= np.all((fv[2] >= za_ - tol) & (fv[2] <= zb_ + tol), axis=0)
        seats.append(bf[on])
        if not seats[-1].size:  # pragma: no cover - mesher invariant
            raise RuntimeError(f"bore {i}: no seat facets found")
    return BoxCasingMesh(mesh, tuple(seats), pads, tuple(bore_polys))


def _free_x(blocks, g, a, b, gwalls) -> bool:
    """Whether widening block g in x over [a, b] hits no other block of a shared wall."""
    bg = blocks[g]
    for k, bk in enumerate(blocks):
        if k == g or not (gwalls[g] & gwalls[k]):
            continue
        if bk[0] < b and a < bk[1] and bk[2] < bg[3] and bg[2] < bk[3]:
            return False
    return True


def _free_y(blocks, g, a, b, gwalls) -> bool:
    bg = blocks[g]
    for k, bk in enumerate(blocks):
        if k == g or not (gwalls[g] & gwalls[k]):
            continue
        if bk[2] < b and a < bk[3] and bk[0] < bg[1] and bg[0] < bk[1]:
            return False
    return True


def box_params(
    *, center, size, wall, end_wall, bore_centers, bore_radii, foot_size, mesh_size, bore_names
) -> dict:
    """Validate the box-casing geometry; return it as plain floats/arrays."""
    c = vector("center", center, 3)
    s = vector("size", size, 3)
    for k, ax in enumerate("xyz"):
        if not s[k] > 0:
            raise ValueError(f"size[{k}] (L{ax})={float(s[k])!r} m must be positive")
    w = positive("wall", wall)
    e = positive("end_wall", end_wall)
    for k, ax in enumerate("xy"):
        if not w < 0.5 * s[k]:
            raise ValueError(
                f"wall={float(w)!r} m must be less than half of size[{k}] (L{ax}/2 = {float(0.5 * s[k])!r} m)"
            )
    if not e < 0.5 * s[2]:
        raise ValueError(
            f"end_wall={float(e)!r} m must be less than half of size[2] (Lz/2 = {float(0.5 * s[2])!r} m)"
        )
    h = positive("mesh_size", mesh_size)
    f = vector("foot_size", foot_size, 2)
    if not (0 < f[0] <= 0.5 * s[0]):
        raise ValueError(
            f"foot_size[0]={float(f[0])!r} m must be in (0, Lx/2 = {float(0.5 * s[0])!r}] m"
        )
    if not (0 < f[1] <= 0.5 * s[2]):
        raise ValueError(
            f"foot_size[1]={float(f[1])!r} m must be in (0, Lz/2 = {float(0.5 * s[2])!r}] m"
        )
    lo, hi = c - 0.5 * s, c + 0.5 * s
    try:
        bc = np.asarray(bore_centers, dtype=float)
        br = np.asarray(bore_radii, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"bore_centers={bore_centers!r} / bore_radii={bore_radii!r} must be numbers"
        ) from None
    if bc.ndim != 2 or bc.shape[1] != 3 or bc.shape[0] == 0:
        raise ValueError(f"bore_centers must have shape (n_bores, 3), n_bores ≥ 1; got {bc.shape}")
    nb = bc.shape[0]
    if br.shape != (nb,):
        raise ValueError(f"bore_radii has shape {br.shape}, expected ({nb},) (one per bore)")
    names = [str(i) for i in range(nb)] if bore_names is None else list(bore_names)
    if len(names) != nb:
        raise ValueError(f"bore_names has {len(names)} entries, expected {nb} (one per bore)")
    bwall = np.zeros(nb, dtype=int)
    xi0, xi1, yi0, yi1 = lo[0] + w, hi[0] - w, lo[1] + w, hi[1] - w
    tol = 1e-12 * float(np.max(s))
    for i in range(nb):
        nm = names[i]
        r = br[i]
        if not (np.isfinite(r) and r > 0):
            raise ValueError(f"bore {nm!r}: bore_radii[{i}]={float(r)!r} m must be positive")
        x, y, z = bc[i]
        if not np.all(np.isfinite(bc[i])):
            raise ValueError(f"bore {nm!r}: bore_centers[{i}]={bc[i].tolist()!r} must be finite")
        if lo[2] - tol <= z <= lo[2] + e + tol:
            bwall[i] = 0
        elif hi[2] - e - tol <= z <= hi[2] + tol:
            bwall[i] = 1
        else:
            raise ValueError(
                f"bore {nm!r}: bore_centers[{i}] z={float(z)!r} m lies in neither end wall "
                f"([{float(lo[2])!r}, {float(lo[2] + e)!r}] or [{float(hi[2] - e)!r}, {float(hi[2])!r}] m)"
            )
        for val, lim, txt in (
            (x - r, xi0, "x_min"),
            (-(x + r), -xi1, "x_max"),
            (y - r, yi0, "y_min"),
            (-(y + r), -yi1, "y_max"),
        ):
            if not val > lim:
                raise ValueError(
                    f"bore {nm!r}: radius {float(r)!r} m at (x, y) = ({float(x)!r}, {float(y)!r}) m cuts the side wall "
                    f"or the box edge: the bore must lie inside the inner faces of the side walls "
                    f"(x in ({float(xi0)!r}, {float(xi1)!r}), y in ({float(yi0)!r}, {float(yi1)!r}) m; {txt} violated)"
                )
    for i in range(nb):
        for k in range(i + 1, nb):
            if bwall[i] != bwall[k]:
                continue
            d = bc[k, :2] - bc[i, :2]
            rs = br[i] + br[k]
            if np.hypot(*d) <= rs:
                raise ValueError(
                    f"bores {names[i]!r} and {names[k]!r} overlap in the same end wall: centre "
                    f"distance {float(np.hypot(*d))!r} m ≤ r1 + r2 = {float(rs)!r} m"
                )
            if max(abs(d[0]), abs(d[1])) <= rs:
                raise ValueError(
                    f"bores {names[i]!r} and {names[k]!r} in the same end wall: the mesher needs "
                    f"them separated by more than r1 + r2 = {float(rs)!r} m along x or along y "
                    f"(got |dx| = {float(abs(d[0]))!r}, |dy| = {float(abs(d[1]))!r} m)"
                )
    return {
        "lo": lo,
        "hi": hi,
        "wall": w,
        "end_wall": e,
        "h": h,
        "foot_size": f,
        "bore_centers": bc,
        "bore_radii": br,
        "bore_wall": bwall,
        "bore_names": names,
        "scale": float(np.max(s)),
    }


def pad_points(points: np.ndarray, pads: np.ndarray, y0: float, scale: float) -> np.ndarray:
    """Indices of the `points` (m, shape `(N, 3)`) on the bottom face `y = y0` inside a pad.

    **Arguments:** `pads` rows `(x_min, x_max, z_min, z_max)`, m (:class:`BoxCasingMesh`);
    `scale`: a length of the box, m (the tolerance is `1e-9 scale`).

    **Returns:** the point indices, shape `(k,)`.
    """
    tol = 1e-9 * scale
    x, y, z = points.T
    on = np.abs(y - y0) <= tol
    inside = np.zeros_like(on)
    for x0, x1, z0, z1 in pads:
        inside |= (x >= x0 - tol) & (x <= x1 + tol) & (z >= z0 - tol) & (z <= z1 + tol)
    return np.flatnonzero(on & inside)
