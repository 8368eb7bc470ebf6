"""Compiled kernels for what the cloud holds beside the pole: walls, the crossarm, obstacle sectors.

Numba ``@njit(cache=True, nogil=True)`` as :mod:`companiond.core.perception.kernels`, on the same
levelled voxel centroids (metres, x forward, y right, z down) and the same
:data:`~companiond.core.perception.kernels.DETECTOR_PARAMS` record. The detector
(:mod:`companiond.core.perception.detector`) calls, per frame pair:

1. :func:`vertical_planes`: walls and fences, found as straight lines of tall x-y cells (cells
   occupied over ``column_min_slices`` height slices) by a deterministic RANSAC and refined by
   least squares; the voxels within the noise band of a wall are marked planar and left out of
   the pole's scoring and fits (a wall beside a pole would otherwise pull the cylinder fit off
   it or turn the candidate into a huge radius).
2. :func:`crossarm_fit`: the horizontal bar at a pole's top: the points near the axis in one
   height band, their principal direction (the bar's axis), its height and half-length, and the
   thin lines across it (the wires).
3. :func:`obstacle_sectors`: the nearest horizontal distance per 5 degree sector over every
   voxel above the ground.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from companiond.core.perception.kernels import N_SLICES, N_WORDS, _hash, _popcount

_LCG_A = 6364136223846793005  # Knuth's MMIX multiplier: the deterministic RANSAC draws
_LCG_C = 1442695040888963407
_KEY_OFF = 1 << 20  # x-y cell index offset (cells of a few cm: +-1e6 cells)
_SLAB_M = 0.5  # a wall's straight run is sought within one height slab this tall
# A wall is thin (_thin): beyond its noise band (and this margin) a strip this wide on one side
# of it holds fewer tall cells than this share of the wall's own (the cells' mean positions lie
# well inside the band on a wall; a line through a blob's or a crown's cells has them spill out).
_SIDE_CLEAR_M = 0.0
_SIDE_STRIP_M = 0.1
_SIDE_MAX_SHARE = 0.3


@numba.njit(cache=True, nogil=True, inline="always")
def _lcg(state):
    return (state * np.uint64(_LCG_A) + np.uint64(_LCG_C)) & np.uint64(0xFFFFFFFFFFFFFFFF)


@numba.njit(cache=True, nogil=True, inline="always")
def _draw_pair(state, n, alive):
    """The next deterministic RANSAC pair of indices below ``n``: (state, i, j, usable), usable
    when the two differ and both are still ``alive``."""
    state = _lcg(state)
    i = int(state >> np.uint64(33)) % n
    state = _lcg(state)
    j = int(state >> np.uint64(33)) % n
    return state, i, j, i != j and alive[i] and alive[j]


@numba.njit(cache=True, nogil=True)
def tall_cells(pts, mask, params):
    """The x-y cells (``column_cell_m``) occupied over at least ``column_min_slices`` height
    slices by the ``mask`` points: (x, y) of their points' mean and their point count (nt, 3),
    their height-slice occupancy (nt, N_WORDS; slices of ``slice_m`` from ``z0_m``), and per
    point its cell's row in that table (-1: not in a tall cell or not masked)."""
    p = params[0]
    cell_m = p.column_cell_m
    slice_m = p.slice_m
    z0 = p.z0_m
    min_slices = p.column_min_slices
    n = pts.shape[0]
    m = 0
    for k in range(n):
        if mask[k]:
            m += 1
    cap = 16
    while cap < 2 * m:
        cap <<= 1
    hmask = cap - 1
    tags = np.full(cap, -1, dtype=np.int64)
    ids = np.empty(cap, dtype=np.int64)
    occ = np.zeros((max(1, m), N_WORDS), dtype=np.uint64)
    sx = np.zeros(max(1, m))
    sy = np.zeros(max(1, m))
    cnt = np.zeros(max(1, m))
    cell_of = np.full(n, -1, dtype=np.int64)
    inv = 1.0 / cell_m
    n_cells = 0
    for k in range(n):
        if not mask[k]:
            continue
        ix = math.floor(pts[k, 0] * inv)
        iy = math.floor(pts[k, 1] * inv)
        if abs(ix) >= _KEY_OFF or abs(iy) >= _KEY_OFF:
            continue
        key = ((ix + _KEY_OFF) << 21) | (iy + _KEY_OFF)
        s = _hash(key, hmask)
        while tags[s] != -1 and tags[s] != key:
            s = (s + 1) & hmask
        if tags[s] == -1:
            tags[s] = key
            ids[s] = n_cells
            n_cells += 1
        c = ids[s]
        cell_of[k] = c
        sz = math.floor((pts[k, 2] - z0) / slice_m)
        if 0 <= sz < N_SLICES:
            occ[c, sz >> 6] |= np.uint64(1) << np.uint64(sz & 63)
        sx[c] += pts[k, 0]
        sy[c] += pts[k, 1]
        cnt[c] += 1.0
    row = np.full(max(1, n_cells), -1, dtype=np.int64)
    nt = 0
    for c in range(n_cells):
        s_occ = 0
        for w in range(N_WORDS):
            s_occ += _popcount(occ[c, w])
        if s_occ >= min_slices:
            row[c] = nt
            nt += 1
    cells = np.empty((nt, 3))
    cell_occ = np.empty((nt, N_WORDS), dtype=np.uint64)
    for c in range(n_cells):
        r = row[c]
        if r >= 0:
            cells[r, 0] = sx[c] / cnt[c]
            cells[r, 1] = sy[c] / cnt[c]
            cells[r, 2] = cnt[c]
            for w in range(N_WORDS):
                cell_occ[r, w] = occ[c, w]
    for k in range(n):
        c = cell_of[k]
        cell_of[k] = row[c] if c >= 0 else -1
    return cells, cell_occ, cell_of


