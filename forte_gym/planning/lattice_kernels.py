"""Compiled inner loops of the space-time lattice search (:mod:`forte_gym.planning.lattice`).

Per cycle the search drives a few thousand children per layer a segment of steps through the
velocity smoother and costs them against the forecast and the static map
(:func:`expand_segment`), estimates their cost to go (:func:`cost_to_go_states`), prunes the
duplicates (:func:`distinct_states`), adds the braking foresight (:func:`braking_segment`) and
picks the beam (:func:`round_robin`); the margin around the moving cells needs a distance
transform per forecast layer (:func:`layer_clearance`). These kernels do per state what the
numpy functions of the lattice module do per array, in the same floating-point operations and
the same order (no fastmath, no reassociation), so their results equal those of
:func:`~forte_gym.planning.lattice.expand_segment`, :func:`~forte_gym.planning.lattice.cost_to_go`,
:func:`~forte_gym.planning.lattice.braking_risk`, :func:`~forte_gym.planning.lattice.select_beam`
and :func:`forte_gym.planning.mppi.layer_clearance` bit for bit. What they save, they save
without changing a bit: the headings do not depend on the speed, so the sines and cosines of
the mid headings are computed once per turn command and group of parents of the same heading
and turn rate (a mid heading equal to the one before reuses its values); the goal test calls
hypot only where it can pass; the angle wrap skips the remainder where it is its argument;
the sorts of the beam are hash tables and counting sorts that keep numpy's stable order; and
the distance transform is exact in integers.

A map is passed as ``flat, geo``: ``flat`` the padded, flattened layers of a
:class:`~forte_gym.planning.lattice.PaddedLayers` and ``geo`` the tuple ``(width, stride, n,
x0, y0, res)`` (three ints, three floats); an absent map is an empty ``flat``. The scalar
constants come as tuples too (``motion``: :data:`MOTION`, ``costs``: :data:`COSTS`): the
helpers called per state take no arrays, which keeps reference counting out of the inner
loops. Every kernel is compiled once (``cache=True``: the machine code is kept beside the
module for later processes).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["cell_index", "step_cost", "heading_groups", "drive_children", "expand_segment", "braking_segment",
           "cost_to_go_states", "wrap", "segment_of", "lattice_key", "diversity_key", "distinct_states",
           "round_robin", "layer_clearance", "MOTION", "COSTS"]

# the entries of the kernels' ``motion`` and ``costs`` tuples, in order
MOTION = ("substeps", "h", "sv", "sw")
COSTS = ("model_dt", "r_c", "r_hit", "band", "r_band", "w_collision", "w_margin", "r_s", "w_static_collision",
         "w_static_margin", "clearance_max", "w_reverse", "v_reverse", "goal_tolerance")


@njit(cache=True, error_model="numpy")
def cell_index(x, y, geo):
    """Flat index within a layer of the cell of (x, y) m on a padded map (``PaddedLayers.index``)."""
    width, n, x0, y0, res = geo[0], float(geo[2]), geo[3], geo[4], geo[5]
    i = min(max(np.floor((x - x0) / res), -1.0), n)
    j = min(max(np.floor((y - y0) / res), -1.0), n)
    return (int(i) + 1) * width + int(j) + 1


@njit(cache=True, error_model="numpy")
def _smooth(v, v_cmd, step):
    """The velocity smoother: v moved toward v_cmd by at most ``step`` (``np.minimum(np.maximum(...))``)."""
    lo = v - step
    a = v_cmd if v_cmd >= lo else lo
    hi = v + step
    return a if a <= hi else hi


@njit(cache=True, error_model="numpy")
def step_cost(c, cm, cs, v, disc_k, has_forecast, has_static, costs):
    """``lattice.step_costs`` of one state of speed v: forecast clearance c (cm: to the moving
    cells), static clearance cs, the step's collision discount ``disc_k``: (cost, f_hit, s_hit)."""
    cost = costs[0]
    f_hit = False
    if has_forecast:
        f_hit = c < costs[2]
        if c < costs[1]:
            cost += costs[5] * disc_k
        band = costs[3]
        if band > 0:
            q = min(max((costs[4] - cm) / band, 0.0), 1.0)
            cost += costs[6] * (q * q)
    s_hit = False
    if has_static:
        r_s = costs[7]
        s_hit = cs < r_s
        m = costs[9] * min(max(1.0 - (cs - r_s) / costs[10], 0.0), 1.0)
        cost += (costs[8] if s_hit else 0.0) + m
    if costs[12] > 0:
        cost += costs[11] * max(-v, 0.0) / costs[12]
    return cost, f_hit, s_hit


