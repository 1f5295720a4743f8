"""UniformGrid deposits: conservation, analytic lattices, eq. 20 by an independent loop, references.

All snapshots here are synthetic (jittered lattices with random forces built with
Snapshot.from_arrays); the expected answers follow from the definitions, not from stored numbers.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from demcg.errors import ParameterError
from demcg.kernels import Gaussian, Heaviside, Linear, Lucy
from demcg.meshes.uniform import UniformGrid
from demcg.snapshot import Snapshot


def synthetic_packing(n: int = 5, d: float = 1.0, periodic=(True, True, False), seed: int = 0,
                      walls: bool = True, fixed: bool = False) -> Snapshot:
    """Synthetic jittered cubic lattice in [0, n d]^3, contacts between neighbours (incl. periodic)."""
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3) * d + 0.5 * d
    pos = g + rng.normal(0, 0.05 * d, g.shape)
    L = n * d
    box = [L if p else 10 * L for p in periodic]
    tree = cKDTree(np.mod(pos, L) if all(periodic) else pos, boxsize=box if all(periodic) else None)
    if all(periodic):
        pairs = tree.query_pairs(1.2 * d, output_type="ndarray")
    else:
        # periodic along the flagged axes only: search with images
        pairs_set = set()
        shifts = [np.array([sx, sy, sz]) * L for sx in ((-1, 0, 1) if periodic[0] else (0,))
                  for sy in ((-1, 0, 1) if periodic[1] else (0,)) for sz in ((-1, 0, 1) if periodic[2] else (0,))]
        for sh in shifts:
            for i, js in enumerate(cKDTree(pos + sh).query_ball_point(pos, 1.2 * d)):
                for j in js:
                    if i < j:
                        pairs_set.add((i, j))
        pairs = np.array(sorted(pairs_set))
    f = rng.normal(size=(len(pairs), 3))
    kw: dict = {}
    if walls:
        wi = np.flatnonzero(pos[:, 2] < d)[:6]
        kw = dict(wall_i=wi, wall_force=rng.normal(size=(wi.size, 3)),
                  wall_point=pos[wi] - np.array([0.0, 0.0, 0.5 * d]))
    fx = None
    if fixed:
        fx = pos[:, 2] < d
    return Snapshot.from_arrays(pos, d, density=2.0, velocity=rng.normal(size=pos.shape),
                                contact_i=pairs[:, 0], contact_j=pairs[:, 1], contact_force=f,
                                bounds=[[0, 0, 0], [L, L, L]], periodic=periodic, fixed=fx, **kw)


def totals(grid: UniformGrid, s):
    V = grid.cell_volume()
    return ((s.mass * V).sum(), (s.momentum * V[:, None]).sum(0),
            ((s.contact_stress + s.wall_stress) * V[:, None, None]).sum(0),
            (s.wall_force * V[:, None]).sum(0), (s.number * V).sum())


CONSERVATIVE = [Heaviside(), Heaviside(contacts="contact_point"), Gaussian(0.6, mode="cell"),
                Lucy(1.4, mode="cell"), Linear(1.2, mode="cell"), Heaviside(radius=1.0, mode="cell"),
                Gaussian(0.6, mode="cell", quadrature_nodes=1)]


def covering_grid(snap: Snapshot, c: float, h: float, average=()) -> UniformGrid:
    L = snap.period
    lo = np.where(snap.periodic, snap.lower, snap.lower - c - h)
    hi = np.where(snap.periodic, snap.upper, snap.upper + c + h)
    shape = [1 if "xyz"[k] in average else int(round((hi[k] - lo[k]) / h)) for k in range(3)]
    hi = np.where([("xyz"[k] in average) for k in range(3)], hi, lo + np.array(shape) * h)
    del L
    return UniformGrid(lo, hi, shape, average=average)


@pytest.mark.parametrize("kernel", CONSERVATIVE, ids=lambda k: k.name + k.__class__.__name__)
@pytest.mark.parametrize("average", [(), ("x", "y"), ("z",)], ids=["xyz", "z-profile", "xy-map"])
def test_conservation_periodic_with_walls(kernel, average):
    snap = synthetic_packing()
    assert np.any(np.abs(snap.particles.position[snap.contacts.i] - snap.particles.position[snap.contacts.j])
                  > 2.0), "synthetic set must contain contacts across the periodic faces"
    grid = covering_grid(snap, kernel.support, 0.5, average)
    s = grid.deposit(snap, kernel)
    m, mom, vir, wf, num = totals(grid, s)
    p = snap.particles
    assert m == pytest.approx(p.mass.sum(), rel=1e-10)
    assert num == pytest.approx(p.n, rel=1e-10)
    np.testing.assert_allclose(mom, (p.mass[:, None] * p.velocity).sum(0), rtol=0,
                               atol=1e-10 * np.abs(p.mass[:, None] * p.velocity).sum())
    ref = snap.contact_virial()
    np.testing.assert_allclose(vir, ref, rtol=0, atol=1e-10 * np.abs(ref).max())
    np.testing.assert_allclose(wf, snap.walls.force.sum(0), rtol=0, atol=1e-12)


@pytest.mark.parametrize("contacts", ["contact_point", "particles"])
def test_conservation_other_attributions(contacts):
    snap = synthetic_packing(periodic=(True, True, True), walls=False)
    k = Gaussian(0.5, mode="cell")
    grid = covering_grid(snap, k.support, 0.5)
    s = grid.deposit(snap, k, contacts=contacts)
    _, _, vir, _, _ = totals(grid, s)
    ref = snap.contact_virial()
    np.testing.assert_allclose(vir, ref, rtol=0, atol=1e-10 * np.abs(ref).max())


def test_exclude_fixed_makes_boundary_contacts():
    snap = synthetic_packing(fixed=True)
    k = Heaviside()
    grid = covering_grid(snap, 0.0, 0.5)
    s = grid.deposit(snap, k, exclude_fixed=True)
    p, c = snap.particles, snap.contacts
    free = ~p.fixed
    m, _, vir, wf, _ = totals(grid, s)
    assert m == pytest.approx(p.mass[free].sum(), rel=1e-12)
    # expected virial: free-free pairs along the branch, free-fixed from the contact point to the free one
    fi, fj = p.fixed[c.i], p.fixed[c.j]
    pair = ~fi & ~fj
    ref = -np.einsum("ci,cj->ij", c.force[pair], c.branch[pair])
    for sel, sign, part in ((~fi & fj, 1.0, c.i), (fi & ~fj, -1.0, c.j)):
        b = p.position[part[sel]] - c.point[sel]
        ref -= np.einsum("ci,cj->ij", sign * c.force[sel], b)
    kw = ~p.fixed[snap.walls.i]
    ref -= np.einsum("ci,cj->ij", snap.walls.force[kw], snap.walls.branch[kw])
    np.testing.assert_allclose(vir, ref, rtol=0, atol=1e-10 * np.abs(ref).max())
    bnd_force = c.force[~fi & fj].sum(0) - c.force[fi & ~fj].sum(0) + snap.walls.force[kw].sum(0)
    np.testing.assert_allclose(wf, bnd_force, atol=1e-12)


def _images(snap: Snapshot):
    L = snap.period
    rng = [(-1, 0, 1) if snap.periodic[k] else (0,) for k in range(3)]
    return [np.array([a, b, c]) * L for a in rng[0] for b in rng[1] for c in rng[2]]


@pytest.mark.parametrize("kernel", [Gaussian(0.6), Lucy(1.4), Linear(1.2), Gaussian(0.6, mercury_compatible=True)],
                         ids=lambda k: k.name + ("-mercury" if getattr(k, "mercury_compatible", False) else ""))
def test_point_mode_equals_direct_sum_with_images(kernel):
    snap = synthetic_packing(n=4)
    grid = UniformGrid([0, 0, -1], [4, 4, 5], (6, 5, 7))
    s = grid.deposit(snap, kernel)
    X = grid.centers()
    p, c = snap.particles, snap.contacts
    rho = np.zeros(len(X))
    sig = np.zeros((len(X), 3, 3))
    for sh in _images(snap):
        for i in range(p.n):
            rho += p.mass[i] * kernel.weight(X - (p.position[i] + sh))
        for q in range(c.n):
            a = p.position[c.j[q]] + sh
            sig -= np.outer(c.force[q], c.branch[q])[None] * kernel.line_weight(X, a, a + c.branch[q])[:, None, None]
    np.testing.assert_allclose(s.mass, rho, rtol=0, atol=1e-12 * rho.max())
    np.testing.assert_allclose(s.contact_stress, sig, rtol=0, atol=1e-12 * np.abs(sig).max())


def test_cell_mode_equals_erf_cell_averages():
    from scipy.special import erf

    w, cut = 0.6, 3.0
    k = Gaussian(w, cutoff=cut, mode="cell", quadrature_nodes=16)
    snap = synthetic_packing(n=3, periodic=(False, False, False), walls=False)
    grid = covering_grid(snap, k.support, 0.7)
    s = grid.deposit(snap, k)
    c = w * cut

    def avg(y, axis):
        """Cell averages along ``axis`` of the 1-D factor for centre(s) ``y`` (scalar, or shape (S,) -> (S, n))."""
        y = np.asarray(y, float)[..., None]
        e = grid.lower[axis] + np.arange(grid.shape3[axis] + 1) * grid.spacing[axis] - y
        F = 0.5 * erf(np.clip(e, -c, c) / (w * math.sqrt(2))) / erf(c / (w * math.sqrt(2)))
        return np.diff(F, axis=-1) / grid.spacing[axis]

    def weight(y):
        return np.einsum("i,j,k->ijk", avg(y[0], 0), avg(y[1], 1), avg(y[2], 2)).reshape(-1)

    p, cc = snap.particles, snap.contacts
    rho = sum(p.mass[i] * weight(p.position[i]) for i in range(p.n))
    np.testing.assert_allclose(s.mass, rho, rtol=0, atol=1e-13 * rho.max())
    # contacts: quadrature in s of the cell averages (fine trapezoid as the independent reference)
    ss = np.linspace(0, 1, 801)
    tw = np.full(ss.size, 1.0 / (ss.size - 1))
    tw[[0, -1]] *= 0.5
    sig = np.zeros((grid.n_cells, 3, 3))
    for q in range(cc.n):
        pts = p.position[cc.j[q]] + ss[:, None] * cc.branch[q]  # the 801 points of the segment
        psi = np.einsum("s,si,sj,sk->ijk", tw, avg(pts[:, 0], 0), avg(pts[:, 1], 1), avg(pts[:, 2], 2),
                        optimize=True).reshape(-1)
        sig -= np.outer(cc.force[q], cc.branch[q])[None] * psi[:, None, None]
    np.testing.assert_allclose(s.contact_stress, sig, rtol=0, atol=1e-5 * np.abs(sig).max())


def _eq20_reference(snap: Snapshot, grid: UniformGrid, contact_point: bool):
    """Paper eq. 20 by a plain loop: particles binned by centre, contacts split by segment length."""
    lo, h, n = grid.lower, grid.spacing, grid.shape3
    V = float(np.prod(h))
    C = grid.n_cells
    mass = np.zeros(C)
    mflux = np.zeros((C, 3, 3))
    sig = np.zeros((C, 3, 3))

    def cell_of(x):
        idx = []
        for k in range(3):
            if grid.averaged[k]:
                idx.append(0)
                continue
            i = int(math.floor((x[k] - lo[k]) / h[k]))
            if not 0 <= i < n[k]:
                return None
            idx.append(i)
        return (idx[0] * n[1] + idx[1]) * n[2] + idx[2]

    def wrap(x):
        y = np.array(x, float)
        for k in range(3):
            if snap.periodic[k]:
                y[k] = snap.lower[k] + (y[k] - snap.lower[k]) % snap.period[k]
        return y

    p = snap.particles
    for i in range(p.n):
        ci = cell_of(wrap(p.position[i]))
        if ci is not None:
            mass[ci] += p.mass[i] / V
            mflux[ci] += p.mass[i] * np.outer(p.velocity[i], p.velocity[i]) / V
    segs = [(p.position[snap.contacts.j[q]], snap.contacts.branch[q], snap.contacts.force[q],
             snap.contacts.point[q]) for q in range(snap.contacts.n)]
    segs += [(snap.walls.point[q], snap.walls.branch[q], snap.walls.force[q], snap.walls.point[q])
             for q in range(snap.walls.n)]
    for a, b, f, cp in segs:
        fb = -np.outer(f, b) / V
        if contact_point:
            ci = cell_of(wrap(cp))
            if ci is not None:
                sig[ci] += fb
            continue
        # all plane crossings of the segment, then the cell of each piece's midpoint
        ts = [0.0, 1.0]
        for k in range(3):
            if grid.averaged[k] or b[k] == 0:
                continue
            for plane in range(-2 * n[k], 3 * n[k] + 1):
                t = (lo[k] + plane * h[k] - a[k]) / b[k]
                if 0 < t < 1:
                    ts.append(t)
        ts.sort()
        for t0, t1 in zip(ts[:-1], ts[1:], strict=True):
            ci = cell_of(wrap(a + 0.5 * (t0 + t1) * b))
            if ci is not None:
                sig[ci] += (t1 - t0) * fb
    return mass, mflux, sig


@pytest.mark.parametrize("contact_point", [False, True])
@pytest.mark.parametrize("average", [(), ("x", "y")])
def test_heaviside_equals_eq20_plain_loop(contact_point, average):
    snap = synthetic_packing(n=4)
    grid = covering_grid(snap, 0.0, 0.8 if not average else 0.7, average)
    k = Heaviside(contacts="contact_point" if contact_point else "segment")
    s = grid.deposit(snap, k)
    mass, mflux, sig = _eq20_reference(snap, grid, contact_point)
    np.testing.assert_allclose(s.mass, mass, rtol=1e-13, atol=0)
    np.testing.assert_allclose(s.momentum_flux, mflux, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(s.contact_stress + s.wall_stress, sig, rtol=0, atol=1e-12 * np.abs(sig).max())


def _lattice(n=(8, 12, 8), a=1.0, shear=0.0):
    g = np.stack(np.meshgrid(*[np.arange(m) for m in n], indexing="ij"), -1).reshape(-1, 3) * a + 0.5 * a
    v = np.zeros_like(g)
    v[:, 0] = shear * g[:, 1]
    L = np.array(n) * a
    return Snapshot.from_arrays(g, 0.9 * a, density=3.0, velocity=v, bounds=[[0, 0, 0], L],
                                periodic=(True, False, True))


@pytest.mark.parametrize("kernel", [Heaviside(), Gaussian(0.7, mode="cell"), Lucy(2.0, mode="cell"),
                                    Gaussian(0.7), Lucy(2.0)], ids=lambda k: k.name)
def test_lattice_density_exact_and_shear_linear(kernel):
    a = 1.0
    snap = _lattice(a=a, shear=0.37)
    # cells of the lattice spacing, centred on the lattice sites
    grid = UniformGrid([0, 0, 0], snap.period, snap.period.astype(int))
    s = grid.deposit(snap, kernel)
    m = snap.particles.mass[0]
    y = grid.centers()[:, 1]
    interior = (y > kernel.support + a) & (y < snap.period[1] - kernel.support - a)
    assert interior.sum() > 0
    if kernel.mode == "cell" or kernel.is_binning:
        np.testing.assert_allclose(s.mass[interior], m / a**3, rtol=1e-12)
    else:
        # point mode: a Riemann sum of the kernel on the lattice, exact only to the sampling error
        np.testing.assert_allclose(s.mass[interior], m / a**3, rtol=2e-2)
    u = s.momentum[:, 0] / np.where(s.mass > 0, s.mass, 1)
    np.testing.assert_allclose(u[interior], 0.37 * y[interior], rtol=1e-12, atol=1e-13)


def test_two_dimensional_snapshot_uses_thickness():
    rng = np.random.default_rng(1)
    pos = np.column_stack([rng.uniform(0, 4, 50), rng.uniform(0, 4, 50), np.full(50, 0.25)])
    snap = Snapshot.from_arrays(pos, 0.3, density=1.0, bounds=[[0, 0, 0], [4, 4, 0.5]], dim=2,
                                periodic=(True, True, False))
    grid = UniformGrid.from_snapshot(snap, spacing=0.5)
    assert grid.dims == ("x", "y") and grid.shape == (8, 8)
    s = grid.deposit(snap, Gaussian(0.4, mode="cell"))
    assert (s.mass * grid.cell_volume()).sum() == pytest.approx(snap.particles.mass.sum(), rel=1e-12)
    assert s.mass.mean() == pytest.approx(snap.particles.mass.sum() / (4 * 4 * 0.5), rel=1e-12)
    bad = UniformGrid([0, 0, 0], [4, 4, 1.0], (8, 8, 1))
    with pytest.raises(ParameterError, match="thickness"):
        bad.deposit(snap, Heaviside())


def test_grid_validation():
    with pytest.raises(ParameterError, match="at least 1"):
        UniformGrid([0, 0, 0], [1, 1, 1], (0, 2, 2))
    with pytest.raises(ParameterError, match="exceed"):
        UniformGrid([0, 0, 0], [1, 0, 1], (2, 2, 2))
    with pytest.raises(ParameterError, match="averaged"):
        UniformGrid([0, 0, 0], [1, 1, 1], (2, 2, 2), average=("x",))
    snap = synthetic_packing(n=3, walls=False)
    with pytest.raises(ParameterError, match="periodic length"):
        UniformGrid([0, 0, 0], [3, 3, 3], (3, 3, 3)).deposit(snap, Gaussian(1.0))
    with pytest.raises(ParameterError, match="overlap"):
        UniformGrid([0, 0, 50], [3, 3, 60], (3, 3, 3)).deposit(snap, Gaussian(0.3))
    with pytest.raises(ParameterError, match="contacts"):
        UniformGrid([0, 0, 0], [3, 3, 3], (3, 3, 3)).deposit(snap, Heaviside(), contacts="midpoint")


def test_coords_centers_and_pyvista_order():
    grid = UniformGrid([0, 1, 2], [2, 4, 6], (2, 3, 4))
    X = grid.centers()
    assert X.shape == (24, 3) and grid.dims == ("x", "y", "z")
    np.testing.assert_allclose(X[1], [0.5, 1.5, 3.5])  # z fastest
    np.testing.assert_allclose(grid.coords()["y"], [1.5, 2.5, 3.5])
    img = grid.to_pyvista({"cx": X[:, 0], "X": X})
    np.testing.assert_allclose(img.cell_centers().points, img.cell_data["X"], atol=1e-12)
    prof = UniformGrid([0, 0, 0], [2, 4, 6], (4,), average=("x", "z"))
    assert prof.dims == ("y",) and prof.shape == (4,) and prof.shape3 == (1, 4, 1)
    np.testing.assert_allclose(prof.cell_volume(), 2 * 1 * 6)


@pytest.mark.parametrize("width,cutoff", [(0.5, 3.0), (0.7, 3.0), (0.6, 3.5), (0.5, 4.0)])
def test_3d_point_gauss_segments_equal_the_closed_form(width, cutoff):
    """The 3-D point-mode Gaussian segment paths against the kernel's own closed-form line integral, for
    very short, short, typical and long branches (L/w = 0.014 .. 28): the vectorised polynomial path
    (cutoffs up to 3.53 w, L >= 0.05 w) and the quadrature + tabulated-erf path (the others)."""
    kernel = Gaussian(width, cutoff=cutoff)
    rng = np.random.default_rng(7)
    grid = UniformGrid([-6, -6, -6], [16, 16.5, 17], (88, 90, 92))
    X = grid.centers()
    for length in (0.01, 0.05, 0.3, 1.0, 2.5, 6.0, 0.99 * 12 * width, 14.0):
        a = rng.uniform(4, 6, 3)
        d = rng.normal(size=3)
        b = a + length * d / np.linalg.norm(d)
        snap = Snapshot.from_arrays(np.array([b, a]), 0.1, density=1.0, contact_i=[0], contact_j=[1],
                                    contact_force=[[1.0, 0.3, -0.2]], bounds=[[-10] * 3, [20] * 3])
        s = grid.deposit(snap, kernel)
        ref = kernel.line_weight(X, a, b)
        got = -s.contact_stress[:, 0, 0] / (b - a)[0]
        assert np.abs(got - ref).max() <= 1e-12 * np.abs(ref).max()


@pytest.mark.parametrize("direction", [(0, 0, 1), (0, 0, -1), (1e-9, 0, 1), (0, 3e-7, -1), (1, 0, 0),
                                       (1, -1, 0), (1, 2, 1e-9), (1, 1, 1)])
def test_3d_point_gauss_segments_along_and_near_the_axes(direction):
    """The 3-D path's per-column cuts (the cells of a column inside the segment's capsule: end spheres and
    cylinder; the interior run within the cutoff of both ends) for branches along, nearly along and across
    the grid columns, against the kernel's closed form: a cut too tight drops cells with weight."""
    kernel = Gaussian(0.5)
    grid = UniformGrid([-3, -3, -3], [5, 5.5, 6], (32, 34, 36))
    X = grid.centers()
    a = np.array([1.13, 0.71, 2.37])
    for length in (0.3, 0.5, 1.7):
        d = np.asarray(direction, dtype=float)
        b = a + length * d / np.linalg.norm(d)
        f = [[0.3, -0.2, 1.0]]
        snap = Snapshot.from_arrays(np.array([b, a]), 0.1, density=1.0, contact_i=[0], contact_j=[1],
                                    contact_force=f, bounds=[[-10] * 3, [20] * 3])
        s = grid.deposit(snap, kernel)
        k = int(np.argmax(np.abs(b - a)))
        ref = kernel.line_weight(X, a, b)
        got = -s.contact_stress[:, 2, k] / (b - a)[k]
        assert np.abs(got - ref).max() <= 1e-13 * np.abs(ref).max()
        assert np.sum(got != 0.0) >= np.sum(ref > 1e-14 * ref.max())