@numba.njit(cache=True, nogil=True, inline="always")
def _band(x, y, band0, band_k):
    """Half-width of a wall's noise band at horizontal distance hypot(x, y) from the vehicle."""
    return band0 + band_k * (x * x + y * y)


@numba.njit(cache=True, nogil=True, inline="always")
def _has_slice(occ, q, sl):
    return (occ[q, sl >> 6] >> np.uint64(sl & 63)) & np.uint64(1)


@numba.njit(cache=True, nogil=True)
def _line_run(cells, occ, alive, nx, ny, c, band0, band_k, max_gap, slab, min_len, cell_m):
    """The alive cells within the noise band of the line ``nx x + ny y = c``: (lowest s,
    highest s) along it when a contiguous run of them (gaps up to ``max_gap``), each occupied
    in two adjacent height slabs of ``slab`` slices, is at least ``min_len`` long and half
    filled, else (nan, nan); and the inlier mask.

    Two slabs, not the whole height: a leaning pole's surface swept over its height makes a
    straight edge in the x-y projection too, but within two slabs only its chord; and both
    slabs: a wall stands at the same place at every height, while the outline of a sphere (a
    blob, a crown) moves inward away from its equator."""
    nt = cells.shape[0]
    inl = np.zeros(nt, dtype=np.bool_)
    ss = np.empty(nt)
    ids = np.empty(nt, dtype=np.int64)
    m = 0
    for q in range(nt):
        if alive[q]:
            x, y = cells[q, 0], cells[q, 1]
            if abs(nx * x + ny * y - c) <= _band(x, y, band0, band_k):
                inl[q] = True
                ss[m] = -ny * x + nx * y
                ids[m] = q
                m += 1
    if m < 2:
        return math.nan, math.nan, inl
    order = np.argsort(ss[:m])
    best = 0.0
    for j in range(0, N_SLICES - slab, slab):
        start = -1.0e9
        last = -1.0e9
        cnt = 0
        for r in range(m):
            q = ids[order[r]]
            # present in this slab and in the next one up: a wall stands at the same place
            # at every height, a sphere's (a blob's, a crown's) outline moves inward
            lower = False
            for sl in range(j, j + slab):
                if _has_slice(occ, q, sl):
                    lower = True
                    break
            if not lower:
                continue
            upper = False
            for sl in range(j + slab, min(N_SLICES, j + 2 * slab)):
                if _has_slice(occ, q, sl):
                    upper = True
                    break
            if not upper:
                continue
            s_q = ss[order[r]]
            if s_q - last > max_gap:
                start = s_q
                cnt = 0
            last = s_q
            cnt += 1
            length = s_q - start + cell_m
            if length > best and cnt >= 0.5 * length / cell_m:
                best = length
        if best >= min_len:
            return ss[order[0]], ss[order[m - 1]], inl
    return math.nan, math.nan, inl


@numba.njit(cache=True, nogil=True)
def _thin(cells, nx, ny, c, s_lo, s_hi, band0, band_k, inl):
    """A wall is thin: on at least one side of the line (behind a solid wall, in front of a
    wall with nothing before it) the strip from ``_SIDE_CLEAR_M`` to ``_SIDE_CLEAR_M +
    _SIDE_STRIP_M`` beyond the noise band holds fewer tall cells than ``_SIDE_MAX_SHARE`` of
    the line's own, over the line's run ``[s_lo, s_hi]``. A straight line drawn through the
    cells a sphere (a blob, a crown) or two merged spheres fill has them on both sides."""
    n_in = 0
    near = 0
    far = 0
    for q in range(cells.shape[0]):
        x, y = cells[q, 0], cells[q, 1]
        s = -ny * x + nx * y
        if s < s_lo or s > s_hi:
            continue
        if inl[q]:
            n_in += 1
            continue
        b = _band(x, y, band0, band_k)
        d = nx * x + ny * y - c
        if b + _SIDE_CLEAR_M < abs(d) <= b + _SIDE_CLEAR_M + _SIDE_STRIP_M:
            if d < 0.0:
                near += 1
            else:
                far += 1
    return min(near, far) <= _SIDE_MAX_SHARE * n_in


