"""Paired statistics of strategies on the same worlds (``uah_jax/mission/paired.py``):
the signed-rank test against SciPy and hand-worked cases, Holm by hand, the summaries
against NumPy, wins / losses / ties by hand, the table and the JSON round trip."""

import json
import math

import numpy as np
import pytest
from scipy import stats

from uah_jax.mission.paired import (
    DEFAULT_METRICS,
    PairedComparison,
    paired_comparison,
    signed_rank_test,
)
from uah_jax.study.stats import holm

STRATEGIES = ("static", "predict", "replan", "static-replan")


def _scipy(x, y, method):
    return stats.wilcoxon(x, y, zero_method="wilcox", correction=False, method=method)


def _per_world(n, seed=0):
    """Per-world metrics shaped like a flown comparison: exposure mostly zero and
    heavy-tailed, lengths near 200 km, integer replans, positive compute times."""
    rng = np.random.default_rng(seed)
    out = {}
    for k, s in enumerate(STRATEGIES):
        hit = rng.random(n) < 0.4 / (k + 1)
        minutes = np.where(hit, rng.exponential(1.0, n), 0.0)
        out[s] = {"exposure_min": minutes, "exposure_km": minutes * 200 / 60,
                  "length_km": 200 + 5 * k + rng.normal(0, 3, n),
                  "replans": rng.integers(0, 3, n) * (k >= 2),
                  "compute_s": rng.exponential(1 + k, n)}
    return out


# ------------------------------------------------------------------ signed-rank test

@pytest.mark.parametrize("seed", range(40))
def test_exact_matches_scipy_on_untied_samples(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 51))
    x, y = rng.normal(size=n), rng.normal(0.3, 1.0, size=n)
    got = signed_rank_test(x, y)
    want = _scipy(x, y, "exact")
    assert got.method == "exact" and got.n == n and math.isnan(got.z)
    assert got.statistic == pytest.approx(float(want.statistic), abs=1e-10)
    assert got.pvalue == pytest.approx(float(want.pvalue), rel=1e-10, abs=1e-14)


@pytest.mark.parametrize("seed", range(10))
def test_exact_with_zeros_dropped_matches_scipy(seed):
    """Zero differences are dropped before the exact distribution (n = non-zero pairs),
    as SciPy's ``zero_method="wilcox"`` does."""
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(5, 40))
    x = rng.normal(size=n)
    y = x + rng.normal(size=n)
    zero = rng.random(n) < 0.3
    y[zero] = x[zero]
    got = signed_rank_test(x, y)
    want = _scipy(x, y, "exact")
    assert got.n == n - int(zero.sum()) and got.method == "exact"
    assert got.statistic == pytest.approx(float(want.statistic), abs=1e-10)
    assert got.pvalue == pytest.approx(float(want.pvalue), rel=1e-10, abs=1e-14)


@pytest.mark.parametrize("seed", range(30))
def test_ties_and_zeros_use_the_tie_corrected_normal_approximation(seed):
    rng = np.random.default_rng(200 + seed)
    n = int(rng.integers(8, 120))
    x = rng.integers(0, 6, n).astype(float)
    y = rng.integers(0, 6, n).astype(float) + (seed % 3 == 0)
    got = signed_rank_test(x, y)
    want = _scipy(x, y, "asymptotic")
    assert got.method == "approx" and got.n == int(np.sum(x != y))
    assert got.statistic == pytest.approx(float(want.statistic), abs=1e-10)
    assert got.pvalue == pytest.approx(float(want.pvalue), rel=1e-10, abs=1e-300)
    assert -abs(got.z) == pytest.approx(float(want.zstatistic), rel=1e-10, abs=1e-12)