@njit(cache=True, error_model="numpy")
def _turn_leaders(cmds):
    """For each command, the first command of the same turn rate (bit for bit, the sign of zero
    too) and that one's number among the distinct turn rates: ``(lead (C,), slot (C,), count)``."""
    C = cmds.shape[0]
    lead, slot = np.arange(C), np.zeros(C, dtype=np.int64)
    count = 0
    for c in range(C):
        for d in range(c):
            if cmds[d, 1] == cmds[c, 1] and math.copysign(1.0, cmds[d, 1]) == math.copysign(1.0, cmds[c, 1]):
                lead[c] = d
                break
        if lead[c] == c:
            slot[c] = count
            count += 1
        else:
            slot[c] = slot[lead[c]]
    return lead, slot, count


@njit(cache=True, error_model="numpy")
def _same(a, b):
    """a and b are the same float, bit for bit (the sign of zero too)."""
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


@njit(cache=True, error_model="numpy")
def _mid_trig(th, w, w_cmd, motion, n_sub, cos_out, sin_out):
    """cos and sin of the mid heading of each of ``n_sub`` substeps from heading th, turn rate w
    under the turn command ``w_cmd`` (the headings do not depend on the speed); a mid heading
    equal to the one before reuses its values."""
    h, sw = motion[1], motion[3]
    last, c, s = np.nan, 0.0, 0.0
    for m in range(n_sub):
        w = _smooth(w, w_cmd, sw)
        dth = w * h
        mid = th + 0.5 * dth
        if not _same(mid, last):
            c, s, last = math.cos(mid), math.sin(mid), mid
        cos_out[m], sin_out[m] = c, s
        th = th + dth


@njit(cache=True, error_model="numpy")
def heading_groups(X):
    """Group of each state (N, 5) by its heading and turn rate, bit for bit (the states whose
    mid headings are the same under a turn command), numbered in order of first appearance:
    ``(group (N,), count)``."""
    by_th, _ = _group_ids(np.ascontiguousarray(X[:, 2]).view(np.int64))
    by_w, _ = _group_ids(np.ascontiguousarray(X[:, 4]).view(np.int64))
    return _group_ids(by_th * len(X) + by_w)