@numba.njit(cache=True, nogil=True)
def vertical_planes(pts, mask, params):
    """Walls and fences in the ``mask`` points: (planar mask over all points, planes (k, 5) as
    ``nx, ny, c, s_lo, s_hi``: the points with ``|nx x + ny y - c|`` within the noise band and
    ``-ny x + nx y`` in [s_lo, s_hi] lie on plane k).

    The tall cells (:func:`tall_cells`) are searched for straight lines by a deterministic
    RANSAC (``plane_iterations`` pairs of cells 0.2-3 m apart per plane, inliers within the
    noise band ``plane_band_m + plane_band_per_m2 * range^2``), the best refined by least
    squares on its inliers. It is a wall when, within one height slab (:data:`_SLAB_M`), a
    contiguous run of its inlier cells (gaps up to ``plane_max_gap_m``: a board fence's gaps,
    holes) is at least ``plane_min_length_m`` long and half filled: longer than the chord any
    credible pole's surface has within the band, so a pole (leaning, too) is never a wall; and
    thin (:func:`_thin`: one side of it clear), so a line through the cells a blob or a crown
    fills is not one either. Then its whole run of inliers (also the pieces the pole's shadow
    cuts off) is a plane, its cells leave the search, and the next plane is sought, up to
    ``max_planes``.
    """
    p = params[0]
    cell_m = p.column_cell_m
    band0 = p.plane_band_m
    band_k = p.plane_band_per_m2
    min_len = p.plane_min_length_m
    max_gap = p.plane_max_gap_m
    iters = p.plane_iterations
    max_planes = p.max_planes
    min_fill = 0.5
    n = pts.shape[0]
    planar = np.zeros(n, dtype=np.bool_)
    planes = np.zeros((max_planes, 5))
    cells, occ, _cell_of = tall_cells(pts, mask, params)
    slab = max(1, int(_SLAB_M / p.slice_m + 0.5))
    nt = cells.shape[0]
    min_cells = int(min_fill * min_len / cell_m)
    if nt < min_cells:
        return planar, planes[:0]
    alive = np.ones(nt, dtype=np.bool_)
    n_alive = nt
    n_planes = 0
    state = np.uint64(0x2545F4914F6CDD1D)
    for _plane in range(max_planes + 2):
        if n_planes >= max_planes or n_alive < min_cells:
            break
        best = -1
        bnx = bny = bc = 0.0
        for _it in range(iters):
            state, i, j, ok = _draw_pair(state, nt, alive)
            if not ok:
                continue
            dx = cells[j, 0] - cells[i, 0]
            dy = cells[j, 1] - cells[i, 1]
            d = math.sqrt(dx * dx + dy * dy)
            if d < 0.2 or d > 3.0:
                continue
            nx, ny = -dy / d, dx / d
            c = nx * cells[i, 0] + ny * cells[i, 1]
            cnt = 0
            for q in range(nt):
                if alive[q]:
                    x, y = cells[q, 0], cells[q, 1]
                    if abs(nx * x + ny * y - c) <= _band(x, y, band0, band_k):
                        cnt += 1
            if cnt > best:
                best, bnx, bny, bc = cnt, nx, ny, c
        if best < min_cells:
            break
        # Least squares on the inliers (principal direction of the inlier cells), twice.
        nx, ny, c = bnx, bny, bc
        for _ref in range(2):
            sw = mx = my = 0.0
            for q in range(nt):
                if alive[q]:
                    x, y = cells[q, 0], cells[q, 1]
                    if abs(nx * x + ny * y - c) <= _band(x, y, band0, band_k):
                        sw += 1.0
                        mx += x
                        my += y
            if sw < 2.0:
                break
            mx /= sw
            my /= sw
            cxx = cxy = cyy = 0.0
            for q in range(nt):
                if alive[q]:
                    x, y = cells[q, 0], cells[q, 1]
                    if abs(nx * x + ny * y - c) <= _band(x, y, band0, band_k):
                        cxx += (x - mx) ** 2
                        cxy += (x - mx) * (y - my)
                        cyy += (y - my) ** 2
            # the normal is the eigenvector of the smaller eigenvalue
            ang = 0.5 * math.atan2(2.0 * cxy, cxx - cyy)  # the principal (along-line) direction
            ux, uy = math.cos(ang), math.sin(ang)
            nx, ny = -uy, ux
            c = nx * mx + ny * my
        s_lo, s_hi, inl = _line_run(
            cells, occ, alive, nx, ny, c, band0, band_k, max_gap, slab, min_len, cell_m
        )
        for q in range(nt):
            if inl[q] and alive[q]:
                alive[q] = False
                n_alive -= 1
        if math.isnan(s_lo):
            continue  # a line, but not a wall: its cells leave the search
        if not _thin(cells, nx, ny, c, s_lo, s_hi, band0, band_k, inl):
            continue  # a line through a filled area (a blob's, a crown's cells): not a wall
        planes[n_planes, 0] = nx
        planes[n_planes, 1] = ny
        planes[n_planes, 2] = c
        planes[n_planes, 3] = s_lo - cell_m
        planes[n_planes, 4] = s_hi + cell_m
        n_planes += 1
    if n_planes == 0:
        return planar, planes[:0]
    for k in range(n):
        if not mask[k]:
            continue
        x, y = pts[k, 0], pts[k, 1]
        b = _band(x, y, band0, band_k)
        for q in range(n_planes):
            nx, ny, c = planes[q, 0], planes[q, 1], planes[q, 2]
            if abs(nx * x + ny * y - c) <= b:
                s = -ny * x + nx * y
                if planes[q, 3] - b <= s <= planes[q, 4] + b:
                    planar[k] = True
                    break
    return planar, planes[:n_planes]