@pytest.mark.parametrize("average", [("z",), ("x", "y")])
def test_averaged_point_gauss_segments_equal_a_fine_midpoint_sum(average):
    """2-D map and 1-D profile point-mode Gaussian line integrals (the D < 3 closed-form path) against an
    independent midpoint sum of the lower-dimensional truncated kernel over 20 000 points of the branch (its
    error: O(h) at the kernel's cut, measured 2.6e-7 and 4.7e-7 of the peak; 2e-6 asserted)."""
    kernel = Gaussian(0.5)
    grid = UniformGrid([-3, -3, -3], [5, 5.5, 6], (32, 34, 36))
    grid = UniformGrid(grid.lower, grid.upper, [1 if "xyz"[k] in average else grid.shape3[k] for k in range(3)],
                       average=average)
    res = np.array(["xyz"[k] not in average for k in range(3)])
    D = int(res.sum())
    A = kernel._params()[6 + D]
    vavg = np.prod([(grid.upper - grid.lower)[k] for k in range(3) if not res[k]])
    X = grid.centers()
    a = np.array([1.1, 0.7, 2.3])
    b = a + np.array([0.6, -0.8, 0.45])
    snap = Snapshot.from_arrays(np.array([b, a]), 0.1, density=1.0, contact_i=[0], contact_j=[1],
                                contact_force=[[1.0, 0.0, 0.0]], bounds=[[-10] * 3, [20] * 3])
    got = -grid.deposit(snap, kernel).contact_stress[:, 0, 0] / (b - a)[0]
    s = (np.arange(20_000) + 0.5) / 20_000
    ref = np.zeros(len(X))
    for chunk in np.array_split(s, 8):
        pts = a[None, :] + chunk[:, None] * (b - a)[None, :]
        d2 = (((X[:, None, :] - pts[None, :, :]) * res) ** 2).sum(-1)
        ref += np.where(d2 < kernel.support ** 2, np.exp(-0.5 * d2 / 0.25), 0.0).sum(1)
    ref *= A / vavg / s.size
    print(f"max |got - ref| / max ref = {np.abs(got - ref).max() / ref.max():.2e}")
    assert np.abs(got - ref).max() <= 2e-6 * ref.max()


