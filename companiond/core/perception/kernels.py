"""Compiled (numba ``@njit(cache=True, nogil=True)``) kernels of the pole detector's hot path.

nogil: the daemon runs the detector in an executor thread; releasing the GIL keeps the event
loop (setpoint timing) running while a frame pair is processed.

The detector (:mod:`companiond.core.perception.detector`) calls, per frame pair:

1. :func:`accumulate_voxels` once per camera (through :meth:`VoxelScratch.add_pixels`): a fused
   pass over the strided depth image that validates each pixel, deprojects it, moves it to the
   levelled body frame and adds it to a voxel grid indexed by an open-addressing hash table (no
   point cloud is ever materialised). It runs first on a coarse sample of the pixels (the ground
   test), then on all strided pixels, leaving out the points below ``z_skip`` (the ground) when
   the coarse pass found one.
2. :func:`radius_filter` (:meth:`VoxelScratch.radius_filter`): radius outlier removal on the voxel
   centroids (a voxel with fewer than ``min_neighbours`` other centroids within ``radius`` is
   dropped), through a coarse grid of cell size ``radius`` (points counting-sorted by cell, so a
   cell's points are contiguous; a dense grid over the bounding box, hashed when that is too
   large), stopping as soon as enough neighbours are found. Both grids count neighbours with
   :func:`neighbours_within`.
3. :func:`column_histogram`: the paper's x-y histogram (counts) plus, per bin, which height slices
   are occupied (vertical structure, a bitmask).
4. :func:`fit_tilted_cylinder`: Gauss-Newton fit of a cylinder with a small tilt to a candidate's
   points, with trimming, giving the centreline at the vehicle's height and the radius
   (a :class:`CylinderFit`).

Parameters cross into the compiled code as one-element numpy record arrays, built once per
detector: a :data:`PIXEL_PASS` record per camera and pixel sample (:class:`PixelSample`) and one
:data:`DETECTOR_PARAMS` record (:func:`detector_params`). A record array is typed by field
name, read-only, and costs numba's dispatcher less per call than the scalars it replaces (a
NamedTuple argument costs more).

Scratch memory lives in :class:`VoxelScratch`, allocated once per detector; an ever-increasing
``stamp`` marks which hash slots belong to the current frame, so nothing is cleared per frame.
All coordinates are metres in the levelled body (heading) frame: x forward, y right, z down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic
from numpy.typing import NDArray

KEY_BITS = 11  # voxel index bits per axis: +-1024 voxels
KEY_OFFSET = 1 << (KEY_BITS - 1)
N_SLICES = 96  # height slices per histogram bin (+-4.8 m at 0.1 m)

# How the voxel pass reads one camera's pixels (one record per camera and pixel sample).
PIXEL_PASS = np.dtype(
    [
        ("stride", np.int64),  # every stride-th pixel of the image, each way
        ("depth_scale_m", np.float64),  # metres per depth unit
        ("min_range_m", np.float64),  # nearer depth is invalid
        ("max_range_m", np.float64),  # farther depth is invalid
        ("inv_voxel_m", np.float64),  # 1 / voxel edge (1/m)
    ],
    align=True,
)

# The detector's parameters the histogram, column, fit and ground kernels read.
DETECTOR_PARAMS = np.dtype(
    [
        ("bin_m", np.float64),  # x-y histogram bin
        ("half_extent_m", np.float64),  # the histogram covers [-half, half)^2
        ("slice_m", np.float64),  # height slice of the occupancy masks and the ground test
        ("z0_m", np.float64),  # top (lowest z) of the N_SLICES height slices
        ("gather_radius_m", np.float64),  # column test: neighbourhood of a candidate
        ("column_cell_m", np.float64),  # column test: x-y cell
        ("column_min_slices", np.int64),  # column test: slices a pole-surface cell occupies
        ("pole_radius_m", np.float64),  # cylinder fit: starting radius
        ("fit_iterations", np.int64),  # cylinder fit: Gauss-Newton iterations at most
        ("trim_m", np.float64),  # cylinder fit: residual beyond which a point is out
        ("trim_cap_m", np.float64),  # cylinder fit: ... at most this plus trim_cap_per_m2 ...
        ("trim_cap_per_m2", np.float64),  # ... per m^2 of range, whatever its RMS
        ("ground_min_depth_m", np.float64),  # ground test: the ground lies below this z
        ("ground_min_fill", np.float64),  # ground test: share of its bounding box it fills
        # walls (structure.vertical_planes)
        ("plane_band_m", np.float64),  # a wall's noise band: half-width near the vehicle ...
        ("plane_band_per_m2", np.float64),  # ... plus this per m^2 of range
        ("plane_min_length_m", np.float64),  # a straight run of tall cells this long is a wall
        ("plane_max_gap_m", np.float64),  # ... with gaps up to this
        ("plane_iterations", np.int64),  # RANSAC pairs per wall
        ("max_planes", np.int64),  # walls sought per frame pair at most
        # the crossarm (structure.crossarm_fit)
        ("crossarm_window_m", np.float64),  # sought within this height of the top seen
        ("crossarm_reach_m", np.float64),  # ... and this far from the axis
        ("crossarm_band_m", np.float64),  # the bar's points lie this close to its line
    ],
    align=True,
)


def _record(dtype: np.dtype, values: dict[str, float]) -> NDArray:
    """A read-only one-element record array of ``dtype`` (every field named, none left out)."""
    if set(values) != set(dtype.names or ()):
        raise ValueError(f"fields {sorted(values)} do not match {dtype.names}")
    rec = np.zeros(1, dtype=dtype)
    for name, v in values.items():
        rec[name] = v
    rec.flags.writeable = False
    return rec


def detector_params(
    *,
    bin_m: float,
    half_extent_m: float,
    slice_m: float,
    z0_m: float,
    gather_radius_m: float,
    column_cell_m: float,
    column_min_slices: int,
    pole_radius_m: float,
    fit_iterations: int,
    trim_m: float,
    trim_cap_m: float,
    trim_cap_per_m2: float,
    ground_min_depth_m: float,
    ground_min_fill: float,
    plane_band_m: float,
    plane_band_per_m2: float,
    plane_min_length_m: float,
    plane_max_gap_m: float,
    plane_iterations: int,
    max_planes: int,
    crossarm_window_m: float,
    crossarm_reach_m: float,
    crossarm_band_m: float,
) -> NDArray:
    """The :data:`DETECTOR_PARAMS` record (read-only, one element) for the kernels."""
    return _record(DETECTOR_PARAMS, dict(locals()))  # the keyword arguments, by field name


@dataclass(frozen=True, slots=True, eq=False)
class PixelSample:
    """The pixels of one camera the voxel pass reads: ``ray_x`` / ``ray_y`` are the optical
    x / z and y / z of the sampled columns / rows (every ``stride``-th pixel), ``record`` the
    :data:`PIXEL_PASS` record."""

    ray_x: NDArray[np.float64]
    ray_y: NDArray[np.float64]
    record: NDArray

    @classmethod
    def build(
        cls,
        ray_x: NDArray[np.float64],
        ray_y: NDArray[np.float64],
        *,
        stride: int,
        depth_scale_m: float,
        min_range_m: float,
        max_range_m: float,
        voxel_m: float,
    ) -> PixelSample:
        """The sample with its record; ``voxel_m`` is the voxel edge of the grid it feeds."""
        rec = _record(
            PIXEL_PASS,
            {
                "stride": stride,
                "depth_scale_m": depth_scale_m,
                "min_range_m": min_range_m,
                "max_range_m": max_range_m,
                "inv_voxel_m": 1.0 / voxel_m,
            },
        )
        return cls(np.ascontiguousarray(ray_x), np.ascontiguousarray(ray_y), rec)

    @property
    def stride(self) -> int:
        """Pixel step of the sample, each way."""
        return int(self.record["stride"][0])


class VoxelScratch:
    """Preallocated hash tables for one detector (not thread-safe), and the voxel grid of the
    frame being built.

    Each slot of the voxel hash table is one int64 tag ``(stamp << STAMP_SHIFT) | key`` and the
    voxel's id; the sums ``(x, y, z, count)`` live in a dense array by id, in insertion order, so
    neighbouring pixels' voxels share cache lines and the centroids are one linear pass. A slot
    whose stamp is not the current frame's is empty. Use: :meth:`begin`, :meth:`add_pixels` per
    camera, :meth:`centroids`, :meth:`radius_filter`.
    """

    def __init__(self, capacity_log2: int = 15) -> None:
        cap = 1 << capacity_log2
        self.max_voxels = cap // 2  # keep the load factor <= 0.5
        self.vtag = np.zeros(cap, dtype=np.int64)
        self.slots = np.zeros(cap, dtype=np.int64)  # voxel id of each hash slot
        self.vacc = np.zeros((self.max_voxels, 4), dtype=np.float64)  # by voxel id
        self.stamp = 0
        self.n_voxels = 0  # voxels of the grid being built
        # Coarse grid of the radius filter: (tag, cell id).
        self.ctab = np.zeros((cap, 2), dtype=np.int64)
        # Super-cells (twice the radius) with point counts: a quick upper bound on neighbours.
        self.stab = np.zeros((cap, 2), dtype=np.int64)

    def begin(self) -> None:
        """Start an empty voxel grid: a fresh stamp, nothing cleared."""
        self.stamp += 1
        self.n_voxels = 0

    def add_pixels(
        self,
        depth: NDArray,
        sample: PixelSample,
        rot: NDArray[np.float64],
        offset: NDArray[np.float64],
        z_skip: float = math.inf,
    ) -> int:
        """Add one camera's sampled pixels to the grid (:func:`accumulate_voxels`); ``rot`` and
        ``offset`` map its optical frame to the levelled body frame. Returns the valid points
        (those lower than ``z_skip`` counted, not added)."""
        self.n_voxels, n_points = accumulate_voxels(
            depth,
            sample.ray_x,
            sample.ray_y,
            sample.record,
            rot,
            offset,
            self.vtag,
            self.vacc,
            self.slots,
            self.n_voxels,
            self.stamp,
            z_skip,
        )
        return int(n_points)

    @property
    def full(self) -> bool:
        """The table filled up: further new voxels of this frame were dropped."""
        return self.n_voxels >= self.max_voxels

    def centroids(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Centroids (n, 3) and point counts (n,) of this grid's voxels, in insertion order."""
        return voxel_centroids(self.vacc, self.n_voxels)

    def radius_filter(
        self, pts: NDArray[np.float64], radius: float, min_neighbours: int
    ) -> NDArray[np.bool_]:
        """:func:`radius_filter` on ``pts`` with this scratch's tables."""
        return radius_filter(pts, radius, min_neighbours, self.ctab, self.stab, self.stamp)


