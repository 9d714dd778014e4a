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