@numba.njit(cache=True, nogil=True)
def mass_above(pts, mask, cx, cy, ax, ay, reach, z_top, rise, slice_m):
    """Points of ``mask`` within ``reach`` (horizontal) of the leaning axis and between
    ``z_top`` and ``rise`` above it (z down), and how many ``slice_m`` height slices they
    occupy: a crown over a trunk fills many slices, a crossarm and its wires one or two."""
    n_slices = max(1, min(256, int(rise / slice_m) + 1))
    occ = np.zeros(n_slices, dtype=np.bool_)
    r2 = reach * reach
    n = 0
    for k in range(pts.shape[0]):
        if not mask[k]:
            continue
        z = pts[k, 2]
        dz = z_top - z  # height above the top
        if dz <= 0.0 or dz > rise:
            continue
        ex = pts[k, 0] - cx - ax * z
        ey = pts[k, 1] - cy - ay * z
        if ex * ex + ey * ey <= r2:
            n += 1
            occ[min(n_slices - 1, int(dz / slice_m))] = True
    m = 0
    for i in range(n_slices):
        if occ[i]:
            m += 1
    return n, m


@numba.njit(cache=True, nogil=True, inline="always")
def _azimuth(y, x):
    """atan2(y, x) in [0, 2 pi) to about 1e-5 rad (a minimax polynomial for atan on [0, 1]:
    the sector boundaries are 5 deg apart, and libm's atan2 is most of the sector pass)."""
    ax, ay = abs(x), abs(y)
    mx = max(ax, ay)
    if mx == 0.0:
        return 0.0
    t = min(ax, ay) / mx
    t2 = t * t
    a = t * (
        0.99997726
        + t2
        * (
            -0.33262347
            + t2 * (0.19354346 + t2 * (-0.11643287 + t2 * (0.05265332 + t2 * -0.01172120)))
        )
    )
    if ay > ax:
        a = 0.5 * math.pi - a
    if x < 0.0:
        a = math.pi - a
    if y < 0.0:
        a = 2.0 * math.pi - a
    return a


@numba.njit(cache=True, nogil=True)
def obstacle_sectors(pts, mask, n_sectors, kth):
    """Per sector of ``2 pi / n_sectors`` (clockwise from +x, the heading frame's nose) the
    ``kth`` nearest horizontal distance among the ``mask`` points (the farthest of them when the
    sector holds fewer), inf when it holds none; and the points per sector. ``kth`` > 1 keeps
    a lone stray voxel from setting a sector."""
    k_max = max(1, kth)
    best = np.full((n_sectors, k_max), np.inf)  # squared distances, ascending
    count = np.zeros(n_sectors, dtype=np.int64)
    scale = n_sectors / (2.0 * math.pi)
    for k in range(pts.shape[0]):
        if not mask[k]:
            continue
        x, y = pts[k, 0], pts[k, 1]
        d2 = x * x + y * y
        s = min(n_sectors - 1, int(_azimuth(y, x) * scale))
        count[s] += 1
        if d2 < best[s, k_max - 1]:
            i = k_max - 1
            while i > 0 and best[s, i - 1] > d2:
                best[s, i] = best[s, i - 1]
                i -= 1
            best[s, i] = d2
    out = np.empty(n_sectors)
    for s in range(n_sectors):
        c = count[s]
        out[s] = np.inf if c == 0 else math.sqrt(best[s, min(c, k_max) - 1])
    return out, count