def test_deposit_into_a_running_sum_equals_the_sum_of_deposits():
    """UniformGrid.deposit(..., out=acc) adds into acc: equal to adding separate deposits (to rounding),
    including a group (walls) that only a later snapshot writes; a grid of another shape is refused."""
    kernel = Gaussian(0.6)
    grid = UniformGrid([0, 0, -1], [4, 4, 5], (6, 5, 7))
    base = synthetic_packing(n=4)
    p, c = base.particles, base.contacts
    snaps = [base]
    for k in (1, 2):
        kw = {}
        if k == 2:  # walls only in the last snapshot
            kw = {"wall_i": [0, 3], "wall_force": [[0, 0, 1.0], [0.2, 0, 2.0]],
                  "wall_point": [p.position[0] - [0, 0, 0.1], p.position[3] - [0, 0, 0.1]]}
        snaps.append(Snapshot.from_arrays(p.position + 0.05 * k, p.diameter, mass=p.mass, velocity=p.velocity * k,
                                          contact_i=c.i, contact_j=c.j, contact_force=c.force * (1 + k),
                                          bounds=[base.lower, base.upper], periodic=base.periodic, **kw))
    acc = grid.accumulator()
    for s in snaps:
        total = grid.deposit(s, kernel, out=acc)
    ref = grid.deposit(snaps[0], kernel) + grid.deposit(snaps[1], kernel) + grid.deposit(snaps[2], kernel)
    assert np.abs(ref.wall_force).max() > 0
    for name, v in ref.as_dict().items():
        np.testing.assert_allclose(getattr(total, name), v, rtol=0, atol=1e-13 * max(np.abs(v).max(), 1e-300))
    with pytest.raises(ParameterError, match="accumulator is for a grid"):
        UniformGrid([0, 0, -1], [4, 4, 5], (6, 5, 8)).deposit(base, kernel, out=acc)