@njit(cache=True, error_model="numpy")
def drive_children(X, cmds, seg, motion):
    """Every state of ``X`` (N, 5) driven ``seg`` steps under every command of ``cmds`` (C, 2),
    child n * C + c (``lattice.children``): ``(states (N C, seg, 5), parent)``. Step by step
    over all children (their chains interleave); the sines and cosines of the mid headings come
    from one table per heading group of the parents (:func:`heading_groups`) and turn command."""
    N, C = X.shape[0], cmds.shape[0]
    M = N * C
    substeps, h, sv, sw = motion
    lead, slot, L = _turn_leaders(cmds)
    group, G = heading_groups(X)
    cos_t, sin_t = np.empty((G * L, seg * substeps)), np.empty((G * L, seg * substeps))
    x, y, th, v, w = np.empty(M), np.empty(M), np.empty(M), np.empty(M), np.empty(M)
    vc, wc = np.empty(M), np.empty(M)
    row, parent = np.empty(M, dtype=np.int64), np.empty(M, dtype=np.int64)
    filled = 0  # heading groups with their tables
    for n in range(N):
        first = group[n] == filled
        if first:
            filled += 1
        for c in range(C):
            i = n * C + c
            parent[i], row[i] = n, group[n] * L + slot[c]
            if first and lead[c] == c:
                _mid_trig(X[n, 2], X[n, 4], cmds[c, 1], motion, seg * substeps, cos_t[row[i]], sin_t[row[i]])
            x[i], y[i], th[i], v[i], w[i] = X[n, 0], X[n, 1], X[n, 2], X[n, 3], X[n, 4]
            vc[i], wc[i] = cmds[c, 0], cmds[c, 1]
    Y = np.empty((M, seg, 5))
    for j in range(seg):
        for s in range(substeps):  # lattice.advance, the sines and cosines from the table
            m = j * substeps + s
            for i in range(M):
                vi, wi = _smooth(v[i], vc[i], sv), _smooth(w[i], wc[i], sw)
                dth = wi * h
                chord = vi * h * (1.0 - dth * dth / 24.0)
                x[i] = x[i] + chord * cos_t[row[i], m]
                y[i] = y[i] + chord * sin_t[row[i], m]
                th[i] = th[i] + dth
                v[i], w[i] = vi, wi
        for i in range(M):
            Y[i, j, 0], Y[i, j, 1], Y[i, j, 2], Y[i, j, 3], Y[i, j, 4] = x[i], y[i], th[i], v[i], w[i]
    return Y, parent


@njit(cache=True, error_model="numpy")
def expand_segment(X, g, cmds, seg, k0, motion, fc, fc_geo, mv, st, st_geo, layer_of, costs, disc, goal):
    """Every state of ``X`` (N, 5) (time so far ``g``) driven ``seg`` steps under every command
    of ``cmds`` (C, 2) (:func:`drive_children`), costed at steps k0 + 1 .. k0 + seg
    (``lattice.expand_segment``). ``mv`` the moving clearance on the forecast's cells (empty:
    the margin reads ``fc``), ``disc`` (n_steps,) the collision discount of each step, ``goal``
    (2,) m or empty. Returns ``(states (N C, seg, 5), parent, time so far, f_hit (N C, seg),
    s_hit, arrived_at)``, the hits counted up to the arrival step."""
    Y, parent = drive_children(X, cmds, seg, motion)
    M = len(Y)
    gy = np.empty(M)
    f_hit = np.zeros((M, seg), dtype=np.bool_)
    s_hit = np.zeros((M, seg), dtype=np.bool_)
    arrived_at = np.full(M, -1, dtype=np.int64)
    has_fc, has_mv, has_st, has_goal = len(fc) > 0, len(mv) > 0, len(st) > 0, len(goal) > 0
    gx, gyy = (goal[0], goal[1]) if has_goal else (0.0, 0.0)
    tol = costs[13]
    for i in range(M):
        acc = g[parent[i]]
        for j in range(seg):
            x, y, k = Y[i, j, 0], Y[i, j, 1], k0 + j + 1
            cf = cm = cs = np.inf
            if has_fc:
                at = layer_of[k - 1] * fc_geo[1] + cell_index(x, y, fc_geo)
                cf = fc[at]
                cm = mv[at] if has_mv else cf
            if has_st:
                cs = st[cell_index(x, y, st_geo)]
            cost, f_hit[i, j], s_hit[i, j] = step_cost(cf, cm, cs, Y[i, j, 3], disc[k - 1], has_fc, has_st, costs)
            acc += cost
            dx, dy = x - gx, y - gyy  # hypot >= max(|dx|, |dy|): the test is hypot's only where it can pass
            if has_goal and abs(dx) <= tol and abs(dy) <= tol and math.hypot(dx, dy) <= tol:
                arrived_at[i] = j  # the episode ends here: later steps cost nothing
                break
        gy[i] = acc
    return Y, parent, gy, f_hit, s_hit, arrived_at