@numba.njit(cache=True, nogil=True)
def sector_coverage(edge_rays, m, n_sectors, sub, max_elev):
    """Which sectors the cameras see: 2 fully, 1 in part, 0 not at all.

    ``edge_rays`` (rows, 2, 3): per sampled image row its leftmost and rightmost pixel ray
    (body frame); ``m`` levels them. A row sees the azimuths between its two ends (through the
    shorter way round); rows steeper than ``max_elev`` are left out (their azimuth is ill
    defined). A sector is split in ``sub`` parts: all seen = fully, some = in part."""
    n_bins = n_sectors * sub
    seen = np.zeros(n_bins, dtype=np.bool_)
    scale = n_bins / (2.0 * math.pi)
    tan_max = math.tan(max_elev)
    for r in range(edge_rays.shape[0]):
        a0 = a1 = 0.0
        ok = True
        for e in range(2):
            vx, vy, vz = edge_rays[r, e, 0], edge_rays[r, e, 1], edge_rays[r, e, 2]
            x = m[0, 0] * vx + m[0, 1] * vy + m[0, 2] * vz
            y = m[1, 0] * vx + m[1, 1] * vy + m[1, 2] * vz
            z = m[2, 0] * vx + m[2, 1] * vy + m[2, 2] * vz
            if abs(z) > tan_max * math.sqrt(x * x + y * y):
                ok = False
                break
            if e == 0:
                a0 = math.atan2(y, x)
            else:
                a1 = math.atan2(y, x)
        if not ok:
            continue
        span = a1 - a0
        span = (span + math.pi) % (2.0 * math.pi) - math.pi  # shorter way round, signed
        if span < 0.0:
            a0 += span
            span = -span
        # bins whose centre lies within [a0, a0 + span]
        b0 = math.ceil(a0 * scale - 0.5)
        b1 = math.floor((a0 + span) * scale - 0.5)
        for b in range(b0, b1 + 1):
            seen[b % n_bins] = True
    out = np.zeros(n_sectors, dtype=np.int64)
    for s in range(n_sectors):
        c = 0
        for q in range(sub):
            if seen[s * sub + q]:
                c += 1
        out[s] = 2 if c == sub else (1 if c > 0 else 0)
    return out


@numba.njit(cache=True, nogil=True)
def _principal_angle(us, vs, ws, m):
    """Direction (rad, in [0, pi)) of the principal axis of the weighted 2-D points, and the
    ratio of the smaller to the larger spread (0: a line)."""
    sw = su = sv = 0.0
    for i in range(m):
        sw += ws[i]
        su += ws[i] * us[i]
        sv += ws[i] * vs[i]
    if sw <= 0.0:
        return 0.0, 1.0
    su /= sw
    sv /= sw
    cuu = cuv = cvv = 0.0
    for i in range(m):
        du, dv = us[i] - su, vs[i] - sv
        cuu += ws[i] * du * du
        cuv += ws[i] * du * dv
        cvv += ws[i] * dv * dv
    ang = 0.5 * math.atan2(2.0 * cuv, cuu - cvv)
    tr = cuu + cvv
    det = cuu * cvv - cuv * cuv
    disc = math.sqrt(max(0.0, 0.25 * tr * tr - det))
    lam1 = 0.5 * tr + disc
    lam2 = max(0.0, 0.5 * tr - disc)
    return ang % math.pi, (lam2 / lam1) if lam1 > 0.0 else 1.0