def test_time_average_without_standard_errors_on_a_grid_equals_the_one_with():
    from demcg.api import coarse_grain

    base = synthetic_packing(n=4)
    p, c = base.particles, base.contacts
    snaps = [Snapshot.from_arrays(p.position, p.diameter, mass=p.mass, velocity=p.velocity * (1 + 0.3 * k),
                                  contact_i=c.i, contact_j=c.j, contact_force=c.force * (1 + k),
                                  bounds=[base.lower, base.upper], periodic=base.periodic, time=0.1 * k)
             for k in range(3)]
    grid = UniformGrid([0, 0, -1], [4, 4, 5], (6, 5, 7))
    a = coarse_grain(snaps, grid, Gaussian(0.6))
    b = coarse_grain(iter(snaps), grid, Gaussian(0.6), standard_errors=False)
    assert b.se == {} and b.n_snapshots == 3 and b.times == a.times
    for name in ("rho", "u", "sigma_k", "sigma_c", "sigma", "p", "T", "fabric"):
        np.testing.assert_allclose(b[name], a[name], rtol=1e-12, atol=1e-12 * np.abs(a[name]).max())


def test_coarse_grain_exclude_fixed_equals_the_grid_deposit():
    """coarse_grain(..., exclude_fixed=True) passes the option to UniformGrid.deposit on every path
    (one snapshot, a series with and without standard errors, spatial blocks on Dask threads)."""
    from demcg.api import coarse_grain
    from demcg.fields import derive

    snap = synthetic_packing(n=4, fixed=True)
    assert snap.particles.fixed.any() and not snap.particles.fixed.all()
    grid = UniformGrid([0, 0, -1], [4, 4, 5], (6, 5, 7))
    k = Gaussian(0.6)
    ref = derive(grid.deposit(snap, k, exclude_fixed=True), 3, None, "tension")
    full = derive(grid.deposit(snap, k), 3, None, "tension")
    assert not np.allclose(ref["rho"], full["rho"])
    one = coarse_grain(snap, grid, k, exclude_fixed=True)
    series = coarse_grain([snap, snap], grid, k, exclude_fixed=True)
    nose = coarse_grain(iter([snap, snap]), grid, k, exclude_fixed=True, standard_errors=False)
    blocks = coarse_grain(snap, grid, k, exclude_fixed=True, scheduler="threads")
    for f in (one, series, nose, blocks):
        for name in ("rho", "u", "sigma_c", "sigma_w", "wall_force", "p"):
            np.testing.assert_allclose(f[name], ref[name], rtol=1e-12, atol=1e-12 * np.abs(ref[name]).max())
    assert one.attrs["fixed_particles"] == "boundary (excluded)"
    assert coarse_grain(snap, grid, k).attrs["fixed_particles"] == "particles"
    import pyvista as pv

    from demcg.meshes.vtk import Mesh

    with pytest.raises(ParameterError, match="exclude_fixed needs a UniformGrid"):
        coarse_grain(snap, Mesh(pv.ImageData(dimensions=(3, 3, 3), spacing=(2, 2, 3))), k, exclude_fixed=True)