@njit(cache=True, error_model="numpy")
def braking_segment(X, k, n_stop, n_steps, motion, fc, fc_geo, layer_of, r_c, disc, disc_rest, scale):
    """``lattice.braking_risk`` of states (N, 5) reached at step k: each braked (command (0, 0))
    for the steps k + 1 .. min(k + n_stop, n_steps), then standing still to ``n_steps``; a
    forecast collision (clearance below ``r_c``) at step s counts ``disc[s - 1]`` while braking
    and ``disc_rest[s - 1]`` while standing; the sum times ``scale``. The sines and cosines of
    the mid headings come from one table per heading group (:func:`heading_groups`)."""
    N = X.shape[0]
    substeps, h, sv, sw = motion
    risk = np.zeros(N)
    last = min(k + n_stop, n_steps)
    end = last if last >= k + 1 else k
    stride = fc_geo[1]
    n_sub = (end - k) * substeps
    group, G = heading_groups(X)
    cos_t, sin_t = np.empty((G, n_sub)), np.empty((G, n_sub))
    filled = 0
    for n in range(N):
        if group[n] == filled:
            _mid_trig(X[n, 2], X[n, 4], 0.0, motion, n_sub, cos_t[filled], sin_t[filled])
            filled += 1
    for n in range(N):
        x, y, v, w = X[n, 0], X[n, 1], X[n, 3], X[n, 4]
        ct, st_ = cos_t[group[n]], sin_t[group[n]]
        r, m = 0.0, 0
        for kk in range(k + 1, last + 1):
            for _ in range(substeps):  # lattice.advance under (0, 0), the sines and cosines from the table
                v, w = _smooth(v, 0.0, sv), _smooth(w, 0.0, sw)
                dth = w * h
                chord = v * h * (1.0 - dth * dth / 24.0)
                x, y, m = x + chord * ct[m], y + chord * st_[m], m + 1
            if fc[layer_of[kk - 1] * stride + cell_index(x, y, fc_geo)] < r_c:
                r += disc[kk - 1]
        if end < n_steps:
            at = cell_index(x, y, fc_geo)
            s = 0.0
            for kk in range(end + 1, n_steps + 1):
                if fc[layer_of[kk - 1] * stride + at] < r_c:
                    s += disc_rest[kk - 1]
            r += s
        risk[n] = scale * r
    return risk


@njit(cache=True, error_model="numpy")
def wrap(a):
    """``geometry.wrap_angle`` of one angle: (a + pi) % 2 pi - pi, the remainder skipped where it
    is its argument (0 <= a + pi < 2 pi)."""
    t = a + math.pi
    if 0.0 <= t < 2.0 * math.pi:
        return t - math.pi
    return t % (2.0 * math.pi) - math.pi


@njit(cache=True, error_model="numpy", inline="always")
def _interp_at(x, xp, fp, j):
    """``np.interp(x, xp, fp)`` given j, the last index with xp[j] <= x (-1: x < xp[0])."""
    n = len(xp)
    if j < 0:
        return fp[0]
    if x > xp[n - 1]:
        return fp[n - 1]
    if j == n - 1 or xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    out = slope * (x - xp[j]) + fp[j]
    if np.isnan(out):
        out = slope * (x - xp[j + 1]) + fp[j + 1]
        if np.isnan(out) and fp[j] == fp[j + 1]:
            out = fp[j]
    return out


