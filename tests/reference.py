"""Independent NumPy reference of the path cost, written from the paper's equations with
plain loops over waypoints, threats and segments (float64). Shares no helper with the
library: its own bilinear sampler, its own decoding, angles by arccos, distances by
hypot, exponent by ``**``.
"""

from __future__ import annotations

import math

import numpy as np

KINDS = ("radar", "missile", "gun")


def bilinear_ref(h: np.ndarray, cell: float, x0: float, y0: float, x: float, y: float) -> float:
    rows, cols = h.shape
    u = min(max((x - x0) / cell, 0.0), cols - 1.0)
    v = min(max((y - y0) / cell, 0.0), rows - 1.0)
    j = min(int(math.floor(u)), cols - 2)
    i = min(int(math.floor(v)), rows - 2)
    a, b = u - j, v - i
    return float((1 - a) * (1 - b) * h[i, j] + a * (1 - b) * h[i, j + 1]
                 + (1 - a) * b * h[i + 1, j] + a * b * h[i + 1, j + 1])


def ref_terms(scenario, E, n: int, segment_samples: int, threats=None, start=None):
    """f1..g3 for one path; ``threats`` = list of (kind, x, y, radius, height) (default:
    the scenario's threats standing at their initial positions)."""
    E = np.asarray(E, np.float64)
    cost, uah = scenario.cost, scenario.uah
    h = np.asarray(scenario.heights(), np.float64)
    cell, x0, y0 = scenario.cell_km, scenario.bounds[0], scenario.bounds[2]

    def height(x, y):
        return bilinear_ref(h, cell, x0, y0, x, y)

    if threats is None:
        threats = [(t.kind, t.x, t.y, t.radius_km, height(t.x, t.y)) for t in scenario.threats]
    S = np.asarray(scenario.start if start is None else start, np.float64)
    T = np.asarray(scenario.target, np.float64)
    wps = [S]
    for k in range(1, n + 1):
        wps.append(np.array([S[0] + k * (T[0] - S[0]) / (n + 1), E[k - 1], E[n + k - 1]]))
    wps.append(T)

    def seglen(a, b):
        return math.sqrt((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2 + ((b[2] - a[2]) / 1000) ** 2)

    f1 = sum(seglen(wps[k], wps[k + 1]) for k in range(n + 1))

    d_min = 0.5 * cell if cost.d_min_km is None else cost.d_min_km
    cvs = {"radar": cost.cv_radar, "missile": cost.cv_missile, "gun": cost.cv_gun}

    def threat_cost(p):
        total = 0.0
        for kind, tx, ty, radius, th in threats:
            cv = cvs[kind]
            db = max(math.hypot(p[0] - tx, p[1] - ty), d_min)
            if db > radius:
                total += cv / db
            elif kind == "radar":
                total += cv + cv / (1 + cost.kappa1 * (db**2 / cost.rcs) ** cost.kappa2)
            elif kind == "missile":
                do = math.sqrt(db**2 + ((p[2] - th) / 1000) ** 2)
                total += cv + cv * radius**4 / (do**4 + radius**4)
            else:
                total += cv * (1 + 1 / db)
        return total

    def collision(p):
        return cost.lambda_collision if p[2] < height(p[0], p[1]) + uah.h_safe else 0.0

    f2 = sum(threat_cost(wps[k]) for k in range(1, n + 1))
    g3 = sum(collision(wps[k]) for k in range(1, n + 1))
    m = segment_samples
    for k in range(n + 1):
        a, b = wps[k], wps[k + 1]
        for s in range(1, m + 1):
            p = a + (s / (m + 1)) * (b - a)
            f2 += threat_cost(p) / m
            g3 += collision(p) / m

    f3 = 0.0
    for k in range(1, n + 1):
        p = wps[k]
        ht = height(p[0], p[1])
        f3 += uah.h_con if p[2] - ht - uah.h_safe <= uah.h_con else p[2] - ht

    v = uah.speed_kmh / 3.6
    cap = math.pi if uah.max_turn_deg is None else math.radians(uah.max_turn_deg)
    g1 = 0.0
    for k in range(1, n + 1):
        a = wps[k][:2] - wps[k - 1][:2]
        b = wps[k + 1][:2] - wps[k][:2]
        cosphi = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
        phi = math.acos(min(1.0, max(-1.0, cosphi)))
        phi_max = min(9.81 * uah.n_max / v**2 * np.linalg.norm(a) * 1000.0, cap)
        if abs(phi) > phi_max:
            g1 += cost.lambda_yaw
    g2 = 0.0
    for k in range(1, n + 2):
        a, b = wps[k - 1], wps[k]
        alpha = ((b[2] - a[2]) / 1000) / math.hypot(b[0] - a[0], b[1] - a[1])
        if abs(alpha) > math.tan(math.radians(uah.max_pitch_deg)):
            g2 += cost.lambda_pitch
    return dict(f1=f1, f2=f2, f3=f3, g1=g1, g2=g2, g3=g3)


def ref_total(scenario, terms) -> float:
    c = scenario.cost
    return (c.w1 * terms["f1"] + c.w2 * terms["f2"] + c.w3 * terms["f3"]
            + terms["g1"] + terms["g2"] + terms["g3"])


# --- Whole-path dense reference -----------------------------------------------------


def ref_waypoints(scenario_start, scenario_target, E, n: int) -> np.ndarray:
    """``[n+2, 3]`` S, p_1..p_n, T of eq. 1 (x of p_k at k/(n+1) of the way), float64."""
    E = np.asarray(E, np.float64)
    S = np.asarray(scenario_start, np.float64)
    T = np.asarray(scenario_target, np.float64)
    wps = [S]
    for k in range(1, n + 1):
        wps.append(np.array([S[0] + k * (T[0] - S[0]) / (n + 1), E[k - 1], E[n + k - 1]]))
    wps.append(T)
    return np.stack(wps)


def _bilinear_many(h, cell, x0, y0, x, y):
    return np.array([bilinear_ref(h, cell, x0, y0, float(a), float(b)) for a, b in zip(x, y)])


def ref_point_polygon_distance(rings, x: float, y: float) -> float:
    """Distance (km) from a point to a polygon given as closed rings (0 inside, even-odd)."""
    inside = False
    best = math.inf
    for ring in rings:
        r = np.asarray(ring, np.float64)
        for (ax, ay), (bx, by) in zip(r[:-1], r[1:]):
            if (ay > y) != (by > y) and x < ax + (y - ay) * (bx - ax) / (by - ay):
                inside = not inside
            ex, ey = bx - ax, by - ay
            l2 = ex * ex + ey * ey
            s = 0.0 if l2 == 0 else min(max(((x - ax) * ex + (y - ay) * ey) / l2, 0.0), 1.0)
            best = min(best, math.hypot(x - ax - s * ex, y - ay - s * ey))
    return 0.0 if inside else best


def ref_grid_distance(table, t0, dt, x0, y0, cell, x: float, y: float, t: float):
    """``[K]`` distances of a ``[H, W, S, K, 2]`` forecast table at one point: bilinear
    in space, linear in time, clamped at the border and at the first and last slice."""
    n_s = table.shape[2]
    u = min(max((t - t0) / dt, 0.0), n_s - 1.0)
    s0 = min(int(math.floor(u)), max(n_s - 2, 0))
    fs = u - s0
    out = []
    for k in range(table.shape[3]):
        a = table[:, :, s0, k, 0].astype(np.float64)
        v = bilinear_ref(a, cell, x0, y0, x, y)
        if n_s > 1:
            b = table[:, :, s0 + 1, k, 0].astype(np.float64)
            v = (1 - fs) * v + fs * bilinear_ref(b, cell, x0, y0, x, y)
        out.append(v)
    return np.array(out)


def ref_dense_check(heights, cell, x0, y0, wps, h_safe, speed_kmh, t0, distance=None,
                    radius=(), step_km=None):
    """The whole flown path checked densely, independently of the library.

    Every segment of the waypoints ``wps [n+2, 3]`` is walked in equal steps of at most
    ``step_km`` (default half a terrain cell), ends included; each point is timed at the
    constant speed from ``t0`` at S. Terrain: the bilinear height (:func:`bilinear_ref`);
    the first segment may start, and the last end, as far below H_safe as S and T are,
    the allowance shrinking linearly. Threats: ``distance(x, y, t) -> [K]`` km.

    Returns:
        dict with ``clearance [n+1]`` (smallest z - H - H_safe - allowance per segment,
        m), ``closest [K]`` (smallest distance - R_max, km; empty without threats),
        ``safe`` (bool: clearance >= -1 cm everywhere and every distance > R_max).
    """
    heights = np.asarray(heights, np.float64)
    wps = np.asarray(wps, np.float64)
    step = 0.5 * cell if step_km is None else step_km
    radius = np.asarray(radius, np.float64)
    h_s = bilinear_ref(heights, cell, x0, y0, wps[0, 0], wps[0, 1])
    h_t = bilinear_ref(heights, cell, x0, y0, wps[-1, 0], wps[-1, 1])
    short_s = min(wps[0, 2] - h_s - h_safe, 0.0)
    short_t = min(wps[-1, 2] - h_t - h_safe, 0.0)
    n1 = len(wps) - 1
    clearance = np.zeros(n1)
    closest = np.full(radius.shape, math.inf)
    t = t0
    for k in range(n1):
        a, b = wps[k], wps[k + 1]
        length = math.sqrt((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2 + ((b[2] - a[2]) / 1e3) ** 2)
        steps = max(1, math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / step))
        s = np.linspace(0.0, 1.0, steps + 1)
        x, y, z = a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]), a[2] + s * (b[2] - a[2])
        floor = np.zeros_like(s)
        if k == 0:
            floor += (1 - s) * short_s
        if k == n1 - 1:
            floor += s * short_t
        above = z - _bilinear_many(heights, cell, x0, y0, x, y) - h_safe - floor
        clearance[k] = above.min()
        if distance is not None and radius.size:
            for xi, yi, si in zip(x, y, s):
                d = np.asarray(distance(xi, yi, t + si * length / speed_kmh))
                closest = np.minimum(closest, d - radius)
        t += length / speed_kmh
    safe = bool(clearance.min() >= -1e-2) and bool(np.all(closest > 0))
    return {"clearance": clearance, "closest": closest, "safe": safe}
