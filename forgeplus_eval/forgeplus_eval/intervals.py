"""Confidence intervals of the rates a sweep measures (success, breakage, timeouts per cell).

A cell's rate is a binomial proportion of a few episodes (2 to 256), often 0 or 1, where
the normal ("Wald") interval collapses to a point; the Wilson score interval stays inside
[0, 1] and keeps its width at the ends, so the report draws and prints it.
"""
from __future__ import annotations

import math

__all__ = ["wilson_interval"]


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval (lower, upper) of ``k`` successes in ``n`` trials.

    ``z``: the standard normal quantile of the two-sided level (1.96: 95 %). With no trials
    the rate is unknown: (0, 1)."""
    if n < 0 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if z <= 0:
        raise ValueError(f"z must be positive, got {z}")
    if n == 0:
        return 0.0, 1.0
    # Wilson 1927 (J. Am. Stat. Assoc. 22:209-212): the roots in p of (p_hat - p)^2 = z^2 p (1 - p) / n,
    # centre (p_hat + z^2 / 2n) / (1 + z^2 / n), half-width z / (1 + z^2 / n) sqrt(p_hat (1 - p_hat) / n + z^2 / 4n^2)
    p_hat = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p_hat + z2 / (2 * n)) / denom
    half = z / denom * math.sqrt(p_hat * (1.0 - p_hat) / n + z2 / (4 * n * n))
    lower = 0.0 if k == 0 else max(0.0, centre - half)  # exact at the ends (the roundoff would leave 1e-17)
    upper = 1.0 if k == n else min(1.0, centre + half)
    return lower, upper