def test_erf_and_exp_polynomials_of_the_3d_segment_path():
    """The branch-free erf and exp of the vectorised 3-D path against libm's: erf to 4e-15 absolute on
    [-xmax, xmax] for the cutoffs it takes (measured 3.0e-15), exp to 6e-15 relative on the exponents it
    meets, [-6.25, 0] (measured 5.1e-15)."""
    from numba import njit

    from demcg.engine import uniform as eng

    @njit(cache=False)
    def erf_all(x, cf, it2):
        out = np.empty_like(x)
        for i in range(x.size):
            out[i] = eng._erf_poly(x[i], cf, it2)
        return out

    @njit(cache=False)
    def exp_all(y):
        out = np.empty_like(y)
        for i in range(y.size):
            out[i] = eng._exp_poly(y[i])
        return out

    for xmax in (0.3, 1.0, 3.0 / math.sqrt(2.0), eng.ERF_POLY_XMAX):
        cf = eng.erf_poly_coeffs(xmax)
        x = np.linspace(-xmax, xmax, 40001)
        ref = np.array([math.erf(t) for t in x])
        err = np.abs(erf_all(x, cf, 2.0 / xmax**2) - ref).max()
        assert err < 4e-15, (xmax, err)
    y = np.linspace(-eng.ERF_POLY_XMAX**2, 0.0, 40001)
    ref = np.array([math.exp(t) for t in y])
    err = np.abs(exp_all(y) / ref - 1.0).max()
    assert err < 6e-15, err