STAMP_SHIFT = 3 * KEY_BITS + 1
PREFETCH_ROWS = 2  # the voxel pass prefetches the strided row this far ahead


@intrinsic
def _prefetch(typingctx, arr, idx):
    """``llvm.prefetch`` of ``arr[idx]`` (1-D; read, keep in all cache levels): a hint, no
    load, so an index past the end is harmless. The voxel pass is branchy (pixels valid or not,
    voxel changed or not); its mispredictions cut the loads in flight, and the depth image of a
    new frame comes from memory, not cache."""
    if not isinstance(arr, types.Array) or arr.ndim != 1 or not isinstance(idx, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(
            context, builder, aryty, ary, [args[1]], wraparound=False, boundscheck=False
        )
        i8p = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32])
        fn = builder.module.declare_intrinsic("llvm.prefetch", [i8p], fnty)
        # rw = 0 (read), locality = 3 (all levels), cache type = 1 (data)
        builder.call(
            fn,
            [
                builder.bitcast(ptr, i8p),
                ir.Constant(i32, 0),
                ir.Constant(i32, 3),
                ir.Constant(i32, 1),
            ],
        )
        return context.get_dummy_value()

    return types.void(arr, idx), codegen


@numba.njit(cache=True, nogil=True, inline="always")
def _hash(key, mask):
    # xor-shift-multiply mixer: every key bit reaches the low (masked) bits, so neighbouring
    # voxels spread over the table instead of forming long probe chains.
    x = np.uint64(key)
    x = (x ^ (x >> np.uint64(31))) * np.uint64(0x7FB5D329728EA185)
    x = x ^ (x >> np.uint64(27))
    return np.int64(x & np.uint64(mask))


@numba.njit(cache=True, nogil=True, inline="always")
def _probe(tags, key, stamp_bits, stamp, mask):
    """Open addressing with linear probing: ``(slot, True)`` where ``key`` sits under this stamp,
    else ``(slot, False)`` for the first slot free under it (a tag of an older stamp is free, so
    scratch tables are reused without clearing)."""
    tag = stamp_bits | key
    s = _hash(key, mask)
    while True:
        v = tags[s]
        if v == tag:
            return s, True
        if (v >> STAMP_SHIFT) != stamp:
            return s, False
        s = (s + 1) & mask


@numba.njit(cache=True, nogil=True, inline="always")
def _voxel_key(ix, iy, iz):
    return (
        ((ix + KEY_OFFSET) << (2 * KEY_BITS)) | ((iy + KEY_OFFSET) << KEY_BITS) | (iz + KEY_OFFSET)
    )