@pytest.mark.parametrize("seed, shift", [(0, 0.0), (1, 0.05), (2, 0.2), (3, 1.0)])
def test_large_samples_use_the_normal_approximation(seed, shift):
    rng = np.random.default_rng(300 + seed)
    x, y = rng.normal(size=1000), rng.normal(shift, 1.0, size=1000)
    got = signed_rank_test(x, y)
    want = _scipy(x, y, "asymptotic")
    assert got.method == "approx" and got.n == 1000
    assert got.statistic == pytest.approx(float(want.statistic), abs=1e-8)
    assert got.pvalue == pytest.approx(float(want.pvalue), rel=1e-10, abs=1e-300)
    assert np.sign(got.z) == np.sign(np.median(x - y))


def test_forced_approx_on_a_small_untied_sample_matches_scipy():
    rng = np.random.default_rng(7)
    x, y = rng.normal(size=15), rng.normal(size=15)
    got = signed_rank_test(x, y, method="approx")
    want = _scipy(x, y, "asymptotic")
    assert got.method == "approx"
    assert got.pvalue == pytest.approx(float(want.pvalue), rel=1e-10)


def test_hand_worked_exact():
    """d = (1, -2, 3): ranks 1, 2, 3, W+ = 4, W- = 2. The 8 sign patterns give W+ in
    {0, 1, 2, 3, 3, 4, 5, 6}: P(W+ >= 4) = 3/8, P(W+ <= 4) = 6/8, so p = 2 * 3/8."""
    r = signed_rank_test([1.0, -2.0, 3.0], [0.0, 0.0, 0.0])
    assert (r.statistic, r.n, r.method) == (2.0, 3, "exact")
    assert r.pvalue == pytest.approx(0.75, abs=1e-15)
    # all four positive: W- = 0, p = 2 / 2**4
    r = signed_rank_test([1.0, 2.0, 3.0, 4.0], np.zeros(4))
    assert (r.statistic, r.pvalue) == (0.0, 0.125)
    # a single pair can never be significant: p = 2 * 1/2
    assert signed_rank_test([1.0], [0.0]).pvalue == 1.0


def test_hand_worked_ties_and_zero():
    """d = (1, -2, 2, 3, 0): the zero is dropped; |d| = 1, 2, 2, 3 get ranks 1, 2.5, 2.5,
    4; W+ = 7.5, W- = 2.5; var = 4*5*9/24 - (2^3 - 2)/48 = 7.375; z = (7.5 - 5)/sqrt(var)."""
    r = signed_rank_test([1.0, -2.0, 2.0, 3.0, 5.0], [0.0, 0.0, 0.0, 0.0, 5.0])
    z = 2.5 / math.sqrt(7.375)
    assert (r.statistic, r.n, r.method) == (2.5, 4, "approx")
    assert r.z == pytest.approx(z, rel=1e-14)
    assert r.pvalue == pytest.approx(math.erfc(z / math.sqrt(2)), rel=1e-14)


def test_no_nonzero_difference_gives_p_one():
    x = np.array([0.0, 1.0, 2.5])
    r = signed_rank_test(x, x)
    assert (r.statistic, r.pvalue, r.n) == (0.0, 1.0, 0)
    # differences inside zero_tol count as zeros
    r = signed_rank_test(x + 1e-9, x, zero_tol=1e-6)
    assert (r.pvalue, r.n) == (1.0, 0)
    assert signed_rank_test(x + 1e-9, x).n == 3


def test_exact_extreme_at_n_50():
    """All 50 differences positive: p = 2 / 2**50 (the DP's counts stay exact)."""
    r = signed_rank_test(np.arange(1.0, 51.0), np.zeros(50))
    assert r.method == "exact"
    assert r.pvalue == pytest.approx(2.0 / 2.0**50, rel=1e-12)
    assert r.pvalue == pytest.approx(float(_scipy(np.arange(1.0, 51.0), np.zeros(50),
                                                  "exact").pvalue), rel=1e-10)