@njit(cache=True, error_model="numpy", inline="always")
def segment_of(x, xp, guess):
    """The last j with xp[j] <= x (-1: x < xp[0]) on increasing ``xp``, tried first at ``guess``
    (numpy's interp searches so too; the answer does not depend on the guess)."""
    n = len(xp)
    if 0 <= guess < n - 1 and xp[guess] <= x < xp[guess + 1]:
        return guess
    if x < xp[0]:
        return -1
    lo, hi = 0, n  # xp[lo] <= x < xp[hi] (hi = n: past the end)
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True, error_model="numpy")
def cost_to_go_states(X, s_field, yaw_field, field_geo, px, py, s_path, goal_beyond, rates):
    """``lattice.cost_to_go`` of states (N, 5): the path field's arc length and tangent
    (``s_field``, ``yaw_field`` (size, size) on ``field_geo`` = (x_min, y_min, res, size)), the
    guidance path (``px``, ``py``, its arc lengths ``s_path``); ``rates`` = (v_max, omega_max,
    turn_weight)."""
    N = X.shape[0]
    out = np.empty(N)
    x_min, y_min, res, size = field_geo
    top, guess = size - 1, 0
    for n in range(N):
        x, y = X[n, 0], X[n, 1]
        i = min(max(int(np.floor((x - x_min) / res)), 0), top)
        j = min(max(int(np.floor((y - y_min) / res)), 0), top)
        s, tan = s_field[i, j], yaw_field[i, j]
        guess = segment_of(s, s_path, guess)
        r0, r1 = x - _interp_at(s, s_path, px, guess), y - _interp_at(s, s_path, py, guess)
        c, si = math.cos(tan), math.sin(tan)
        along = r0 * c + r1 * si
        d = abs(r1 * c - r0 * si)
        rest = max(s_path[-1] - (s + along), 0.0) + d + goal_beyond
        turn = abs(wrap(X[n, 2] - tan)) / rates[1]
        out[n] = rest / rates[0] + rates[2] * turn
    return out


@njit(cache=True, error_model="numpy")
def lattice_key(x, y, th, v, w, res):
    """``lattice.lattice_keys`` of one state; ``res`` = (xy_res, heading_res, v cell, omega cell)."""
    ix = int(np.rint(x / res[0])) + 4096
    iy = int(np.rint(y / res[0])) + 4096
    it = int(np.rint(wrap(th) / res[1])) + 64
    iv = int(np.rint(v / res[2])) + 64
    iw = int(np.rint(w / res[3])) + 64
    return ((((ix * 8192 + iy) * 128 + it) * 128 + iv) * 128) + iw


@njit(cache=True, error_model="numpy")
def diversity_key(x, y, th, v, w, cell):
    """``lattice.diversity_keys`` of one state; ``cell`` = the diversity square, heading, speed and turn sizes."""
    ix = int(np.floor(x / cell[0])) + 512
    iy = int(np.floor(y / cell[0])) + 512
    it = int(np.floor(wrap(th) / cell[1])) + 64
    iv = int(np.floor(v / cell[2])) + 64
    iw = int(np.floor(w / cell[3])) + 64
    return (((ix * 1024 + iy) * 128 + it) * 128 + iv) * 128 + iw


@njit(cache=True, error_model="numpy")
def _group_ids(keys):
    """Group of each key, numbered in order of first appearance (an open-addressing hash table)."""
    n = len(keys)
    size = 1
    while size < 2 * n:
        size *= 2
    mask = size - 1
    table_key = np.empty(size, dtype=np.int64)
    table_id = np.full(size, -1, dtype=np.int64)
    out = np.empty(n, dtype=np.int64)
    count = 0
    for q in range(n):
        key = keys[q]
        slot = ((key * 2654435761) ^ (key >> 17)) & mask
        while table_id[slot] >= 0 and table_key[slot] != key:
            slot = (slot + 1) & mask
        if table_id[slot] < 0:
            table_key[slot], table_id[slot] = key, count
            count += 1
        out[q] = table_id[slot]
    return out, count


@njit(cache=True, error_model="numpy")
def distinct_states(X, order, res):
    """Of the states (N, 5) in ``order`` (by f, a stable sort), those first of their
    duplicate-lattice cell (:func:`lattice_key`, ``res``), in that order (``np.unique``'s first
    occurrences)."""
    n = len(order)
    keys = np.empty(n, dtype=np.int64)
    for m in range(n):
        i = order[m]
        keys[m] = lattice_key(X[i, 0], X[i, 1], X[i, 2], X[i, 3], X[i, 4], res)
    group, n_groups = _group_ids(keys)
    out = np.empty(n_groups, dtype=np.int64)
    count = 0
    for m in range(n):
        if group[m] == count:  # a group's first member
            out[count] = order[m]
            count += 1
    return out