@numba.njit(cache=True, nogil=True)
def accumulate_voxels(
    depth, ray_x, ray_y, pixel_pass, m, t, vtag, vacc, slots, n_slots, stamp, z_skip
):
    """Add the camera's valid strided pixels to the voxel table; returns (n_slots, n_points).

    ``ray_x`` / ``ray_y`` are the optical x/z and y/z of the strided columns / rows,
    ``pixel_pass`` the camera's :data:`PIXEL_PASS` record; ``m``, ``t`` map the optical frame to
    the levelled body frame. Pixels that are 0, NaN, nearer than ``min_range_m`` or farther than
    ``max_range_m`` are skipped. When the table is full further new voxels are dropped (the
    caller sees n_slots == len(vacc)). Points lower than ``z_skip`` (levelled z > z_skip: the
    ground, found beforehand on a coarse pass; inf for none) are counted in n_points but not
    added to the grid: no hash lookup.
    """
    p = pixel_pass[0]
    stride = p.stride
    depth_scale = p.depth_scale_m
    inv_voxel = p.inv_voxel_m
    mask = vtag.shape[0] - 1
    h = ray_y.shape[0]
    w = ray_x.shape[0]
    max_slots = vacc.shape[0]
    limit = p.max_range_m / depth_scale
    lower = p.min_range_m / depth_scale
    lim = 1 << (KEY_BITS - 1)
    stamp_bits = stamp << STAMP_SHIFT
    n_points = 0
    # Scalars, not array reads, in the loop: the stores into vacc could alias m and t otherwise.
    m00, m01, m02 = m[0, 0], m[0, 1], m[0, 2]
    m10, m11, m12 = m[1, 0], m[1, 1], m[1, 2]
    m20, m21, m22 = m[2, 0], m[2, 1], m[2, 2]
    t0, t1, t2 = t[0], t[1], t[2]
    # The run of consecutive points in one voxel is summed in registers and added to the table
    # when the voxel changes: no store-to-load chain through memory per point.
    cur_key = -1
    s = -1
    sx = 0.0
    sy = 0.0
    sz = 0.0
    sc = 0.0
    line = max(1, 64 // depth.itemsize)  # elements per cache line
    for j in range(h):
        row = depth[j * stride]
        yv = ray_y[j]
        if j + PREFETCH_ROWS < h:
            ahead = depth[(j + PREFETCH_ROWS) * stride]
            for q in range(0, ahead.shape[0], line):
                _prefetch(ahead, q)  # type: ignore[call-arg]
        # Partial products along the row: p = z * (x * m[:, 0] + (y * m[:, 1] + m[:, 2])) + t
        b0 = yv * m01 + m02
        b1 = yv * m11 + m12
        b2 = yv * m21 + m22
        for i in range(w):
            d = row[i * stride]
            if not (d >= lower and d <= limit and d > 0):  # also rejects NaN
                continue
            z = d * depth_scale
            xu = ray_x[i]
            px = z * (xu * m00 + b0) + t0
            py = z * (xu * m10 + b1) + t1
            pz = z * (xu * m20 + b2) + t2
            if pz > z_skip:
                n_points += 1
                continue
            # Shifted so that truncation is floor: indices 0 .. 2 * lim - 1 on each axis.
            fx = px * inv_voxel + lim
            fy = py * inv_voxel + lim
            fz = pz * inv_voxel + lim
            if not (0.0 <= fx < 2 * lim and 0.0 <= fy < 2 * lim and 0.0 <= fz < 2 * lim):
                continue
            key = (int(fx) << (2 * KEY_BITS)) | (int(fy) << KEY_BITS) | int(fz)
            if key != cur_key:
                if s >= 0:
                    vacc[s, 0] += sx
                    vacc[s, 1] += sy
                    vacc[s, 2] += sz
                    vacc[s, 3] += sc
                sx = 0.0
                sy = 0.0
                sz = 0.0
                sc = 0.0
                cur_key = key
                h_s, hit = _probe(vtag, key, stamp_bits, stamp, mask)
                if hit:
                    s = slots[h_s]
                elif n_slots >= max_slots:
                    s = -1
                else:
                    vtag[h_s] = stamp_bits | key
                    s = n_slots
                    slots[h_s] = s
                    vacc[s, 0] = 0.0
                    vacc[s, 1] = 0.0
                    vacc[s, 2] = 0.0
                    vacc[s, 3] = 0.0
                    n_slots += 1
            if s < 0:
                continue  # table full: this voxel is dropped
            sx += px
            sy += py
            sz += pz
            sc += 1.0
            n_points += 1
    if s >= 0:
        vacc[s, 0] += sx
        vacc[s, 1] += sy
        vacc[s, 2] += sz
        vacc[s, 3] += sc
    return n_slots, n_points


@numba.njit(cache=True, nogil=True)
def voxel_centroids(vacc, n_slots):
    """Centroids (n, 3) and point counts (n,) of the voxels in insertion order."""
    pts = np.empty((n_slots, 3), dtype=np.float64)
    cnt = np.empty(n_slots, dtype=np.float64)
    for k in range(n_slots):
        c = vacc[k, 3]
        pts[k, 0] = vacc[k, 0] / c
        pts[k, 1] = vacc[k, 1] / c
        pts[k, 2] = vacc[k, 2] / c
        cnt[k] = c
    return pts, cnt


@numba.njit(cache=True, nogil=True, inline="always")
def neighbours_within(spts, lo, hi, x, y, z, r2, me):
    """How many of the points ``spts[lo:hi]`` other than row ``me`` lie within ``sqrt(r2)`` of
    (x, y, z) (at exactly the radius included): the one neighbour count of both radius-filter
    grids, over one cell or a run of contiguous cells."""
    found = 0
    for q in range(lo, hi):
        ex = spts[q, 0] - x
        ey = spts[q, 1] - y
        ez = spts[q, 2] - z
        if ex * ex + ey * ey + ez * ez <= r2 and q != me:
            found += 1
    return found


class _CellSort(NamedTuple):
    """The hashed radius-filter grid: points sorted by cell of edge ``radius``."""

    cell: NDArray[np.int64]  # (n, 3) cell of each point
    cid: NDArray[np.int64]  # cell id of each point (-1 out of the key range)
    start: NDArray[np.int64]  # cell c's points are spts[start[c]:start[c + 1]]
    spts: NDArray[np.float64]  # (m, 3) the points sorted by cell
    pos: NDArray[np.int64]  # row of each point in spts (-1 out of the key range)


@numba.njit(cache=True, nogil=True, inline="always")
def _radius_build(pts, radius, ctab, stab, stamp, mask):
    """Points sorted by cell of edge ``radius`` (a :class:`_CellSort`). ``ctab`` maps a cell
    key to its id; ``stab`` counts the points per super-cell (edge 2 radius)."""
    n = pts.shape[0]
    inv = 1.0 / radius
    lim = 1 << (KEY_BITS - 1)
    stamp_bits = stamp << STAMP_SHIFT
    cell = np.empty((n, 3), dtype=np.int64)
    cid = np.empty(n, dtype=np.int64)
    n_cells = 0
    for k in range(n):
        ix = math.floor(pts[k, 0] * inv)
        iy = math.floor(pts[k, 1] * inv)
        iz = math.floor(pts[k, 2] * inv)
        cell[k, 0] = ix
        cell[k, 1] = iy
        cell[k, 2] = iz
        cid[k] = -1
        if abs(ix) >= lim or abs(iy) >= lim or abs(iz) >= lim:
            continue
        key = _voxel_key(ix, iy, iz)
        s, hit = _probe(ctab[:, 0], key, stamp_bits, stamp, mask)
        if hit:
            cid[k] = ctab[s, 1]
        else:
            ctab[s, 0] = stamp_bits | key
            ctab[s, 1] = n_cells
            cid[k] = n_cells
            n_cells += 1
        key = _voxel_key(ix >> 1, iy >> 1, iz >> 1)  # super-cell: edge 2 radius
        s, hit = _probe(stab[:, 0], key, stamp_bits, stamp, mask)
        if hit:
            stab[s, 1] += 1
        else:
            stab[s, 0] = stamp_bits | key
            stab[s, 1] = 1
    # Counting sort by cell: each cell's points contiguous (no pointer chasing in the queries).
    start = np.zeros(n_cells + 1, dtype=np.int64)
    for k in range(n):
        if cid[k] >= 0:
            start[cid[k] + 1] += 1
    for c in range(n_cells):
        start[c + 1] += start[c]
    fill = start[:n_cells].copy()
    spts = np.empty((max(1, start[n_cells]), 3), dtype=np.float64)
    pos = np.full(n, -1, dtype=np.int64)
    for k in range(n):
        c = cid[k]
        if c >= 0:
            q = fill[c]
            fill[c] += 1
            spts[q, 0] = pts[k, 0]
            spts[q, 1] = pts[k, 1]
            spts[q, 2] = pts[k, 2]
            pos[k] = q
    return _CellSort(cell, cid, start, spts, pos)


@numba.njit(cache=True, nogil=True, inline="always")
def _radius_query(k, pts, grid, radius, min_neighbours, ctab, stab, stamp, mask):
    """True when point ``k`` has at least ``min_neighbours`` others within ``radius`` (``grid``:
    the :class:`_CellSort` of the points)."""
    cell, cid, start, spts, pos = grid
    inv = 1.0 / radius
    r2 = radius * radius
    lim = 1 << (KEY_BITS - 1)
    stamp_bits = stamp << STAMP_SHIFT
    found = 0
    x, y, z = pts[k, 0], pts[k, 1], pts[k, 2]
    cx, cy, cz = cell[k, 0], cell[k, 1], cell[k, 2]
    me = pos[k]
    # The side of its cell the point lies on, per axis: the own cell and the 7 cells on that
    # side hold most of the ball, so they are searched first (the answer does not depend on
    # the order, only how soon the search stops).
    hx = 1 if x * inv - cx >= 0.5 else -1
    hy = 1 if y * inv - cy >= 0.5 else -1
    hz = 1 if z * inv - cz >= 0.5 else -1
    for o in range(35):
        if o < 8:
            ox = (o & 1) * hx
            oy = ((o >> 1) & 1) * hy
            oz = (o >> 2) * hz
        else:
            oo = o - 8  # the other 19 of the 27 cells
            ox = oo % 3 - 1
            oy = oo // 3 % 3 - 1
            oz = oo // 9 - 1
            if (ox == 0 or ox == hx) and (oy == 0 or oy == hy) and (oz == 0 or oz == hz):
                continue
        c = -1
        if o == 0:
            c = cid[k]
        else:
            ix = cx + ox
            iy = cy + oy
            iz = cz + oz
            if abs(ix) >= lim or abs(iy) >= lim or abs(iz) >= lim:
                continue
            s, hit = _probe(ctab[:, 0], _voxel_key(ix, iy, iz), stamp_bits, stamp, mask)
            if hit:
                c = ctab[s, 1]
        if c >= 0:
            found += neighbours_within(spts, start[c], start[c + 1], x, y, z, r2, me)
            if found >= min_neighbours:
                return True
        if o == 0:
            # The neighbourhood [p - r, p + r] lies in super-cells floor((p - r) / 2r) and
            # the next one along each axis: their counts bound the neighbours.
            bound = -1  # the point itself
            sx0 = math.floor((x - radius) * inv * 0.5)
            sy0 = math.floor((y - radius) * inv * 0.5)
            sz0 = math.floor((z - radius) * inv * 0.5)
            for q8 in range(8):
                sx = sx0 + (q8 & 1)
                sy = sy0 + ((q8 >> 1) & 1)
                sz = sz0 + (q8 >> 2)
                if abs(sx) >= lim or abs(sy) >= lim or abs(sz) >= lim:
                    continue
                s, hit = _probe(stab[:, 0], _voxel_key(sx, sy, sz), stamp_bits, stamp, mask)
                if hit:
                    bound += stab[s, 1]
            if bound < min_neighbours:
                return False
    return False


DENSE_MAX_CELLS = 1 << 20  # radius filter: a dense cell grid up to this many cells, else hashed


@numba.njit(cache=True, nogil=True)
def _radius_filter_dense(pts, radius, min_neighbours, keep):
    """The radius filter on a dense grid of cells (edge ``radius``) over the points' bounding
    box, padded by one cell: a neighbour cell is an index offset, no hashing. Returns False
    (``keep`` untouched) when the grid would exceed ``DENSE_MAX_CELLS`` or a point is not
    finite or out of the key range; the caller then uses the hashed grid."""
    n = pts.shape[0]
    if n == 0:
        return True
    inv = 1.0 / radius
    r2 = radius * radius
    lim = 1 << (KEY_BITS - 1)
    cell = np.empty((n, 3), dtype=np.int64)
    lo0 = lo1 = lo2 = lim
    hi0 = hi1 = hi2 = -lim
    for k in range(n):
        fx = pts[k, 0] * inv
        fy = pts[k, 1] * inv
        fz = pts[k, 2] * inv
        if not (abs(fx) < lim and abs(fy) < lim and abs(fz) < lim):  # also NaN
            return False
        ix = math.floor(fx)
        iy = math.floor(fy)
        iz = math.floor(fz)
        cell[k, 0] = ix
        cell[k, 1] = iy
        cell[k, 2] = iz
        lo0 = min(lo0, ix)
        hi0 = max(hi0, ix)
        lo1 = min(lo1, iy)
        hi1 = max(hi1, iy)
        lo2 = min(lo2, iz)
        hi2 = max(hi2, iz)
    ny = hi1 - lo1 + 3
    nz = hi2 - lo2 + 3
    n_cells = (hi0 - lo0 + 3) * ny * nz
    if n_cells > DENSE_MAX_CELLS:
        return False
    sx = ny * nz
    # Super-cells (edge 2 radius, aligned with the cells) with point counts, padded by two.
    lo0s, lo1s, lo2s = (lo0 >> 1) - 2, (lo1 >> 1) - 2, (lo2 >> 1) - 2
    mys = (hi1 >> 1) - lo1s + 3
    mzs = (hi2 >> 1) - lo2s + 3
    scount = np.zeros(((hi0 >> 1) - lo0s + 3) * mys * mzs, dtype=np.int32)
    # Counting sort by cell: each cell's points contiguous in spts. Counts go to start[c + 2];
    # after the prefix sum start[c + 1] is where cell c begins, and after the scatter (which
    # advances it) where it ends, i.e. cell c is start[c] .. start[c + 1].
    start = np.zeros(n_cells + 2, dtype=np.int32)
    lin = np.empty(n, dtype=np.int64)
    for k in range(n):
        ix, iy, iz = cell[k, 0], cell[k, 1], cell[k, 2]
        c = ((ix - lo0 + 1) * ny + (iy - lo1 + 1)) * nz + (iz - lo2 + 1)
        lin[k] = c
        start[c + 2] += 1
        scount[(((ix >> 1) - lo0s) * mys + ((iy >> 1) - lo1s)) * mzs + ((iz >> 1) - lo2s)] += 1
    for c in range(n_cells):
        start[c + 2] += start[c + 1]
    spts = np.empty((n, 3), dtype=np.float64)
    pos = np.empty(n, dtype=np.int64)
    for k in range(n):
        c = lin[k]
        q = start[c + 1]
        start[c + 1] = q + 1
        spts[q, 0] = pts[k, 0]
        spts[q, 1] = pts[k, 1]
        spts[q, 2] = pts[k, 2]
        pos[k] = q
    for k in range(n):
        x, y, z = pts[k, 0], pts[k, 1], pts[k, 2]
        me = pos[k]
        c0 = lin[k]
        # The point's own cell first: on a surface it nearly always holds enough neighbours.
        found = neighbours_within(spts, start[c0], start[c0 + 1], x, y, z, r2, me)
        if found >= min_neighbours:
            keep[k] = True
            continue
        # The neighbourhood [p - r, p + r] lies in super-cells floor((p - r) / 2r) and the next
        # one along each axis: their counts bound the neighbours (settles isolated points).
        s0 = math.floor((x - radius) * inv * 0.5) - lo0s
        s1 = math.floor((y - radius) * inv * 0.5) - lo1s
        s2 = math.floor((z - radius) * inv * 0.5) - lo2s
        b = (s0 * mys + s1) * mzs + s2
        bound = (
            scount[b]
            + scount[b + 1]
            + scount[b + mzs]
            + scount[b + mzs + 1]
            + scount[b + mys * mzs]
            + scount[b + mys * mzs + 1]
            + scount[b + mys * mzs + mzs]
            + scount[b + mys * mzs + mzs + 1]
            - 1  # the point itself
        )
        if bound < min_neighbours:
            continue
        # Then all 27 cells as 9 runs of 3 cells along z, which are contiguous in spts
        # (the own cell is counted again, so the count restarts).
        found = 0
        for o in range(9):
            oo = (o + 4) % 9  # (0, 0) first
            c = c0 + (oo % 3 - 1) * sx + (oo // 3 - 1) * nz
            found += neighbours_within(spts, start[c - 1], start[c + 2], x, y, z, r2, me)
            if found >= min_neighbours:
                keep[k] = True
                break
    return True


@numba.njit(cache=True, nogil=True)
def radius_filter(pts, radius, min_neighbours, ctab, stab, stamp):
    """Keep-mask: True where at least ``min_neighbours`` other points lie within ``radius``.

    The points are sorted by cell (edge ``radius``) so a cell's points are contiguous; the
    search visits the point's own cell first, then its neighbours, and stops as soon as enough
    neighbours are found. Cells are a dense grid over the points' bounding box
    (:func:`_radius_filter_dense`) when it has at most ``DENSE_MAX_CELLS`` cells; otherwise
    they are hashed (``ctab``) and, when the own cell falls short, the counts of the 2 x 2 x 2
    super-cells (edge 2 radius, ``stab``) that contain the whole neighbourhood bound the
    answer, which settles isolated points (speckle) without visiting all 27 cells. ``stamp``
    marks this frame's slots in ``ctab`` / ``stab`` (one radius filter per stamp)."""
    n = pts.shape[0]
    keep = np.zeros(n, dtype=np.bool_)
    if min_neighbours <= 0:
        keep[:] = True
        return keep
    if _radius_filter_dense(pts, radius, min_neighbours, keep):
        return keep
    mask = ctab.shape[0] - 1  # ctab and stab have the same power-of-two size
    grid = _radius_build(pts, radius, ctab, stab, stamp, mask)
    for k in range(n):
        keep[k] = _radius_query(k, pts, grid, radius, min_neighbours, ctab, stab, stamp, mask)
    return keep


@numba.njit(cache=True, nogil=True)
def xy_counts(pts, keep, params):
    """The paper's x-y histogram: kept points per ``bin_m`` bin over [-half, half)^2
    (``params``: the :data:`DETECTOR_PARAMS` record)."""
    p = params[0]
    bin_m = p.bin_m
    half_extent_m = p.half_extent_m
    nb = math.ceil(2.0 * half_extent_m / bin_m)
    counts = np.zeros((nb, nb), dtype=np.int64)
    inv = 1.0 / bin_m
    for k in range(pts.shape[0]):
        if keep[k]:
            bx = math.floor((pts[k, 0] + half_extent_m) * inv)
            by = math.floor((pts[k, 1] + half_extent_m) * inv)
            if 0 <= bx < nb and 0 <= by < nb:
                counts[bx, by] += 1
    return counts


N_WORDS = (N_SLICES + 63) // 64  # uint64 words of a bin's height-slice occupancy bitmask


@numba.njit(cache=True, nogil=True, inline="always")
def _popcount(x):
    """Number of set bits of a uint64 (SWAR)."""
    x = x - ((x >> np.uint64(1)) & np.uint64(0x5555555555555555))
    x = (x & np.uint64(0x3333333333333333)) + ((x >> np.uint64(2)) & np.uint64(0x3333333333333333))
    x = (x + (x >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    return np.int64((x * np.uint64(0x0101010101010101)) >> np.uint64(56))


@numba.njit(cache=True, nogil=True)
def column_histogram(pts, keep, params):
    """The x-y histogram over [-half, half)^2 with ``bin_m`` bins: counts (nb, nb) and per-bin
    height-slice occupancy for ``N_SLICES`` slices of ``slice_m`` from ``z0_m`` (z down), as a
    bitmask (nb, nb, N_WORDS) of uint64 (slice s is bit s % 64 of word s // 64). ``params``: the
    :data:`DETECTOR_PARAMS` record."""
    p = params[0]
    bin_m = p.bin_m
    half_extent_m = p.half_extent_m
    slice_m = p.slice_m
    z0_m = p.z0_m
    nb = math.ceil(2.0 * half_extent_m / bin_m)
    counts = np.zeros((nb, nb), dtype=np.int64)
    occ = np.zeros((nb, nb, N_WORDS), dtype=np.uint64)
    inv = 1.0 / bin_m
    for k in range(pts.shape[0]):
        if not keep[k]:
            continue
        bx = math.floor((pts[k, 0] + half_extent_m) * inv)
        by = math.floor((pts[k, 1] + half_extent_m) * inv)
        if bx < 0 or by < 0 or bx >= nb or by >= nb:
            continue
        counts[bx, by] += 1
        sz = math.floor((pts[k, 2] - z0_m) / slice_m)
        if 0 <= sz < N_SLICES:
            occ[bx, by, sz >> 6] |= np.uint64(1) << np.uint64(sz & 63)
    return counts, occ


@numba.njit(cache=True, nogil=True)
def block_extent(occ, counts):
    """Per bin: number of height slices occupied anywhere in its 3x3 block of bins."""
    nb = counts.shape[0]
    out = np.zeros((nb, nb), dtype=np.int64)
    # The block's union is separable: OR over the 3 bins along y, then along x.
    rows = np.zeros((nb, nb, N_WORDS), dtype=np.uint64)
    for bx in range(nb):
        for by in range(nb):
            for w in range(N_WORDS):
                acc = occ[bx, by, w]
                if by > 0:
                    acc |= occ[bx, by - 1, w]
                if by + 1 < nb:
                    acc |= occ[bx, by + 1, w]
                rows[bx, by, w] = acc
    for bx in range(nb):
        for by in range(nb):
            n = 0
            for w in range(N_WORDS):
                acc = rows[bx, by, w]
                if bx > 0:
                    acc |= rows[bx - 1, by, w]
                if bx + 1 < nb:
                    acc |= rows[bx + 1, by, w]
                if acc:
                    n += _popcount(acc)
            out[bx, by] = n
    return out


@numba.njit(cache=True, nogil=True)
def column_points(pts, keep, cx, cy, params):
    """Indices of the kept points within ``gather_radius_m`` of (cx, cy) that sit in a
    ``column_cell_m`` x-y cell occupied at ``column_min_slices`` or more ``slice_m`` height
    slices (vertical structure, not ground, crossarm or wires), and per index the connected
    piece of column cells it belongs to, ranked by point count (0: the largest). ``params``:
    the :data:`DETECTOR_PARAMS` record."""
    p = params[0]
    gather_m = p.gather_radius_m
    cell_m = p.column_cell_m
    slice_m = p.slice_m
    min_slices = p.column_min_slices
    n = pts.shape[0]
    nc = math.ceil(2.0 * gather_m / cell_m) + 1
    occ = np.zeros((nc, nc, N_WORDS), dtype=np.uint64)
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
        i = math.floor((dx + gather_m) / cell_m)
        j = math.floor((dy + gather_m) / cell_m)
        s = math.floor((pts[k, 2] - zmin) / slice_m)
        if i < 0 or j < 0 or i >= nc or j >= nc:
            continue
        if 0 <= s < N_SLICES:
            occ[i, j, s >> 6] |= np.uint64(1) << np.uint64(s & 63)
        cand[nk] = k
        ccell[nk, 0] = i
        ccell[nk, 1] = j
        nk += 1
    ncount = np.zeros((nc, nc), dtype=np.int64)
    for i in range(nc):
        for j in range(nc):
            for w in range(N_WORDS):
                ncount[i, j] += _popcount(occ[i, j, w])
    # Connected pieces of the column cells (8-neighbours): the pole apart from a wall, a fence
    # or a trunk beside it, which the same neighbourhood gathers.
    label = np.full((nc, nc), -1, dtype=np.int64)
    stack = np.empty(nc * nc, dtype=np.int64)
    n_lab = 0
    for i0 in range(nc):
        for j0 in range(nc):
            if label[i0, j0] >= 0 or ncount[i0, j0] < min_slices:
                continue
            label[i0, j0] = n_lab
            top = 0
            stack[0] = i0 * nc + j0
            top = 1
            while top > 0:
                top -= 1
                i, j = divmod(stack[top], nc)
                for di in range(-1, 2):
                    for dj in range(-1, 2):
                        a, b = i + di, j + dj
                        if (
                            0 <= a < nc
                            and 0 <= b < nc
                            and label[a, b] < 0
                            and ncount[a, b] >= min_slices
                        ):
                            label[a, b] = n_lab
                            stack[top] = a * nc + b
                            top += 1
            n_lab += 1
    size = np.zeros(max(1, n_lab), dtype=np.int64)
    for q in range(nk):
        lab = label[ccell[q, 0], ccell[q, 1]]
        if lab >= 0:
            size[lab] += 1
    # Rank the pieces by point count (largest first; ties by label, so deterministic).
    order = np.argsort(-size, kind="mergesort")
    rank = np.empty(max(1, n_lab), dtype=np.int64)
    for r in range(n_lab):
        rank[order[r]] = r
    out = np.empty(nk, dtype=np.int64)
    comp = np.empty(nk, dtype=np.int64)
    m = 0
    for q in range(nk):
        lab = label[ccell[q, 0], ccell[q, 1]]
        if lab >= 0:
            out[m] = cand[q]
            comp[m] = rank[lab]
            m += 1
    return out[:m], comp[:m]


@numba.njit(cache=True, nogil=True)
def column_stats(pts, idx):
    """Mean x, mean y, lowest and highest z of ``pts[idx]`` (idx not empty)."""
    sx = 0.0
    sy = 0.0
    zlo = np.inf
    zhi = -np.inf
    for q in range(idx.shape[0]):
        k = idx[q]
        sx += pts[k, 0]
        sy += pts[k, 1]
        zlo = min(zlo, pts[k, 2])
        zhi = max(zhi, pts[k, 2])
    n = max(1, idx.shape[0])
    return sx / n, sy / n, zlo, zhi


@numba.njit(cache=True, nogil=True)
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


class CylinderFit(NamedTuple):
    """What :func:`fit_tilted_cylinder` found (levelled body frame, z down)."""

    cx_m: float  # centreline at z = 0 (the vehicle's height)
    cy_m: float
    lean_x: float  # the centreline's x shift per metre of z
    lean_y: float
    radius_m: float
    rms_m: float  # weighted RMS residual of the inliers (inf when the fit failed)
    n_inliers: int
    extent_m: float  # the inliers' height extent
    mean_dist_m: float  # the inliers' mean horizontal distance from the origin
    ok: bool


def fit_tilted_cylinder(
    pts: NDArray[np.float64],
    wts: NDArray[np.float64],
    idx: NDArray[np.int64],
    cx0: float,
    cy0: float,
    fit_tilt: bool,
    ox: float,
    oy: float,
    params: NDArray,
) -> CylinderFit:
    """Gauss-Newton fit of ``(x - cx - ax z)^2 + (y - cy - ay z)^2 = r^2`` to ``pts[idx]``
    (:func:`_fit_tilted_cylinder`, named).

    The compiled fit returns a plain tuple, named here: numba boxes a NamedTuple on return at
    about three times the cost of ``CylinderFit._make`` (1 us per call).
    """
    return CylinderFit._make(
        _fit_tilted_cylinder(pts, wts, idx, cx0, cy0, fit_tilt, ox, oy, params)
    )


@numba.njit(cache=True, nogil=True)
def _fit_tilted_cylinder(pts, wts, idx, cx0, cy0, fit_tilt, ox, oy, params):
    """Gauss-Newton fit of ``(x - cx - ax z)^2 + (y - cy - ay z)^2 = r^2`` to ``pts[idx]``.

    Returns the fields of a :class:`CylinderFit`, in order: the centreline at z = 0 (the
    vehicle's height), its lean per metre of z, the radius, the inlier RMS residual, the
    inliers' height extent and mean horizontal distance from the origin. It starts at
    (cx0, cy0) with the radius ``pole_radius_m`` and runs at most ``fit_iterations``
    iterations (``params``: the :data:`DETECTOR_PARAMS` record). Points farther than
    ``max(trim_m, min(3 rms, trim_cap_m + trim_cap_per_m2 range^2))`` from the surface are
    dropped after the first iterations.
    ``fit_tilt`` False holds ax = ay = 0 (too little height to see a lean). ``wts`` weighs each
    point (the voxel's point count: sparse voxels in the tails of the depth noise would
    otherwise count as much as the dense ones on the surface). ``(ox, oy)`` is where the camera
    rays start in the x-y plane (the cameras' mean position).
    """
    p = params[0]
    r0 = p.pole_radius_m
    iters = p.fit_iterations
    trim_m = p.trim_m
    n = idx.shape[0]
    cx, cy, ax, ay, r = cx0, cy0, 0.0, 0.0, r0
    w = np.ones(n, dtype=np.bool_)
    npar = 5 if fit_tilt else 3
    jtj = np.zeros((npar, npar))
    jtr = np.zeros(npar)
    jac = np.zeros(5)
    rms = np.inf
    nin = 0
    for it in range(iters):
        jtj[:, :] = 0.0
        jtr[:] = 0.0
        ss = 0.0
        sw = 0.0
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
            wq = wts[k]
            # Depth noise runs along the camera ray, so where the ray meets the circle squarely
            # the residual is measured along it (the radial residual of a noisy arc biases the
            # radius and the range low); near the silhouette the ray grazes, so radial there.
            px = pts[k, 0] - ax * z - ox
            py = pts[k, 1] - ay * z - oy
            s_obs = math.sqrt(px * px + py * py)
            ray_ok = False
            # Radial residuals first (robust from a rough start), then along the rays.
            if s_obs > 1e-6 and it >= 4:
                vx, vy = px / s_obs, py / s_obs
                qx, qy = cx - ox, cy - oy
                b = vx * qx + vy * qy
                s2 = r * r - (qx * qx + qy * qy) + b * b
                if s2 > (0.5 * r) ** 2 and b > 0.0:
                    sq = math.sqrt(s2)
                    res = s_obs - (b - sq)
                    # d s_pred / d q = v + (q - b v) / sq ; d s_pred / d r = -r / sq
                    gx = vx + (qx - b * vx) / sq
                    gy = vy + (qy - b * vy) / sq
                    jac[0] = -gx
                    jac[1] = -gy
                    jac[2] = r / sq
                    # the lean moves the point (p - a z), i.e. the circle by +a z
                    jac[3] = -gx * z
                    jac[4] = -gy * z
                    ray_ok = True
            if not ray_ok:
                res = dist - r
                ux = ex / dist
                uy = ey / dist
                # d res / d (cx, cy, r, ax, ay)
                jac[0] = -ux
                jac[1] = -uy
                jac[2] = -1.0
                jac[3] = -ux * z
                jac[4] = -uy * z
            for a in range(npar):
                ja = jac[a] * wq
                jtr[a] += ja * res
                for b in range(a + 1):
                    jtj[a, b] += ja * jac[b]
            ss += wq * res * res
            sw += wq
            nin += 1
        if nin < npar + 3:
            return cx, cy, ax, ay, r, np.inf, nin, 0.0, 0.0, False
        rms = math.sqrt(ss / sw)
        for a in range(npar):
            for b in range(a):
                jtj[b, a] = jtj[a, b]
            jtj[a, a] += 1e-9 + 1e-6 * jtj[a, a]
        delta = _solve_spd(jtj, -jtr)
        # Trust region: at most 0.1 m per step, radius kept in [0.02, 2] m, lean under 0.5.
        step = math.sqrt(delta[0] ** 2 + delta[1] ** 2 + delta[2] ** 2)
        scale = 1.0 if step <= 0.1 else 0.1 / step
        cx += scale * delta[0]
        cy += scale * delta[1]
        r = min(2.0, max(0.02, r + scale * delta[2]))
        if fit_tilt:
            ax = min(0.5, max(-0.5, ax + scale * delta[3]))
            ay = min(0.5, max(-0.5, ay + scale * delta[4]))
        if not math.isfinite(cx + cy + ax + ay + r):
            return cx, cy, ax, ay, r, np.inf, nin, 0.0, 0.0, False
        small = step < 1e-4 and it >= 5  # 0.1 mm: well below the noise
        if it >= 2:
            # 3 RMS, but never more than the noise allows at this range: a wall or a fence
            # beside the pole would otherwise widen the RMS enough to keep itself in.
            cap = p.trim_cap_m + p.trim_cap_per_m2 * (cx * cx + cy * cy)
            thr = max(trim_m, min(3.0 * rms, cap))
            changed = False
            for q in range(n):
                k = idx[q]
                z = pts[k, 2]
                ex = pts[k, 0] - cx - ax * z
                ey = pts[k, 1] - cy - ay * z
                inl = abs(math.sqrt(ex * ex + ey * ey) - r) <= thr
                if inl != w[q]:
                    changed = True
                w[q] = inl
            if small and (not changed or it >= 7):
                break
    # Final statistics on the final inliers.
    ss = 0.0
    sw = 0.0
    nin = 0
    zlo = np.inf
    zhi = -np.inf
    dsum = 0.0
    for q in range(n):
        if w[q]:
            k = idx[q]
            z = pts[k, 2]
            ex = pts[k, 0] - cx - ax * z
            ey = pts[k, 1] - cy - ay * z
            res = math.sqrt(ex * ex + ey * ey) - r
            ss += wts[k] * res * res
            sw += wts[k]
            nin += 1
            zlo = min(zlo, z)
            zhi = max(zhi, z)
            dsum += math.sqrt(pts[k, 0] ** 2 + pts[k, 1] ** 2)
    if nin == 0:
        return cx, cy, ax, ay, r, np.inf, 0, 0.0, 0.0, False
    return cx, cy, ax, ay, r, math.sqrt(ss / sw), nin, zhi - zlo, dsum / nin, True


@numba.njit(cache=True, nogil=True)
def radius_curvature(pts, idx, cx, cy, ax, ay, reach):
    """Least-squares ``dist = c0 + c1 dz + c2 dz^2`` of the points' distance to the leaning axis
    against height (dz from their mean), over points within ``reach`` of the axis; returns c2
    (1/m). A cylinder has c2 ~ 0; a sphere of radius R about -1 / (2 R)."""
    n = idx.shape[0]
    r2 = reach * reach
    zs = 0.0
    m = 0
    for q in range(n):
        k = idx[q]
        z = pts[k, 2]
        ex = pts[k, 0] - cx - ax * z
        ey = pts[k, 1] - cy - ay * z
        if ex * ex + ey * ey <= r2:
            zs += z
            m += 1
    if m < 6:
        return 0.0
    zm = zs / m
    a = np.zeros((3, 3))
    b = np.zeros(3)
    for q in range(n):
        k = idx[q]
        z = pts[k, 2]
        ex = pts[k, 0] - cx - ax * z
        ey = pts[k, 1] - cy - ay * z
        d2 = ex * ex + ey * ey
        if d2 <= r2:
            dz = z - zm
            f0, f1, f2 = 1.0, dz, dz * dz
            d = math.sqrt(d2)
            a[0, 0] += f0 * f0
            a[0, 1] += f0 * f1
            a[0, 2] += f0 * f2
            a[1, 1] += f1 * f1
            a[1, 2] += f1 * f2
            a[2, 2] += f2 * f2
            b[0] += f0 * d
            b[1] += f1 * d
            b[2] += f2 * d
    a[1, 0] = a[0, 1]
    a[2, 0] = a[0, 2]
    a[2, 1] = a[1, 2]
    for i in range(3):
        a[i, i] += 1e-9
    c = _solve_spd(a, b)
    return c[2]


@numba.njit(cache=True, nogil=True)
def support_gap(pts, idx, cx, cy, ax, ay, r, tol, step):
    """The longest stretch of height (m, to ``step``) without a point among ``pts[idx]``
    within ``tol`` of the leaning cylinder's surface, between its lowest and highest such
    point (height bins of ``step``: no sort)."""
    n = idx.shape[0]
    zlo = np.inf
    zhi = -np.inf
    for q in range(n):
        z = pts[idx[q], 2]
        zlo = min(zlo, z)
        zhi = max(zhi, z)
    if n < 2:
        return 0.0
    nb = min(4096, int((zhi - zlo) / step) + 1)
    occ = np.zeros(nb, dtype=np.bool_)
    for q in range(n):
        k = idx[q]
        z = pts[k, 2]
        ex = pts[k, 0] - cx - ax * z
        ey = pts[k, 1] - cy - ay * z
        if abs(math.sqrt(ex * ex + ey * ey) - r) <= tol:
            occ[min(nb - 1, int((z - zlo) / step))] = True
    gap = 0
    run = 0
    seen = False
    for b in range(nb):
        if occ[b]:
            if seen:
                gap = max(gap, run)
            seen = True
            run = 0
        else:
            run += 1
    return gap * step


@numba.njit(cache=True, nogil=True)
def ground_level(pts, keep, min_count, min_span_bins, params):
    """Height (z, down) of a ground-like slab in the levelled cloud, or nan.

    The most populated ``slice_m`` slice with z > ``ground_min_depth_m`` holding ``min_count``
    points or more, whose points (with the neighbouring slices) fill at least
    ``ground_min_fill`` of their x-y bounding box in ``bin_m`` cells and span ``min_span_bins``
    cells both ways: a surface, not the lines of wires and a crossarm seen from above.
    ``params``: the :data:`DETECTOR_PARAMS` record."""
    p = params[0]
    slice_m = p.slice_m
    z_min = p.ground_min_depth_m
    bin_m = p.bin_m
    min_fill = p.ground_min_fill
    n = pts.shape[0]
    zmax = z_min
    for k in range(n):
        if keep[k] and pts[k, 2] > zmax:
            zmax = pts[k, 2]
    ns = int((zmax - z_min) / slice_m) + 1
    if ns < 1:
        return np.nan
    hist = np.zeros(ns, dtype=np.int64)
    for k in range(n):
        if keep[k] and pts[k, 2] > z_min:
            hist[min(ns - 1, int((pts[k, 2] - z_min) / slice_m))] += 1
    i = int(np.argmax(hist))
    if hist[i] < min_count:
        return np.nan
    lo = z_min + (i - 1) * slice_m
    hi = z_min + (i + 2) * slice_m
    x0 = y0 = np.inf
    x1 = y1 = -np.inf
    m = 0
    zs = 0.0
    for k in range(n):
        if keep[k] and lo <= pts[k, 2] <= hi:
            x0 = min(x0, pts[k, 0])
            x1 = max(x1, pts[k, 0])
            y0 = min(y0, pts[k, 1])
            y1 = max(y1, pts[k, 1])
            zs += pts[k, 2]
            m += 1
    nx = int((x1 - x0) / bin_m) + 1
    ny = int((y1 - y0) / bin_m) + 1
    if nx < min_span_bins or ny < min_span_bins or nx * ny > 4_000_000:
        return np.nan
    occ = np.zeros((nx, ny), dtype=np.bool_)
    filled = 0
    for k in range(n):
        if keep[k] and lo <= pts[k, 2] <= hi:
            a = int((pts[k, 0] - x0) / bin_m)
            b = int((pts[k, 1] - y0) / bin_m)
            if not occ[a, b]:
                occ[a, b] = True
                filled += 1
    if filled < min_fill * nx * ny:
        return np.nan
    return zs / m


@numba.njit(cache=True, nogil=True)
def column_top(pts, keep, cx, cy, ax, ay, reach):
    """Smallest z (highest point) among kept points within ``reach`` of the leaning axis;
    +inf when none."""
    best = np.inf
    r2 = reach * reach
    for k in range(pts.shape[0]):
        if keep[k]:
            z = pts[k, 2]
            ex = pts[k, 0] - cx - ax * z
            ey = pts[k, 1] - cy - ay * z
            if ex * ex + ey * ey <= r2 and z < best:
                best = z
    return best


@numba.njit(cache=True, nogil=True)
def max_elevation_near(dirs, m, bearing, tol):
    """Highest elevation (rad) of the directions ``m @ dirs[i]`` whose azimuth is within ``tol``
    of ``bearing``; -inf when none (FRD: elevation positive up)."""
    best = -np.inf
    for i in range(dirs.shape[0]):
        x = m[0, 0] * dirs[i, 0] + m[0, 1] * dirs[i, 1] + m[0, 2] * dirs[i, 2]
        y = m[1, 0] * dirs[i, 0] + m[1, 1] * dirs[i, 1] + m[1, 2] * dirs[i, 2]
        z = m[2, 0] * dirs[i, 0] + m[2, 1] * dirs[i, 1] + m[2, 2] * dirs[i, 2]
        d = math.atan2(y, x) - bearing
        d = (d + math.pi) % (2.0 * math.pi) - math.pi
        if abs(d) <= tol:
            best = max(best, math.atan2(-z, math.sqrt(x * x + y * y)))
    return best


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
