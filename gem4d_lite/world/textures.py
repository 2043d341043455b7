"""Blob textures of the toy world's objects: a few high-contrast blobs (darker or lighter spots, a few
pixels wide at 64x64) placed on the surface in object coordinates, so that a point tracker can follow
the surface and a tiny VAE can still reproduce it (docs/design.md §9: trackable but low-frequency).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree


@dataclass
class BlobTexture:
    """Albedo = base color scaled by (1 + amplitude * exp(-d^2 / 2 r^2)) of the nearest blob.

    The nearest blob of a surface point (`nearest`) is exactly what `scipy.spatial.cKDTree.query(
    points, k=1)` over the centers returns, distance and index bit for bit, but most points are not
    asked of the tree any more (it cost ~0.3-0.5 us a point, ~3x a whole bare embree cast):

    * few blobs x few points (<= BRUTE_PAIRS pairs, e.g. a block's 16 blobs): every blob is every
      point's candidate (`_nearest_among`), a few (K, N) numpy passes;
    * otherwise a `_BlobGrid`, built lazily once this texture has been asked about
      `_BlobGrid.BUILD_AFTER` points in all (the table's first render; until then the tree answers)
      and cached: a uniform grid of cubic cells over the centers' bounding box (padded), each cell
      that a query reached holding the short list of centers that can be nearest to a point of the
      cell; see `_BlobGrid` for why that list cannot miss the nearest center.

    Why the bits are the tree's: cKDTree's k=1 distance is sqrt((dx*dx + dy*dy) + dz*dz), summed
    left to right (tests/world/test_blob_lookup.py checks this on a million points), and both paths
    compute every candidate's squared distance with those same operations and take the smallest, so
    the winner and its distance are the tree's whenever the winner is unique. Where it is not clear
    cut (the two best within a relative TIE = 1e-9 in squared distance: equidistant blobs, whose
    winner depends on the tree's traversal), and for points outside the grid or in a cell with too
    many candidates, the tree itself answers those few points.
    """

    centers: np.ndarray  # (K, 3) blob centers in object coordinates, meters
    amplitudes: np.ndarray  # (K,) in [-1, 1]: negative darkens, positive lightens
    radius: float  # meters

    def __post_init__(self):
        self._tree = cKDTree(self.centers)
        self._grid = None
        self._asked = 0  # points looked up before the grid was built

    def nearest(self, points_local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance (N,) meters and index (N,) of the nearest blob of points (N, 3): `cKDTree.query(points, k=1)`'s.

        Few blobs x few points (at most BRUTE_PAIRS pairs): every blob is a candidate (`_nearest_among`);
        otherwise the grid, once this texture has been asked about BUILD_AFTER points in all and for lookups of
        at least MIN_QUERY points (below that, the tree answers faster than the grid's fixed costs).
        """
        n = len(points_local) if np.ndim(points_local) == 2 and np.shape(points_local)[1] == 3 else 0
        if n == 0:
            return self._tree.query(points_local, k=1)
        if n * len(self.centers) <= BRUTE_PAIRS:
            return _nearest_among(self._tree, np.asarray(points_local, dtype=np.float64))
        if self._grid is None:
            self._asked += n
            if self._asked < _BlobGrid.BUILD_AFTER:
                return self._tree.query(points_local, k=1)
            self._grid = _BlobGrid(self._tree)
        if n < _BlobGrid.MIN_QUERY:
            return self._tree.query(points_local, k=1)
        return self._grid.nearest(points_local)

    def weight(self, points_local: np.ndarray) -> np.ndarray:
        """(N,) amplitude * exp(-d^2 / 2 r^2) of each point's nearest blob: what `tint` applies to the base color.

        One array, updated in place, with the operations (and bits) of
        np.exp(-0.5 * (dist / radius) ** 2) * amplitudes[idx] (numpy's x ** 2 is x * x)."""
        dist, idx = self.nearest(points_local)
        w = dist / self.radius
        np.multiply(w, w, out=w)
        w *= -0.5
        np.exp(w, out=w)
        w *= np.take(self.amplitudes, idx)
        return w

    def albedo(self, points_local: np.ndarray, base_rgb: np.ndarray) -> np.ndarray:
        """(N, 3) albedo in [0, 1] of surface points (N, 3) in object coordinates."""
        return tint(base_rgb, self.weight(points_local))


def tint(base_rgb: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """(N, 3) base colors (3,) or (N, 3) lightened (weight > 0) or darkened (weight < 0) by weights (N,), in [0, 1]:
    base + (1 - base) * w where w > 0, else base * (1 + w)."""
    base = np.broadcast_to(np.asarray(base_rgb, dtype=np.float64), (len(weight), 3))
    return np.ascontiguousarray(tint_rows(np.ascontiguousarray(base.T), weight).T)


def tint_rows(base: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """`tint` by color channel: base colors (3, N) float64 and weights (N,) -> tinted colors (3, N) in [0, 1]. The
    same operations on every element as `tint`; each channel is one contiguous row (no strided (N, 3) access)."""
    darker = base * (1.0 + weight)
    lighter = 1.0 - base
    lighter *= weight
    lighter += base  # base + (1 - base) * w
    out = np.where(weight > 0, lighter, darker)
    return np.clip(out, 0.0, 1.0, out=out)


BRUTE_PAIRS = 1 << 16  # (points x blobs) up to which every blob is every point's candidate
TIE = 1e-9  # relative gap in squared distance under which two candidates go to the tree


def _nearest_among(tree: cKDTree, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """cKDTree.query(points, k=1) of points (N, 3) float64, every center of the tree a candidate: (N,) distance, index.

    Squared distances in the tree's order ((dx*dx + dy*dy) + dz*dz, then sqrt); points whose two best centers are
    within TIE are answered by the tree itself."""
    d = tree.data.T[:, :, None] - np.asarray(points).T[:, None, :]  # (3, K, N): all coordinates in one pass
    np.multiply(d, d, out=d)
    d2 = np.add(d[0], d[1], out=d[0])
    d2 += d[2]  # (K, N)
    best = d2.min(0)  # a reduction over rows: whole-row passes, unlike argmin(0)
    far = d2 > best + best * TIE  # (K, N): False at each point's best center and at any within TIE of it
    idx = far.argmin(0)  # the best center, where it is the only one not far (elsewhere the tree answers)
    dist = np.sqrt(best)
    if np.count_nonzero(far) < far.size - far.shape[1]:  # some point has two centers not far (or is NaN)
        tie = np.nonzero(far.shape[0] - np.count_nonzero(far, axis=0) > 1)[0]
        dist[tie], idx[tie] = tree.query(points[tie], k=1)
    return dist, idx


class _BlobGrid:
    """Exact nearest-center lookup (cKDTree's answer, bit for bit) through a grid of per-cell candidate lists.

    Cells are cubes of side `CELL_SIZE` x the median distance between neighboring centers, over the
    centers' bounding box padded by `PAD` x its largest extent on every side. A cell's candidates
    are built the first time a query lands in it: every center c whose distance to the cell's box
    B (grown by a hair, so that rounding in the point-to-cell mapping cannot put a point outside
    its cell's box) is at most U = min over centers c' of the largest distance from c' to B. A
    center farther than U from B is farther from every point p of B than the center c' that
    attains U, so it is never nearest; the nearest center of p is always in the list. The lists
    are found with the KD-tree (the candidates lie within U + half the box diagonal of the box
    center, and its k nearest neighbors are asked for with k growing until that ball is covered)
    and compared with a relative slack of 1e-9, so rounding can only add candidates, never drop
    one. A list of two or more then loses every center that another one of the list beats everywhere
    in the box by more than `margin` (a half-space test, `_undominated`): such a center is nearest
    to no point of the cell, which halves the candidates of a typical cell near a boundary between two
    blobs' regions. Lists are stored by length bucket (1, 2, 4, 8, 16 wide, padded with a far-away dummy
    center) so that a query does as few distance computations as its cells need.

    A point then costs: its cell, a gather of its cell's candidates' coordinates, their squared
    distances in cKDTree's order of operations ((dx*dx + dy*dy) + dz*dz, then sqrt: the tree's
    `dist` bit for bit), and the argmin. Points that the grid cannot settle go to the tree: outside
    the grid, in a cell with more than MAX_CANDIDATES candidates (far from every center, e.g. inside
    a hollow box), or whose two best candidates are within a relative TIE of each other in squared
    distance (which of two equidistant centers the tree returns depends on its traversal order).
    """

    CELL_SIZE = 0.4  # cell side / median nearest-neighbor distance between centers
    PAD = 0.05  # padding of the centers' bounding box on every side / its largest extent
    MAX_CELLS = 1 << 20
    WIDTHS = (1, 2, 4, 8, 16)  # candidate-list buckets; MAX_CANDIDATES = the widest
    MAX_CANDIDATES = WIDTHS[-1]
    TIE = TIE
    BUILD_AFTER = 4096  # the grid is built once a texture has been asked about this many points in all
    MIN_QUERY = 512  # smaller lookups go to the tree (it answers them faster than the grid's fixed costs)
    _FALLBACK = len(WIDTHS)  # bucket code of cells answered by the tree
    _FAR = 1e150  # coordinates of the dummy center that pads short lists (squared distance ~3e300, finite)

    def __init__(self, tree: cKDTree):
        self.tree = tree
        self.centers = np.ascontiguousarray(tree.data, dtype=np.float64)
        n = self.n = len(self.centers)
        lo, hi = self.centers.min(0), self.centers.max(0)
        extent = float((hi - lo).max())
        spacing = float(np.median(tree.query(self.centers, k=2)[0][:, 1])) if n > 1 else 0.0
        if not np.isfinite(spacing) or spacing <= 0.0:
            spacing = extent / max(n, 1) ** 0.5 if extent > 0 else 1.0
        pad = self.PAD * extent + 1e-3 * spacing
        self.origin = lo - pad
        span = hi - lo + 2 * pad
        h = self.CELL_SIZE * spacing
        shape = np.maximum(np.ceil(span / h), 1)
        while shape.prod() > self.MAX_CELLS:
            h *= 1.25
            shape = np.maximum(np.ceil(span / h), 1)
        self.h, self.inv_h = h, 1.0 / h
        self.shape = shape.astype(np.int64)
        self.shape_f = shape
        self.n_cells = int(self.shape.prod())
        # a hair around every cell: float rounding in the point -> cell mapping stays inside it
        scale = float(np.abs(np.concatenate([self.origin, self.origin + span])).max())
        self.eps = 1e-6 * h + 1e-13 * scale
        # squared meters by which a center must beat another everywhere in a cell to drop it from the cell's list:
        # far above the rounding of any squared distance in the grid (~1e-16 scale^2)
        self.margin = 1e-9 * scale * scale
        # slot of each cell (and, last, of every point outside the grid): list row * 8 + bucket; -1 not built yet
        self.slot = np.full(self.n_cells + 1, -1, dtype=np.int32)
        self.slot[self.n_cells] = self._FALLBACK
        self.padded = np.vstack([self.centers, np.full((1, 3), self._FAR)])  # index n: the dummy center
        self.lists = [np.zeros((w, 0), dtype=np.intp) for w in self.WIDTHS]  # (width, rows) center indices
        self.coords = [np.zeros((3, w, 0)) for w in self.WIDTHS]  # (3, width, rows) their x, y, z

    # ------------------------------------------------------------------ building
    def _build(self, cells: np.ndarray) -> None:
        """Candidate lists of the cells (C,) flat indices, not built yet."""
        ijk = np.stack(np.unravel_index(cells, tuple(self.shape))).astype(np.float64)  # (3, C)
        lo = self.origin[:, None] + ijk * self.h - self.eps  # (3, C): the cells' boxes, grown by eps
        hi = self.origin[:, None] + (ijk + 1) * self.h + self.eps
        center = (0.5 * (lo + hi)).T
        half_diagonal = 0.5 * np.sqrt(((hi - lo) ** 2).sum(0))
        todo = np.arange(len(cells))
        k = min(4, self.n)
        radius = None
        while len(todo):
            dd, jj = self.tree.query(center[todo], k=k)
            dd, jj = dd.reshape(len(todo), k), jj.reshape(len(todo), k)
            if radius is None:  # U <= the largest distance from the box center's nearest center to the box
                c = self.centers[jj[:, 0]].T
                far = np.maximum(c - lo, hi - c)
                radius = (np.sqrt((far * far).sum(0)) + half_diagonal) * (1 + 1e-9)
            covered = (dd[:, -1] > radius[todo]) | (k == self.n)
            done = todo[covered]
            if len(done):
                self._store(cells[done], jj[covered].T, lo[:, done], hi[:, done])
            todo = todo[~covered]
            if k >= 4 * self.MAX_CANDIDATES:
                break  # far from every center: these cells go to the tree
            k = min(4 * k, self.n)
        self.slot[cells[todo]] = self._FALLBACK

    def _store(self, cells: np.ndarray, near: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
        """Keep, of each cell's nearest centers near (k, C) (a superset of its candidates), the candidates; store the
        lists and set the cells' slots (_FALLBACK where a list is longer than MAX_CANDIDATES). lo, hi: (3, C)."""
        min_d2 = np.zeros(near.shape)
        max_d2 = np.zeros(near.shape)
        for axis in range(3):
            c = self.centers[near, axis]  # (k, C)
            below = c - lo[axis]
            above = hi[axis] - c
            gap = np.minimum(below, above)  # negative: how far outside the box along this axis
            np.minimum(gap, 0.0, out=gap)
            gap *= gap
            min_d2 += gap
            far = np.maximum(below, above, out=below)  # distance to the farther face
            far *= far
            max_d2 += far
        keep = min_d2 <= max_d2.min(0) * (1 + 1e-9)  # (k, C)
        count = np.count_nonzero(keep, axis=0)
        bucket = np.searchsorted(self.WIDTHS, count)  # == _FALLBACK where count > MAX_CANDIDATES
        self.slot[cells[bucket == self._FALLBACK]] = self._FALLBACK
        ids = np.full((max(self.MAX_CANDIDATES, len(near)), len(cells)), self.n, dtype=np.intp)
        j, col = np.nonzero(keep)
        ids[(np.cumsum(keep, axis=0) - 1)[j, col], col] = near[j, col]  # each cell's candidates, first rows
        for b, width in enumerate(self.WIDTHS[1:], 1):  # lists of two or more: drop the dominated candidates
            sel = np.nonzero(bucket == b)[0]
            if len(sel):
                ids[:width, sel], count[sel] = self._undominated(ids[:width, sel], lo[:, sel], hi[:, sel])
        bucket = np.searchsorted(self.WIDTHS, count)
        for b, width in enumerate(self.WIDTHS):
            sel = np.nonzero(bucket == b)[0]
            if not len(sel):
                continue
            lists = ids[:width, sel]
            start = self.lists[b].shape[1]
            self.lists[b] = np.concatenate([self.lists[b], lists], axis=1)
            self.coords[b] = np.concatenate([self.coords[b], self.padded[lists].transpose(2, 0, 1)], axis=2)
            self.slot[cells[sel]] = (np.arange(start, start + len(sel)) * 8 + b).astype(np.int32)

    def _undominated(self, lists: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Drop from candidate lists (w, C) (center indices, n: the dummy) of cells with boxes lo, hi (3, C) every
        center a that another one b beats by more than `margin` everywhere in the box: the minimum over the box of
        |p - a|^2 - |p - b|^2 = 2 p . (b - a) + |a|^2 - |b|^2 (linear in p, so taken at the box's corners, axis by
        axis). Returns the lists with the rest moved to their first rows (w, C) and the rest's counts (C,)."""
        c = self.padded[lists].transpose(2, 0, 1)  # (3, w, C)
        v = c[:, None] - c[:, :, None]  # (3, a, b, C): b - a
        low = np.minimum(lo[:, None, None] * v, hi[:, None, None] * v).sum(0)  # (a, b, C): min of p . (b - a)
        sq = (c * c).sum(0)  # (w, C)
        beaten = 2 * low + (sq[:, None] - sq[None]) > self.margin  # (a, b, C)
        keep = ~beaten.any(1) & (lists < self.n)  # (a, C)
        out = np.full_like(lists, self.n)
        j, col = np.nonzero(keep)
        out[(np.cumsum(keep, axis=0) - 1)[j, col], col] = lists[j, col]
        return out, np.count_nonzero(keep, axis=0)

    # ------------------------------------------------------------------ queries
    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """cKDTree.query(points, k=1) of points (N, 3): distance (N,) float64, index (N,) intp."""
        p = np.asarray(points, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
            return self.tree.query(p, k=1)
        xyz = p.T  # (3, N): a coordinate is one row (contiguous when the caller's points are stored by coordinate)
        flat = self._cells(xyz)
        slot = self.slot[flat]
        missing = slot < 0
        if missing.any():
            new = np.zeros(len(self.slot), dtype=bool)  # np.unique, without sorting N indices
            new[flat[missing]] = True
            self._build(np.flatnonzero(new))
            slot = self.slot[flat]
        bucket = slot & 7
        row = slot >> 3
        best = np.empty(len(p))  # squared distance to the nearest center
        idx = np.empty(len(p), dtype=np.intp)
        to_tree = [np.nonzero(bucket == self._FALLBACK)[0]]
        best[to_tree[0]] = 0.0  # answered by the tree below
        for b, width in enumerate(self.WIDTHS):
            sel = np.nonzero(bucket == b)[0]
            if len(sel):
                best[sel], idx[sel], tie = self._nearest_in_bucket(b, row[sel], np.take(xyz, sel, axis=1))
                to_tree.append(sel[tie])
        dist = np.sqrt(best, out=best)
        to_tree = np.concatenate(to_tree)
        if len(to_tree):
            dist[to_tree], idx[to_tree] = self.tree.query(p[to_tree], k=1)
        return dist, idx

    def _nearest_in_bucket(self, b: int, rows: np.ndarray, xyz: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Of points xyz (3, n) whose cells' lists are rows (n,) of bucket b: the squared distance (n,) to the nearest
        candidate, its center index (n,) and the points (m,) whose two best candidates are within TIE."""
        d = np.take(self.coords[b], rows, axis=2)  # (3, width, n): the candidates' x, y, z
        d -= xyz[:, None]
        np.multiply(d, d, out=d)
        d2 = np.add(d[0], d[1], out=d[0])
        d2 += d[2]  # (width, n): (dx*dx + dy*dy) + dz*dz, cKDTree's order of operations
        lists = self.lists[b]
        if len(d2) == 1:
            return d2[0], np.take(lists[0], rows), np.zeros(0, dtype=np.intp)
        best = d2.min(0)
        far = d2 > best + best * self.TIE  # False at the best candidate and at any within TIE of it
        k = far.argmin(0)  # the best candidate, where it is the only one not far
        k *= lists.shape[1]
        k += rows
        tie = np.nonzero(len(d2) - np.count_nonzero(far, axis=0) > 1)[0]
        return best, np.take(lists, k), tie

    def _cells(self, xyz: np.ndarray) -> np.ndarray:
        """Flat cell index (N,) intp of points xyz (3, N); n_cells for a point outside the grid."""
        g = xyz - self.origin[:, None]
        g *= self.inv_h
        f = np.floor(g, out=g)  # (3, N) cell coordinates
        nx, ny, nz = self.shape_f
        flat = f[0] * ny
        flat += f[1]
        flat *= nz
        flat += f[2]
        if not (f.min() >= 0 and np.all(f.max(axis=1) < self.shape_f)):
            inside = np.all(f >= 0, axis=0) & np.all(f < self.shape_f[:, None], axis=0)  # False for NaN
            flat = np.where(inside, flat, self.n_cells)
        return flat.astype(np.intp)


def make_blob_texture(mesh: trimesh.Trimesh, rng: np.random.Generator, radius: float,
                      density: float = 0.22, contrast: float = 0.75) -> BlobTexture:
    """Blobs scattered uniformly over the surface: `density` blobs per radius^2 of area (at least 3).

    Each blob darkens (65 %) or lightens (35 %) the base color by up to `contrast`.
    """
    count = max(3, int(round(density * mesh.area / radius**2)))
    centers, _ = trimesh.sample.sample_surface(mesh, count, seed=int(rng.integers(2**31)))
    signs = rng.choice([-1.0, 1.0], size=count, p=[0.65, 0.35])
    amplitudes = signs * contrast * rng.uniform(0.7, 1.0, size=count)
    return BlobTexture(np.asarray(centers), amplitudes, radius)