@numba.njit(cache=True, nogil=True)
def crossarm_fit(pts, wts, mask, cx, cy, ax, ay, r, z_top, params):
    """The crossarm at a column's top: a horizontal bar through the (leaning) axis near the
    highest point seen ``z_top`` (z down).

    Returns ``(n_bar, z_m, azimuth_rad, half_length_m, flatness, share, n_wires,
    wire_err_rad)``: ``n_bar`` voxels on the bar (0: none found), the bar's axis height (z,
    down), its direction in [0, pi), how far it reaches from the axis, the ratio of its spreads
    (0: a line), the bar's share of the layer's points (by weight; a crown's underside fills
    the layer around it), and the wires seen across it with the largest angle between a wire
    and the perpendicular to the bar (nan without wires).

    The points within ``crossarm_window_m`` of ``z_top`` and between ``r`` and
    ``crossarm_reach_m`` from the axis (clear of the pole's surface): their densest 12 cm
    height layer (the bar: 10 cm, and
    the wires resting on it); in it, the direction through the axis that holds the most weight
    (an azimuth histogram folded over pi; the bar's broad faces outweigh a thin wire over the
    pole top), refined by least squares on the points within ``crossarm_band_m`` of that line.
    Its height is the middle of its points' 10th-90th percentile heights (a side face seen:
    the bar's full thickness). Wires: points beside the bar in the same layer (or just above
    it), at one place along the bar, spread across it over 0.3 m or more: a thin line across.
    """
    p = params[0]
    window = p.crossarm_window_m
    reach = p.crossarm_reach_m
    band = p.crossarm_band_m
    n = pts.shape[0]
    us = np.empty(n)
    vs = np.empty(n)
    zs = np.empty(n)
    ws = np.empty(n)
    m = 0
    r_in = r + 0.08  # clear of the pole's own surface and its noise
    for k in range(n):
        if not mask[k]:
            continue
        z = pts[k, 2]
        if abs(z - z_top) > window:
            continue
        ex = pts[k, 0] - cx - ax * z
        ey = pts[k, 1] - cy - ay * z
        d2 = ex * ex + ey * ey
        if d2 < r_in * r_in or d2 > reach * reach:
            continue
        us[m] = ex
        vs[m] = ey
        zs[m] = z
        ws[m] = wts[k]
        m += 1
    fail = (0, math.nan, math.nan, math.nan, 1.0, 0.0, 0, math.nan)
    if m < 8:
        return fail
    # The densest 12 cm layer (2 cm bins).
    nb = int(2.0 * window / 0.02) + 1
    hist = np.zeros(nb)
    z0 = z_top - window
    for i in range(m):
        hist[min(nb - 1, max(0, int((zs[i] - z0) / 0.02)))] += ws[i]
    best = -1.0
    b_lo = 0
    for b in range(nb - 5):
        s = 0.0
        for q in range(6):
            s += hist[b + q]
        if s > best:
            best, b_lo = s, b
    lay_lo = z0 + b_lo * 0.02 - 0.02
    lay_hi = z0 + (b_lo + 6) * 0.02 + 0.02
    # The line through the axis holding the most weight within the band (1 deg steps): the
    # bar's broad faces outweigh a thin wire across the pole top; wires beside the axis are
    # outside the band (an azimuth histogram would gather their far points instead).
    # (The search band is narrower than the bar's: a line a few degrees off a wire would
    # gather a long stretch of it.)
    best = -1.0
    a_best = 0
    search = 0.6 * band
    for b in range(180):
        th = math.radians(b + 0.5)
        c, s_ = math.cos(th), math.sin(th)
        acc = 0.0
        for i in range(m):
            if lay_lo <= zs[i] <= lay_hi and abs(-s_ * us[i] + c * vs[i]) <= search:
                acc += ws[i]
        if acc > best:
            best, a_best = acc, b
    theta = math.radians(a_best + 0.5)
    bu = np.empty(m)
    bv = np.empty(m)
    bz = np.empty(m)
    bw = np.empty(m)
    nbar = 0
    flat = 1.0
    for ref in range(3):
        c, s_ = math.cos(theta), math.sin(theta)
        nbar = 0
        # the last pass in the narrower band: a wire crossing near the pole would turn it
        b_ref = band if ref < 2 else search
        for i in range(m):
            if lay_lo <= zs[i] <= lay_hi and abs(-s_ * us[i] + c * vs[i]) <= b_ref:
                bu[nbar] = us[i]
                bv[nbar] = vs[i]
                bz[nbar] = zs[i]
                bw[nbar] = ws[i]
                nbar += 1
        if nbar < 6:
            return fail
        theta, flat = _principal_angle(bu, bv, bw, nbar)
    c, s_ = math.cos(theta), math.sin(theta)
    half = 0.0
    w_bar = 0.0
    for i in range(nbar):
        half = max(half, abs(c * bu[i] + s_ * bv[i]))
        w_bar += bw[i]
    zsorted = np.sort(bz[:nbar])
    z_mid = 0.5 * (zsorted[int(0.1 * (nbar - 1))] + zsorted[int(0.9 * (nbar - 1))])
    # Beside the bar, in its layer or just above it (the wires rest on its top face), binned
    # by where along the bar they are (4 cm bins).
    step = 0.04
    lim = half + 0.1
    n_bins = int(2.0 * lim / step) + 1
    wc = np.zeros(n_bins)
    vlo = np.full(n_bins, np.inf)
    vhi = np.full(n_bins, -np.inf)
    w_beside = 0.0
    for i in range(m):
        if not (lay_lo - 0.15 <= zs[i] <= lay_hi + 0.05):
            continue
        along = c * us[i] + s_ * vs[i]
        across = -s_ * us[i] + c * vs[i]
        if abs(across) <= band + 0.05:
            continue
        if lay_lo <= zs[i] <= lay_hi:
            w_beside += ws[i]
        if abs(along) > lim:
            continue
        b = min(n_bins - 1, max(0, int((along + lim) / step)))
        wc[b] += ws[i]
        vlo[b] = min(vlo[b], across)
        vhi[b] = max(vhi[b], across)
    # A wire: a run of bins (empty either side) whose points spread across the bar 0.3 m or
    # more and at least twice as far as along it; a crown's underside or a roof fills long
    # runs instead.
    n_wires = 0
    wire_err = math.nan
    w_wires = 0.0
    b = 0
    while b < n_bins:
        if wc[b] == 0.0:
            b += 1
            continue
        e = b
        lo = np.inf
        hi = -np.inf
        w_run = 0.0
        while e < n_bins and wc[e] > 0.0:
            lo = min(lo, vlo[e])
            hi = max(hi, vhi[e])
            w_run += wc[e]
            e += 1
        if hi - lo >= 0.3 and hi - lo >= 2.0 * (e - b) * step:
            a_lo = -lim + b * step
            a_hi = -lim + e * step
            wu = np.empty(m)
            wv = np.empty(m)
            ww = np.empty(m)
            q = 0
            for i in range(m):
                if not (lay_lo - 0.15 <= zs[i] <= lay_hi + 0.05):
                    continue
                along = c * us[i] + s_ * vs[i]
                across = -s_ * us[i] + c * vs[i]
                if abs(across) > band + 0.05 and a_lo <= along < a_hi:
                    wu[q] = us[i]
                    wv[q] = vs[i]
                    ww[q] = 1.0
                    q += 1
            if q >= 5:
                phi, _ = _principal_angle(wu, wv, ww, q)
                err = abs(((phi - theta) % math.pi) - 0.5 * math.pi)
                wire_err = err if math.isnan(wire_err) else max(wire_err, err)
                n_wires += 1
                w_wires += w_run
        b = e
    # The bar stands alone in its layer but for the wires: a crown's underside or a roof fills
    # the layer around any line drawn through it.
    share = w_bar / (w_bar + max(0.0, w_beside - w_wires))
    return nbar, z_mid, theta, half, flat, share, n_wires, wire_err