def test_fma_runs_equal_row_by_row_updates() -> None:
    # simd._fma_run{13,20}: v * (fa g[goff + t]) added along a run of rows, v held in registers, equals the
    # row-by-row update with the per-row weight (_fma20, _fman for 13) bit for bit, including the
    # n % 4 scalar tail (13) and an empty run
    from numba import njit

    from demcg.engine.uniform import simd

    @njit(cache=False)
    def runs(fn_id: int, acc: np.ndarray, base: int, stride: int, cnt: int, fa: float, g: np.ndarray, goff: int,
             v: np.ndarray) -> None:
        b, s, c, o = np.uint64(base), np.uint64(stride), np.uint64(cnt), np.uint64(goff)
        if fn_id == 13:
            simd._fma_run13(acc, b, s, c, fa, g, o, v)
        else:
            simd._fma_run20(acc, b, s, c, fa, g, o, v)

    @njit(cache=False, fastmath=True)  # as the engine's loops (the scalar tail contracted to a fused add)
    def rows(n: int, acc: np.ndarray, base: int, stride: int, cnt: int, fa: float, g: np.ndarray, goff: int,
             v: np.ndarray) -> None:
        for t in range(cnt):
            b, w = np.uint64(base + t * stride), fa * g[goff + t]
            if n == 20:
                simd._fma20(acc, b, w, v)
            else:
                simd._fman(acc, b, w, v, n)

    rng = np.random.default_rng(5)
    for n in (13, 20):
        v = rng.normal(size=n)
        g = rng.random(40)
        for cnt, base, stride, goff in ((7, 3, n + 2, 5), (1, 0, n, 0), (0, 4, n, 2), (12, 11, 3 * n, 17)):
            a = rng.normal(size=base + stride * max(cnt, 1) + n)
            before = a.copy()
            b = a.copy()
            runs(n, a, base, stride, cnt, 0.37, g, goff, v)
            rows(n, b, base, stride, cnt, 0.37, g, goff, v)
            assert np.array_equal(a, b), (n, cnt)
            changed = np.flatnonzero(a != before)
            if cnt == 0:
                assert changed.size == 0
            else:  # exactly the n values of each of the cnt rows
                want = (base + stride * np.arange(cnt)[:, None] + np.arange(n)[None, :]).reshape(-1)
                assert set(changed.tolist()) <= set(want.tolist()) and changed.size >= want.size - 2, (n, cnt)
        ref = np.zeros(n)
        rows(n, ref, 0, n, 1, 1.0, np.ones(1), 0, v)
        assert np.array_equal(ref, v)  # the reference itself adds 1.0 * v to zeros
