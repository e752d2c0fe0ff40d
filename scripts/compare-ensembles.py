#!/usr/bin/env python3
"""Welch's comparison of two ensembles' means (two `cosim run --seeds` folders).

    scripts/compare-ensembles.py A_FOLDER B_FOLDER [METRIC ...]

For each metric (default: peak_deceleration_g, impact_duration_s,
max_penetration_m, rebound_velocity_m_s), over the completed seeds of each
folder's ensemble.csv: both means with their Student-t 95 % intervals, the
difference B - A with its Welch 95 % interval, Welch's t, its
Welch-Satterthwaite degrees of freedom and the two-sided p-value. The seeds
of the two folders are independent realisations (different beds), so the
comparison is unpaired.
"""
import csv
import math
import sys

DEFAULT_METRICS = [
    "peak_deceleration_g",
    "impact_duration_s",
    "max_penetration_m",
    "rebound_velocity_m_s",
]


def values(folder, metric):
    with open(f"{folder}/ensemble.csv") as f:
        rows = [r for r in csv.DictReader(f) if r["status"] == "completed"]
    return [float(r[metric]) for r in rows]


def incomplete_beta(a, b, x):
    """Regularised incomplete beta I_x(a, b), by its continued fraction."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    if x > (a + 1.0) / (a + b + 2.0):
        return 1.0 - incomplete_beta(b, a, 1.0 - x)
    front = math.exp(
        math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
        + a * math.log(x) + b * math.log(1.0 - x)
    ) / a
    tiny = 1e-300
    c, d = 1.0, 1.0 - (a + b) * x / (a + 1.0)
    d = 1.0 / (d if abs(d) > tiny else tiny)
    result = d
    for m in range(1, 400):
        for numerator in (
            m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1)),
        ):
            d = 1.0 + numerator * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + numerator / c
            c = c if abs(c) > tiny else tiny
            result *= c * d
        if abs(c * d - 1.0) < 1e-15:
            break
    return front * result


def t_two_sided_p(t, df):
    """P(|T| > |t|) for Student's t with df degrees of freedom."""
    return incomplete_beta(0.5 * df, 0.5, df / (df + t * t))


def t_quantile_975(df):
    """The 97.5 % quantile of Student's t, by bisection on the p-value."""
    lo, hi = 0.0, 100.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if t_two_sided_p(mid, df) > 0.05:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def mean_sd(xs):
    n = len(xs)
    m = sum(xs) / n
    sd = math.sqrt(sum((x - m) ** 2 for x in xs) / (n - 1)) if n > 1 else float("nan")
    return m, sd


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    a_dir, b_dir = sys.argv[1], sys.argv[2]
    for metric in sys.argv[3:] or DEFAULT_METRICS:
        a, b = values(a_dir, metric), values(b_dir, metric)
        if len(a) < 2 or len(b) < 2:
            sys.exit(f"{metric}: each ensemble needs two completed seeds ({len(a)}, {len(b)})")
        (ma, sa), (mb, sb) = mean_sd(a), mean_sd(b)
        va, vb = sa * sa / len(a), sb * sb / len(b)
        se = math.sqrt(va + vb)
        df = (va + vb) ** 2 / (va * va / (len(a) - 1) + vb * vb / (len(b) - 1))
        t = (mb - ma) / se
        half = t_quantile_975(df) * se
        ci = lambda m, s, n: t_quantile_975(n - 1) * s / math.sqrt(n) / abs(m) * 100
        print(
            f"{metric}: A {ma:.6g} ± {ci(ma, sa, len(a)):.1f} % (n {len(a)}, sd {sa / abs(ma) * 100:.1f} %), "
            f"B {mb:.6g} ± {ci(mb, sb, len(b)):.1f} % (n {len(b)}, sd {sb / abs(mb) * 100:.1f} %); "
            f"B - A {mb - ma:+.4g} ({(mb / ma - 1) * 100:+.1f} %, 95 % interval {mb - ma - half:+.4g} to {mb - ma + half:+.4g}); "
            f"Welch t {t:+.2f}, df {df:.1f}, p {t_two_sided_p(t, df):.2f}"
        )


if __name__ == "__main__":
    main()