@numba.njit(cache=True, nogil=True)
def dense_near(pts, wts, mask, ox, oy, oz, min_px_m2):
    """``mask`` without the voxels that hold fewer than ``min_px_m2 / d^2`` points at distance
    d from (ox, oy, oz): near the cameras a surface fills a voxel with many pixels (their count
    grows as 1 / d^2) while random depth (speckle) puts one or two in it, and there the
    voxels are small against the radius filter's ball, so speckle survives it."""
    out = mask.copy()
    for k in range(pts.shape[0]):
        if out[k]:
            dx = pts[k, 0] - ox
            dy = pts[k, 1] - oy
            dz = pts[k, 2] - oz
            if wts[k] * (dx * dx + dy * dy + dz * dz) < min_px_m2:
                out[k] = False
    return out


# Overhead wires seen without a pole (:func:`wire_lines`).
_WIRE_BIN_M = 0.1  # coverage bins along a candidate line
_WIRE_REACH_M = 8.0  # a line's points lie within this of its first sample along it
_WIRE_MAX_SLOPE = 0.3  # rise over run between a candidate's two samples (sag, a leaning view)
_WIRE_SIDE_M = 0.25  # the strip beside (and above, below) a wire that must stay nearly empty
_WIRE_MAX_SIDE_SHARE = 0.3
_WIRE_MIN_FILL = 0.5  # share of the span between a line's ends that its points cover
_WIRE_BINS = int(2.0 * _WIRE_REACH_M / _WIRE_BIN_M) + 2  # bins a line's reach can span


@numba.njit(cache=True, nogil=True)
def _wire_inliers(pts, alive, idx, m, x0, y0, z0, ux, uy, slope, band, z_band, s_out, k_out):
    """Along-line positions of the alive points within ``band`` (horizontally) and ``z_band``
    (vertically) of the line through (x0, y0, z0) along (ux, uy) rising ``slope`` m per m (in
    the buffers ``s_out``, ``k_out``, which this reuses), and the count of the other points in
    the strip about it (beside, above and below): those the search already took count too, so
    a surface cut into lines earlier still fills it."""
    q = 0
    side = 0
    for a in range(m):
        i = idx[a]
        dx = pts[i, 0] - x0
        dy = pts[i, 1] - y0
        s = dx * ux + dy * uy
        if abs(s) > _WIRE_REACH_M:
            continue
        e = abs(-dx * uy + dy * ux)
        dz = abs(pts[i, 2] - (z0 + slope * s))
        if e <= band and dz <= z_band and alive[a]:
            s_out[q] = s
            k_out[q] = a
            q += 1
        elif e <= band + _WIRE_SIDE_M and dz <= z_band + _WIRE_SIDE_M:
            side += 1
    return q, side


@numba.njit(cache=True, nogil=True)
def _coverage(s, lo_s, hi_s, occ):
    """How many ``_WIRE_BIN_M`` bins between ``lo_s`` and ``hi_s`` hold a point of ``s``
    (``occ`` a reused buffer of :data:`_WIRE_BINS` flags)."""
    nb = min(int((hi_s - lo_s) / _WIRE_BIN_M) + 1, occ.size)
    occ[:nb] = False
    for v in s:
        b = int((v - lo_s) / _WIRE_BIN_M)
        if 0 <= b < nb:
            occ[b] = True
    c = 0
    for b in range(nb):
        if occ[b]:
            c += 1
    return c


