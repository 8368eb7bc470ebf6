"""Compiled (numba ``@njit(cache=True)``) kernels of the pole detector's hot path.

The detector (:mod:`companiond.core.perception.detector`) calls, per frame pair:

1. :func:`accumulate_voxels` once per camera: a fused pass over the strided depth image that
   validates each pixel, deprojects it, moves it to the levelled body frame and adds it to a voxel
   grid held in an open-addressing hash table (no point cloud is ever materialised).
2. :func:`radius_filter`: radius outlier removal on the voxel centroids (a voxel with fewer than
   ``min_neighbours`` other centroids within ``radius`` is dropped), through a coarse grid of
   cell size ``radius`` with linked lists, stopping as soon as enough neighbours are found.
3. :func:`column_histogram`: the paper's x-y histogram (counts) plus, per bin, which height slices
   are occupied (vertical structure).
4. :func:`fit_tilted_cylinder`: Gauss-Newton fit of a cylinder with a small tilt to a candidate's
   points, with trimming, giving the centreline at the vehicle's height and the radius.

Scratch memory lives in :class:`VoxelScratch`, allocated once per detector; an ever-increasing
``stamp`` marks which hash slots belong to the current frame, so nothing is cleared per frame.
All coordinates are metres in the levelled body (heading) frame: x forward, y right, z down.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

KEY_BITS = 11  # voxel index bits per axis: +-1024 voxels
KEY_OFFSET = 1 << (KEY_BITS - 1)
N_SLICES = 128  # height slices per histogram bin


class VoxelScratch:
    """Preallocated hash table and work arrays for one detector (not thread-safe)."""

    def __init__(self, capacity_log2: int = 18) -> None:
        cap = 1 << capacity_log2
        self.mask = cap - 1
        self.max_voxels = cap // 2  # keep the load factor <= 0.5
        self.keys = np.zeros(cap, dtype=np.int64)
        self.stamps = np.zeros(cap, dtype=np.int64)
        self.sums = np.zeros((cap, 3), dtype=np.float64)
        self.counts = np.zeros(cap, dtype=np.int64)
        self.slots = np.zeros(self.max_voxels, dtype=np.int64)
        self.stamp = 0
        # Coarse grid for the radius filter.
        self.c_keys = np.zeros(cap, dtype=np.int64)
        self.c_stamps = np.zeros(cap, dtype=np.int64)
        self.c_head = np.zeros(cap, dtype=np.int64)
        self.c_next = np.zeros(self.max_voxels, dtype=np.int64)

    def next_stamp(self) -> int:
        """A fresh frame id for the hash tables."""
        self.stamp += 1
        return self.stamp


@numba.njit(cache=True, inline="always")
def _hash(key: int, mask: int) -> int:
    return ((key * 0x9E3779B1) ^ (key >> 15)) & mask


@numba.njit(cache=True, inline="always")
def _voxel_key(ix: int, iy: int, iz: int) -> int:
    return (
        ((ix + KEY_OFFSET) << (2 * KEY_BITS)) | ((iy + KEY_OFFSET) << KEY_BITS) | (iz + KEY_OFFSET)
    )


@numba.njit(cache=True)
def accumulate_voxels(
    depth,
    stride,
    depth_scale,
    min_range,
    max_range,
    ray_x,
    ray_y,
    m,
    t,
    inv_voxel,
    keys,
    stamps,
    sums,
    counts,
    slots,
    n_slots,
    stamp,
    mask,
):
    """Add the camera's valid strided pixels to the voxel table; returns (n_slots, n_points).

    ``ray_x`` / ``ray_y`` are the optical x/z and y/z of the strided columns / rows; ``m``, ``t``
    map the optical frame to the levelled body frame. Pixels that are 0, NaN, nearer than
    ``min_range`` or farther than ``max_range`` are skipped. When the table is full further new
    voxels are dropped (the caller sees n_slots == len(slots)).
    """
    h = ray_y.shape[0]
    w = ray_x.shape[0]
    max_slots = slots.shape[0]
    limit = max_range / depth_scale
    lower = min_range / depth_scale
    lim = 1 << (KEY_BITS - 1)
    n_points = 0
    for j in range(h):
        row = depth[j * stride]
        yv = ray_y[j]
        # Partial products along the row: p = z * (x * m[:, 0] + (y * m[:, 1] + m[:, 2])) + t
        b0 = yv * m[0, 1] + m[0, 2]
        b1 = yv * m[1, 1] + m[1, 2]
        b2 = yv * m[2, 1] + m[2, 2]
        for i in range(w):
            d = row[i * stride]
            if not (d >= lower and d <= limit and d > 0):  # also rejects NaN
                continue
            z = d * depth_scale
            xu = ray_x[i]
            px = z * (xu * m[0, 0] + b0) + t[0]
            py = z * (xu * m[1, 0] + b1) + t[1]
            pz = z * (xu * m[2, 0] + b2) + t[2]
            ix = int(math.floor(px * inv_voxel))
            iy = int(math.floor(py * inv_voxel))
            iz = int(math.floor(pz * inv_voxel))
            if abs(ix) >= lim or abs(iy) >= lim or abs(iz) >= lim:
                continue
            key = _voxel_key(ix, iy, iz)
            s = _hash(key, mask)
            while True:
                if stamps[s] != stamp:
                    if n_slots >= max_slots:
                        s = -1
                        break
                    stamps[s] = stamp
                    keys[s] = key
                    sums[s, 0] = 0.0
                    sums[s, 1] = 0.0
                    sums[s, 2] = 0.0
                    counts[s] = 0
                    slots[n_slots] = s
                    n_slots += 1
                    break
                if keys[s] == key:
                    break
                s = (s + 1) & mask
            if s < 0:
                continue
            sums[s, 0] += px
            sums[s, 1] += py
            sums[s, 2] += pz
            counts[s] += 1
            n_points += 1
    return n_slots, n_points


@numba.njit(cache=True)
def voxel_centroids(sums, counts, slots, n_slots):
    """Centroids (n, 3) and point counts (n,) of the voxels in insertion order."""
    pts = np.empty((n_slots, 3), dtype=np.float64)
    cnt = np.empty(n_slots, dtype=np.int64)
    for k in range(n_slots):
        s = slots[k]
        c = counts[s]
        pts[k, 0] = sums[s, 0] / c
        pts[k, 1] = sums[s, 1] / c
        pts[k, 2] = sums[s, 2] / c
        cnt[k] = c
    return pts, cnt


@numba.njit(cache=True)
def radius_filter(pts, radius, min_neighbours, c_keys, c_stamps, c_head, c_next, stamp, mask):
    """Keep-mask: True where at least ``min_neighbours`` other points lie within ``radius``."""
    n = pts.shape[0]
    keep = np.zeros(n, dtype=np.bool_)
    if min_neighbours <= 0:
        keep[:] = True
        return keep
    inv = 1.0 / radius
    r2 = radius * radius
    lim = 1 << (KEY_BITS - 1)
    cell = np.empty((n, 3), dtype=np.int64)
    for k in range(n):
        ix = int(math.floor(pts[k, 0] * inv))
        iy = int(math.floor(pts[k, 1] * inv))
        iz = int(math.floor(pts[k, 2] * inv))
        cell[k, 0] = ix
        cell[k, 1] = iy
        cell[k, 2] = iz
        c_next[k] = -1
        if abs(ix) >= lim or abs(iy) >= lim or abs(iz) >= lim:
            continue
        key = _voxel_key(ix, iy, iz)
        s = _hash(key, mask)
        while True:
            if c_stamps[s] != stamp:
                c_stamps[s] = stamp
                c_keys[s] = key
                c_head[s] = k
                break
            if c_keys[s] == key:
                c_next[k] = c_head[s]
                c_head[s] = k
                break
            s = (s + 1) & mask
    for k in range(n):
        found = 0
        x, y, z = pts[k, 0], pts[k, 1], pts[k, 2]
        # Own cell first: on a surface it nearly always holds enough neighbours.
        for o in range(27):
            dx = (o + 13) % 27 % 3 - 1
            dy = (o + 13) % 27 // 3 % 3 - 1
            dz = (o + 13) % 27 // 9 - 1
            ix, iy, iz = cell[k, 0] + dx, cell[k, 1] + dy, cell[k, 2] + dz
            if abs(ix) >= lim or abs(iy) >= lim or abs(iz) >= lim:
                continue
            key = _voxel_key(ix, iy, iz)
            s = _hash(key, mask)
            head = -1
            while c_stamps[s] == stamp:
                if c_keys[s] == key:
                    head = c_head[s]
                    break
                s = (s + 1) & mask
            q = head
            while q >= 0:
                if q != k:
                    ex = pts[q, 0] - x
                    ey = pts[q, 1] - y
                    ez = pts[q, 2] - z
                    if ex * ex + ey * ey + ez * ez <= r2:
                        found += 1
                        if found >= min_neighbours:
                            break
                q = c_next[q]
            if found >= min_neighbours:
                keep[k] = True
                break
    return keep


@numba.njit(cache=True)
def column_histogram(pts, keep, bin_m, half_extent_m, slice_m, z0_m):
    """The x-y histogram over [-half, half)^2 with ``bin_m`` bins: counts (nb, nb) and per-bin
    height-slice occupancy (nb, nb, N_SLICES) for slices of ``slice_m`` from ``z0_m`` (z down)."""
    nb = int(math.ceil(2.0 * half_extent_m / bin_m))
    counts = np.zeros((nb, nb), dtype=np.int64)
    occ = np.zeros((nb, nb, N_SLICES), dtype=np.bool_)
    inv = 1.0 / bin_m
    for k in range(pts.shape[0]):
        if not keep[k]:
            continue
        bx = int(math.floor((pts[k, 0] + half_extent_m) * inv))
        by = int(math.floor((pts[k, 1] + half_extent_m) * inv))
        if bx < 0 or by < 0 or bx >= nb or by >= nb:
            continue
        counts[bx, by] += 1
        sz = int(math.floor((pts[k, 2] - z0_m) / slice_m))
        if 0 <= sz < N_SLICES:
            occ[bx, by, sz] = True
    return counts, occ


@numba.njit(cache=True)
def block_extent(occ, counts):
    """Per bin: number of height slices occupied anywhere in its 3x3 block of bins."""
    nb = counts.shape[0]
    out = np.zeros((nb, nb), dtype=np.int64)
    tmp = np.zeros(N_SLICES, dtype=np.bool_)
    for bx in range(nb):
        for by in range(nb):
            any_pts = False
            for ax in range(max(0, bx - 1), min(nb, bx + 2)):
                for ay in range(max(0, by - 1), min(nb, by + 2)):
                    if counts[ax, ay] > 0:
                        any_pts = True
            if not any_pts:
                continue
            tmp[:] = False
            for ax in range(max(0, bx - 1), min(nb, bx + 2)):
                for ay in range(max(0, by - 1), min(nb, by + 2)):
                    if counts[ax, ay] == 0:
                        continue
                    for s in range(N_SLICES):
                        if occ[ax, ay, s]:
                            tmp[s] = True
            out[bx, by] = np.sum(tmp)
    return out


@numba.njit(cache=True)
def column_points(pts, keep, cx, cy, gather_m, cell_m, slice_m, min_slices):
    """Indices of the kept points within ``gather_m`` of (cx, cy) that sit in a ``cell_m`` x-y
    cell occupied at ``min_slices`` or more height slices (vertical structure, not ground,
    crossarm or wires)."""
    n = pts.shape[0]
    nc = int(math.ceil(2.0 * gather_m / cell_m)) + 1
    occ = np.zeros((nc, nc, N_SLICES), dtype=np.bool_)
    cand = np.empty(n, dtype=np.int64)
    ccell = np.empty((n, 2), dtype=np.int64)
    nk = 0
    g2 = gather_m * gather_m
    zmin = 1e9
    for k in range(n):
        if keep[k]:
            dx = pts[k, 0] - cx
            dy = pts[k, 1] - cy
            if dx * dx + dy * dy <= g2:
                zmin = min(zmin, pts[k, 2])
    for k in range(n):
        if not keep[k]:
            continue
        dx = pts[k, 0] - cx
        dy = pts[k, 1] - cy
        if dx * dx + dy * dy > g2:
            continue
        i = int(math.floor((dx + gather_m) / cell_m))
        j = int(math.floor((dy + gather_m) / cell_m))
        s = int(math.floor((pts[k, 2] - zmin) / slice_m))
        if i < 0 or j < 0 or i >= nc or j >= nc:
            continue
        if 0 <= s < N_SLICES:
            occ[i, j, s] = True
        cand[nk] = k
        ccell[nk, 0] = i
        ccell[nk, 1] = j
        nk += 1
    ncount = np.zeros((nc, nc), dtype=np.int64)
    for i in range(nc):
        for j in range(nc):
            ncount[i, j] = np.sum(occ[i, j])
    out = np.empty(nk, dtype=np.int64)
    m = 0
    for q in range(nk):
        if ncount[ccell[q, 0], ccell[q, 1]] >= min_slices:
            out[m] = cand[q]
            m += 1
    return out[:m]


@numba.njit(cache=True)
def _solve_spd(a, b):
    """Solve the small symmetric positive-definite system a x = b (Cholesky; no LAPACK)."""
    n = b.shape[0]
    low = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = a[i, j]
            for q in range(j):
                s -= low[i, q] * low[j, q]
            if i == j:
                low[i, i] = math.sqrt(s) if s > 1e-300 else 1e-150
            else:
                low[i, j] = s / low[j, j]
    y = np.zeros(n)
    for i in range(n):
        s = b[i]
        for q in range(i):
            s -= low[i, q] * y[q]
        y[i] = s / low[i, i]
    x = np.zeros(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for q in range(i + 1, n):
            s -= low[q, i] * x[q]
        x[i] = s / low[i, i]
    return x


@numba.njit(cache=True)
def fit_tilted_cylinder(pts, idx, cx0, cy0, r0, fit_tilt, iters, trim_m):
    """Gauss-Newton fit of ``(x - cx - ax z)^2 + (y - cy - ay z)^2 = r^2`` to ``pts[idx]``.

    Returns ``(cx, cy, ax, ay, r, rms, n_inliers, ok)``: the centreline at z = 0 (the vehicle's
    height), its lean per metre of z, the radius, the inlier RMS residual. Points farther than
    ``max(trim_m, 3 rms)`` from the surface are dropped after the first iterations.
    ``fit_tilt`` False holds ax = ay = 0 (too little height to see a lean).
    """
    n = idx.shape[0]
    cx, cy, ax, ay, r = cx0, cy0, 0.0, 0.0, r0
    w = np.ones(n, dtype=np.bool_)
    npar = 5 if fit_tilt else 3
    rms = np.inf
    nin = n
    ok = False
    for it in range(iters):
        jtj = np.zeros((npar, npar))
        jtr = np.zeros(npar)
        ss = 0.0
        nin = 0
        for q in range(n):
            if not w[q]:
                continue
            k = idx[q]
            z = pts[k, 2]
            ex = pts[k, 0] - cx - ax * z
            ey = pts[k, 1] - cy - ay * z
            dist = math.sqrt(ex * ex + ey * ey)
            if dist < 1e-9:
                continue
            res = dist - r
            ux, uy = ex / dist, ey / dist
            # d res / d (cx, cy, r, ax, ay)
            jac = np.empty(npar)
            jac[0] = -ux
            jac[1] = -uy
            jac[2] = -1.0
            if fit_tilt:
                jac[3] = -ux * z
                jac[4] = -uy * z
            for a in range(npar):
                jtr[a] += jac[a] * res
                for b in range(npar):
                    jtj[a, b] += jac[a] * jac[b]
            ss += res * res
            nin += 1
        if nin < npar + 3:
            return cx, cy, ax, ay, r, np.inf, nin, False
        rms = math.sqrt(ss / nin)
        for a in range(npar):
            jtj[a, a] += 1e-9 + 1e-6 * jtj[a, a]
        delta = _solve_spd(jtj, -jtr)
        cx += delta[0]
        cy += delta[1]
        r += delta[2]
        if fit_tilt:
            ax += delta[3]
            ay += delta[4]
        if not (r > 0.0 and r < 5.0) or not math.isfinite(cx + cy + ax + ay):
            return cx, cy, ax, ay, r, np.inf, nin, False
        ok = True
        if it >= 2:
            thr = max(trim_m, 3.0 * rms)
            for q in range(n):
                k = idx[q]
                z = pts[k, 2]
                ex = pts[k, 0] - cx - ax * z
                ey = pts[k, 1] - cy - ay * z
                w[q] = abs(math.sqrt(ex * ex + ey * ey) - r) <= thr
    # Final statistics on the final inliers.
    ss = 0.0
    nin = 0
    for q in range(n):
        if w[q]:
            k = idx[q]
            z = pts[k, 2]
            ex = pts[k, 0] - cx - ax * z
            ey = pts[k, 1] - cy - ay * z
            res = math.sqrt(ex * ex + ey * ey) - r
            ss += res * res
            nin += 1
    rms = math.sqrt(ss / nin) if nin > 0 else np.inf
    return cx, cy, ax, ay, r, rms, nin, ok


def as_depth_array(depth: object, shape: tuple[int, int]) -> NDArray | None:
    """The frame's depth as a kernel-ready 2-D array, or None when it cannot be used.

    uint16 passes through; other real dtypes are read as depth units (NaN/inf/<= 0 invalid) via
    float32. Wrong shape, non-numeric or non-array input gives None.
    """
    if not isinstance(depth, np.ndarray) or depth.shape != shape:
        return None
    if depth.dtype == np.uint16:
        return depth
    if depth.dtype.kind in "iuf" and depth.dtype.itemsize <= 8:
        return depth.astype(np.float32)
    return None