@njit(cache=True, error_model="numpy")
def round_robin(X, rest, n_take, cell):
    """The first ``n_take`` of the states ``rest`` (indices into X, cheapest first) taken round
    robin over their diversity groups (:func:`diversity_key`, ``cell``): every group's
    cheapest, in order of f, then every group's second, ... (a counting sort by rank)."""
    n = len(rest)
    sq = np.empty(n, dtype=np.int64)
    for q in range(n):
        i = rest[q]
        sq[q] = diversity_key(X[i, 0], X[i, 1], X[i, 2], X[i, 3], X[i, 4], cell)
    group, n_groups = _group_ids(sq)
    seen = np.zeros(n_groups, dtype=np.int64)
    rank = np.empty(n, dtype=np.int64)
    for q in range(n):
        rank[q] = seen[group[q]]
        seen[group[q]] += 1
    start = np.zeros(seen.max() + 2, dtype=np.int64)
    for q in range(n):
        start[rank[q] + 1] += 1
    for r in range(1, len(start)):
        start[r] += start[r - 1]
    out = np.empty(n, dtype=np.int64)
    for q in range(n):
        out[start[rank[q]]] = rest[q]
        start[rank[q]] += 1
    return out[:n_take]


@njit(cache=True, error_model="numpy")
def _column_distances(occ, g, big):
    """Phase one of the exact distance transform: ``g[i, j]`` the distance in cells along i
    from (i, j) to the nearest occupied cell of column j (``big`` where the column has none)."""
    H, W = occ.shape
    for j in range(W):
        g[0, j] = 0 if occ[0, j] else big
    for i in range(1, H):
        for j in range(W):
            g[i, j] = 0 if occ[i, j] else min(g[i - 1, j] + 1, big)
    for i in range(H - 2, -1, -1):
        for j in range(W):
            g[i, j] = min(g[i, j], g[i + 1, j] + 1)


@njit(cache=True, error_model="numpy")
def _row_envelope(gi, d2, s, t):
    """Phase two along one row: ``d2[u]`` = min over v of (u - v)^2 + gi[v]^2 (the lower
    envelope of the parabolas, Meijster, Roerdink and Hesselink 2000, in integers)."""
    W = len(gi)
    q = 0
    s[0], t[0] = 0, 0
    for u in range(1, W):
        gu = gi[u] * gi[u]
        while q >= 0:
            a, b = t[q] - s[q], t[q] - u
            if a * a + gi[s[q]] * gi[s[q]] <= b * b + gu:
                break
            q -= 1
        if q < 0:
            q, s[0] = 0, u
        else:
            v = s[q]
            w = 1 + (u * u - v * v + gu - gi[v] * gi[v]) // (2 * (u - v))
            if w < W:
                q += 1
                s[q], t[q] = u, w
    for u in range(W - 1, -1, -1):
        a = u - s[q]
        d2[u] = a * a + gi[s[q]] * gi[s[q]]
        if u == t[q]:
            q -= 1


@njit(cache=True, error_model="numpy")
def layer_clearance(occupied, resolution):
    """``mppi.layer_clearance``: the distance (m) of every cell centre to the nearest occupied
    cell centre of its own layer, (L, H, W) bool -> (L, H, W), inf in an empty layer. The
    squared distances are exact integers, so each value is sqrt(D) * resolution as
    ``scipy.ndimage.distance_transform_edt`` gives it."""
    L, H, W = occupied.shape
    out = np.full((L, H, W), np.inf)
    big = H + W  # beyond any distance on the grid
    g = np.empty((H, W), dtype=np.int64)
    d2 = np.empty(W, dtype=np.int64)
    s, t = np.empty(W, dtype=np.int64), np.empty(W, dtype=np.int64)
    root = np.empty((H - 1) ** 2 + (W - 1) ** 2 + 1)  # sqrt(D) * resolution of every D on the grid
    for d in range(len(root)):
        root[d] = math.sqrt(float(d)) * resolution
    for k in range(L):
        if not occupied[k].any():
            continue
        _column_distances(occupied[k], g, big)
        for i in range(H):
            _row_envelope(g[i], d2, s, t)
            for j in range(W):
                out[k, i, j] = root[d2[j]]
    return out