@numba.njit(cache=True, nogil=True)
def wire_lines(pts, mask, band_m, z_band_m, min_length_m, iterations, max_lines):
    """Overhead wires in the ``mask`` points: thin, nearly horizontal straight lines, found with
    or without a pole in view. Returns (k, 6) rows ``x, y, z, azimuth, half_length, n``: a point
    at the middle of the run seen (levelled body frame, z down), the line's direction in
    [0, pi) from x toward y, half the length seen and its point count.

    A deterministic RANSAC (``iterations`` pairs of points 0.3-3 m apart horizontally, rising
    at most :data:`_WIRE_MAX_SLOPE`): inliers within ``band_m`` of the line horizontally and
    ``z_band_m`` vertically, scored by how many 10 cm bins along it they cover; the best is
    refined (principal direction and a straight height fit of its inliers) and kept when its
    points cover ``min_length_m`` and half the span between its ends, and the strip beside it
    (:data:`_WIRE_SIDE_M`, above and below too) holds fewer than :data:`_WIRE_MAX_SIDE_SHARE`
    of its count: a crown's or a blob's surface fills that strip, a wire leaves it empty. Its
    inliers leave the search either way and the next line is sought (up to ``2 * max_lines``
    tries, ``max_lines`` kept).
    """
    n = pts.shape[0]
    m = 0
    for k in range(n):
        if mask[k]:
            m += 1
    out = np.zeros((max_lines, 6))
    if m < 8:
        return out[:0]
    idx = np.empty(m, dtype=np.int64)
    a = 0
    for k in range(n):
        if mask[k]:
            idx[a] = k
            a += 1
    alive = np.ones(m, dtype=np.bool_)
    s_buf = np.empty(m)
    k_buf = np.empty(m, dtype=np.int64)
    occ = np.zeros(_WIRE_BINS, dtype=np.bool_)
    n_alive = m
    found = 0
    state = np.uint64(0x9E3779B97F4A7C15)
    for _try in range(2 * max_lines):
        if found >= max_lines or n_alive < 8:
            break
        best = 0
        bi = -1
        bj = -1
        for _it in range(iterations):
            state, i, j, ok = _draw_pair(state, m, alive)
            if not ok:
                continue
            pi, pj = idx[i], idx[j]
            dx = pts[pj, 0] - pts[pi, 0]
            dy = pts[pj, 1] - pts[pi, 1]
            dist = math.hypot(dx, dy)
            if dist < 0.3 or dist > 3.0:
                continue
            slope = (pts[pj, 2] - pts[pi, 2]) / dist
            if abs(slope) > _WIRE_MAX_SLOPE:
                continue
            q, _side = _wire_inliers(
                pts, alive, idx, m, pts[pi, 0], pts[pi, 1], pts[pi, 2], dx / dist, dy / dist,
                slope, band_m, z_band_m, s_buf, k_buf,
            )  # fmt: skip
            if q < 5:
                continue
            s = s_buf[:q]
            cov = _coverage(s, s.min(), s.max(), occ)
            if cov > best:
                best, bi, bj = cov, i, j
        if bi < 0:
            break
        pi, pj = idx[bi], idx[bj]
        dx = pts[pj, 0] - pts[pi, 0]
        dy = pts[pj, 1] - pts[pi, 1]
        dist = math.hypot(dx, dy)
        x0, y0, z0 = pts[pi, 0], pts[pi, 1], pts[pi, 2]
        ux, uy = dx / dist, dy / dist
        slope = (pts[pj, 2] - z0) / dist
        q, side = _wire_inliers(
            pts, alive, idx, m, x0, y0, z0, ux, uy, slope, band_m, z_band_m, s_buf, k_buf
        )
        ks = k_buf[:q]
        # Refine: the inliers' principal direction through their centroid, and a straight
        # height fit along it (least squares), then the inliers once more.
        xs = np.empty(q)
        ys = np.empty(q)
        ws = np.ones(q)
        for t in range(q):
            xs[t] = pts[idx[ks[t]], 0]
            ys[t] = pts[idx[ks[t]], 1]
        theta, _flat = _principal_angle(xs, ys, ws, q)
        ux, uy = math.cos(theta), math.sin(theta)
        x0, y0 = xs.mean(), ys.mean()
        ss = sz = sss = ssz = 0.0
        for t in range(q):
            sv = (xs[t] - x0) * ux + (ys[t] - y0) * uy
            zv = pts[idx[ks[t]], 2]
            ss += sv
            sz += zv
            sss += sv * sv
            ssz += sv * zv
        den = q * sss - ss * ss
        slope = (q * ssz - ss * sz) / den if den > 1e-9 else 0.0
        z0 = (sz - slope * ss) / q
        if abs(slope) > _WIRE_MAX_SLOPE:
            slope = 0.0
            z0 = sz / q
        q, side = _wire_inliers(
            pts, alive, idx, m, x0, y0, z0, ux, uy, slope, band_m, z_band_m, s_buf, k_buf
        )
        s, ks = s_buf[:q], k_buf[:q]
        for t in range(ks.size):
            alive[ks[t]] = False
        n_alive -= ks.size
        if s.size < 5:
            continue
        lo_s, hi_s = s.min(), s.max()
        cov = _coverage(s, lo_s, hi_s, occ)
        span_bins = int((hi_s - lo_s) / _WIRE_BIN_M) + 1
        if (
            cov * _WIRE_BIN_M < min_length_m
            or cov < _WIRE_MIN_FILL * span_bins
            or side >= _WIRE_MAX_SIDE_SHARE * s.size
        ):
            continue
        mid = 0.5 * (lo_s + hi_s)
        out[found, 0] = x0 + mid * ux
        out[found, 1] = y0 + mid * uy
        out[found, 2] = z0 + slope * mid
        out[found, 3] = theta
        out[found, 4] = 0.5 * (hi_s - lo_s)
        out[found, 5] = s.size
        found += 1
    return out[:found]