def test_signed_rank_bad_input():
    with pytest.raises(ValueError, match="1-D of one length"):
        signed_rank_test([1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match="finite"):
        signed_rank_test([1.0, np.nan], [1.0, 2.0])
    with pytest.raises(ValueError, match="zero_tol"):
        signed_rank_test([1.0], [2.0], zero_tol=-1.0)
    with pytest.raises(ValueError, match="method"):
        signed_rank_test([1.0], [2.0], method="permutation")
    with pytest.raises(ValueError, match="untied"):
        signed_rank_test([1.0, 2.0, 3.0], [0.0, 0.0, 1.0], method="exact")


# ------------------------------------------------------------------ Holm

def test_holm_hand_worked():
    """p = (0.01, 0.04, 0.03, 0.005), m = 4. Sorted: 0.005*4 = 0.02, 0.01*3 = 0.03,
    0.03*2 = 0.06, 0.04*1 = 0.04 -> running max 0.06; back in the given order."""
    np.testing.assert_allclose(holm([0.01, 0.04, 0.03, 0.005]), [0.03, 0.06, 0.06, 0.02],
                               rtol=1e-14)
    np.testing.assert_allclose(holm([0.5, 0.9]), [1.0, 1.0])


def _holm_by_hand(p):
    p = np.asarray(p, float)
    order = np.argsort(p, kind="stable")
    out = np.empty_like(p)
    best = 0.0
    for rank, i in enumerate(order):
        best = max(best, min(1.0, (len(p) - rank) * p[i]))
        out[i] = best
    return out


def test_holm_family_is_every_distinct_pair_of_one_metric():
    """4 strategies against 2 baselines are 5 distinct pairs (static-predict once, shown
    in both orientations); each metric's p-values are adjusted together."""
    pc = paired_comparison(_per_world(60, seed=3))
    for m in pc.metrics:
        rows = [r for r in pc.tests if r["metric"] == m]
        assert len(rows) == 6
        a, b = pc.comparison("predict", "static", m), pc.comparison("static", "predict", m)
        assert a["p"] == b["p"] and a["p_holm"] == b["p_holm"]
        assert (a["wins"], a["losses"], a["ties"]) == (b["losses"], b["wins"], b["ties"])
        if a["method"] == "approx":
            assert a["z"] == -b["z"]
        family = [r for r in rows if not (r["strategy"] == "static"
                                          and r["baseline"] == "predict")]
        adj = _holm_by_hand([r["p"] for r in family])
        np.testing.assert_allclose([r["p_holm"] for r in family], adj, rtol=1e-14)


# ------------------------------------------------------------------ summaries and counts

def test_summary_against_numpy():
    pw = _per_world(37, seed=1)
    pc = paired_comparison(pw)
    assert pc.metrics == DEFAULT_METRICS and pc.n_worlds == 37
    assert pc.strategies == STRATEGIES and pc.baselines == ("static", "predict")
    for s in STRATEGIES:
        for m in DEFAULT_METRICS:
            a = np.asarray(pw[s][m], float)
            r = pc.summary_row(s, m)
            assert r["n"] == 37
            assert r["mean"] == pytest.approx(a.sum() / a.size, rel=1e-12, abs=1e-15)
            se = math.sqrt(np.sum((a - a.mean())**2) / (a.size - 1) / a.size)
            assert r["se"] == pytest.approx(se, rel=1e-12, abs=1e-15)
            assert r["median"] == pytest.approx(np.sort(a)[18], rel=1e-15)


def test_one_world_has_zero_standard_error():
    pc = paired_comparison({"static": {"length_km": [3.0]}, "replan": {"length_km": [2.0]}})
    assert pc.summary_row("static", "length_km")["se"] == 0.0
    t = pc.comparison("replan", "static", "length_km")
    assert (t["wins"], t["losses"], t["ties"], t["se_diff"], t["p"]) == (1, 0, 0, 0.0, 1.0)


def test_wins_losses_ties_by_hand():
    """predict - static per world: exposure (0, -0.5, 1e-8, 1, 1) with tolerance 1e-6 ->
    1 win, 2 losses, 2 ties; replans (1, 0, -2, 0, 2) with tolerance 0.5 -> 1, 2, 2."""
    pw = {"static": {"exposure_min": [0.0, 1.0, 2.0, 3.0, 0.0], "replans": [0, 1, 2, 0, 1]},
          "predict": {"exposure_min": [0.0, 0.5, 2.0 + 1e-8, 4.0, 1.0],
                      "replans": [1, 1, 0, 0, 3]}}
    pc = paired_comparison(pw)
    assert pc.metrics == ("exposure_min", "replans")
    e = pc.comparison("predict", "static", "exposure_min")
    assert (e["wins"], e["losses"], e["ties"], e["n_nonzero"]) == (1, 2, 2, 3)
    d = np.array([0.0, -0.5, 1e-8, 1.0, 1.0])
    assert e["mean_diff"] == pytest.approx(d.mean(), rel=1e-9)
    assert e["se_diff"] == pytest.approx(d.std(ddof=1) / math.sqrt(5), rel=1e-9)
    # the test drops the ties: |d| = 0.5, 1, 1 -> ranks 1, 2.5, 2.5; W- = 1, W+ = 5
    assert e["statistic"] == 1.0 and e["method"] == "approx"
    assert e["p"] == pytest.approx(float(_scipy([-0.5, 1, 1], [0, 0, 0], "asymptotic").pvalue),
                                   rel=1e-12)
    r = pc.comparison("predict", "static", "replans")
    assert (r["wins"], r["losses"], r["ties"]) == (1, 2, 2)
    # a caller's tolerance overrides the default
    pc = paired_comparison(pw, tie_tol={"exposure_min": 0.0})
    e = pc.comparison("predict", "static", "exposure_min")
    assert (e["wins"], e["losses"], e["ties"]) == (1, 3, 1)
    assert pc.tie_tol == {"exposure_min": 0.0, "replans": 0.5}


def test_a_strategy_always_better_wins_everywhere():
    n = 20
    rng = np.random.default_rng(5)
    static = rng.uniform(1.0, 3.0, n)
    pw = {"static": {"exposure_min": static},
          "predict": {"exposure_min": static * rng.uniform(0.5, 1.5, n)},
          "replan": {"exposure_min": static - rng.uniform(0.1, 0.9, n)}}
    pc = paired_comparison(pw)
    r = pc.comparison("replan", "static", "exposure_min")
    assert (r["wins"], r["losses"], r["ties"]) == (n, 0, 0)
    assert r["statistic"] == 0.0 and r["mean_diff"] < 0
    assert r["p"] == pytest.approx(2.0 / 2.0**n, rel=1e-12)
    assert r["p_holm"] <= 3 * r["p"] and r["p_holm"] < 1e-4


def test_identical_strategies_tie_everywhere():
    pw = _per_world(25, seed=2)
    pw["predict"] = {m: np.array(v, float) for m, v in pw["static"].items()}
    pc = paired_comparison(pw)
    for m in pc.metrics:
        r = pc.comparison("predict", "static", m)
        assert (r["wins"], r["losses"], r["ties"]) == (0, 0, 25)
        assert r["p"] == 1.0 and r["p_holm"] == 1.0 and r["n_nonzero"] == 0


def test_bad_input():
    good = _per_world(6)
    with pytest.raises(ValueError, match="non-empty mapping"):
        paired_comparison({})
    bad = {s: dict(v) for s, v in good.items()}
    bad["replan"]["length_km"] = bad["replan"]["length_km"][:5]
    with pytest.raises(ValueError, match=r"'replan'.*'length_km'.*5 worlds"):
        paired_comparison(bad)
    bad = {s: dict(v) for s, v in good.items()}
    del bad["predict"]["replans"]
    with pytest.raises(ValueError, match="strategy 'predict' has no metric 'replans'"):
        paired_comparison(bad)
    bad = {s: dict(v) for s, v in good.items()}
    bad["static"]["exposure_km"] = np.where(np.arange(6) == 2, np.nan, 1.0)
    with pytest.raises(ValueError, match=r"'static'.*'exposure_km'.*NaN.*\[2\]"):
        paired_comparison(bad)
    with pytest.raises(ValueError, match="no metric 'f1'"):
        paired_comparison(good, metrics=["f1"])
    with pytest.raises(ValueError, match="none of the default metrics"):
        paired_comparison({"static": {"f1": [1.0]}})
    with pytest.raises(ValueError, match=r"`baselines` \['optimal'\]"):
        paired_comparison(good, baselines=["optimal"])
    with pytest.raises(ValueError, match="tie_tol"):
        paired_comparison(good, tie_tol={"replans": -1.0})
    with pytest.raises(ValueError, match="1-D"):
        paired_comparison({"static": {"replans": [[1.0]]}})


# ------------------------------------------------------------------ output

def test_table_lists_every_strategy_and_fits_a_terminal():
    pc = paired_comparison(_per_world(40, seed=4))
    text = pc.table()
    lines = text.splitlines()
    assert "40 worlds" in text and "Wilcoxon signed-rank" in text and "Holm" in text
    assert "paired against static" in text and "paired against predict" in text
    for s in STRATEGIES:
        assert any(line.startswith(s + " ") for line in lines)
    assert max(len(line) for line in lines) < 120
    assert "p=" in text and "±" in text
    only = pc.table(metrics=["exposure_min"])
    assert "exposure (min)" in only and "length (km)" not in only
    with pytest.raises(ValueError, match="metrics"):
        pc.table(metrics=["f1"])


def test_table_width_with_three_digit_counts():
    """1000 worlds, wins / losses / ties all in the hundreds: still under 120 columns."""
    n = 1000
    rng = np.random.default_rng(9)
    base = {m: rng.uniform(1, 2, n) for m in DEFAULT_METRICS}
    step = np.repeat([-1.0, 1.0, 0.0], [333, 333, 334])
    pw = {s: {m: base[m] + k * step * rng.uniform(0.5, 1.0, n) for m in DEFAULT_METRICS}
          for k, s in enumerate(STRATEGIES)}
    text = paired_comparison(pw).table()
    assert "333/333/334" in text
    assert max(len(line) for line in text.splitlines()) < 120


def test_p_formatting():
    n = 2500    # all differences one sign: z = sqrt(0.75 n) > 38, p underflows to 0
    pw = {"static": {"exposure_min": np.full(n, 10.0)},
          "replan": {"exposure_min": np.linspace(0.0, 1.0, n)}}
    pc = paired_comparison(pw)
    assert pc.comparison("replan", "static", "exposure_min")["p_holm"] == 0.0
    assert "p<1e-300" in pc.table()
    pw = {"static": {"exposure_min": np.arange(1.0, 17.0)},
          "replan": {"exposure_min": np.arange(1.0, 17.0) - np.linspace(0.1, 0.9, 16)}}
    assert "16/0/0 p=3e-05" in paired_comparison(pw).table()   # 2 / 2**16


def test_markdown():
    pc = paired_comparison(_per_world(30, seed=6))
    md = pc.markdown()
    assert "| strategy |" in md and "| vs static |" in md and "| vs predict |" in md
    for s in STRATEGIES:
        assert f"| {s} |" in md
    rows = [line for line in md.splitlines() if line.startswith("|")]
    assert len({line.count("|") for line in rows}) == 1   # every row has every column


def test_dict_round_trip_and_json():
    pc = paired_comparison(_per_world(30, seed=8))
    d = pc.to_dict()
    text = json.dumps(d, allow_nan=False)
    assert "NaN" not in text and "null" in text        # the exact tests' z
    back = PairedComparison.from_dict(json.loads(text))
    assert back.to_dict() == d
    assert back.table() == pc.table() and back.markdown() == pc.markdown()
    assert back.strategies == pc.strategies and back.metrics == pc.metrics
    for s in pc.strategies:
        for m in pc.metrics:
            np.testing.assert_array_equal(back.per_world[s][m], pc.per_world[s][m])
            assert back.per_world[s][m].dtype == np.float64
    with pytest.raises(ValueError):
        pc.per_world["static"]["replans"][0] = 5.0     # read-only
