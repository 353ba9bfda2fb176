"""Is the head build faster, slower, or within noise of the base, from timed rounds of each?

Times are per iteration (lower is better); everything is done on log times, so ratios compose
and a 2x slowdown weighs as much as a 2x speed-up.

Paired rounds (regress.py, interleaved A B / B A): round r gives d_r = ln(head_r / base_r).
  estimate  the median of d_r; speedup = exp(-median) (base time / head time, > 1 is faster);
  interval  a bootstrap percentile interval of that median over the rounds (`level`, 95 %);
  noise     measured from the same rounds: the order alternates (A B, B A, A B, ...), so the last
            run of a round and the first of the next are one build back to back (B B, then A A),
            as close in time as the two runs of a round; their ln ratio is what a round's ratio
            looks like when the code is the same (A against A, B against B). The median of as many of them as
            there are rounds, drawn with random sign, shows how far a median ratio strays on noise
            alone; the threshold is its quantile 1 - (1 - level) / family, where family is the
            number of benchmarks judged together, so that a null comparison of many benchmarks
            stays quiet as a whole (a Bonferroni bound), not only each one.
  verdict   "slower" when the estimate is beyond +threshold and the interval excludes no change;
            "faster" likewise below -threshold; else "within noise".

Unpaired samples (regress.py --baseline: stored rounds against fresh ones): the estimate is the
ratio of the medians, the interval bootstraps each sample, and the noise threshold is the quantile
of that ratio between two samples drawn from both sets of rounds pooled, each centred on its
median. A stored baseline was measured at another time, so a change in the host's load between
then and now is not taken out as the interleaved rounds take it out.
"""

import math
import random
import statistics

SLOWER, FASTER, NOISE = "slower", "faster", "within noise"


class Comparison:
    def __init__(self, base_ms, head_ms, log_ratio, interval, threshold, verdict):
        self.base_ms, self.head_ms = base_ms, head_ms
        self.speedup = math.exp(-log_ratio)  # base time / head time
        # as speedups: the interval's low end comes from the highest log ratio
        self.interval = (math.exp(-interval[1]), math.exp(-interval[0]))
        self.noise = math.exp(threshold) - 1.0  # a speed change smaller than this is noise
        self.verdict = verdict


def _quantile(sorted_values, q):
    k = min(len(sorted_values) - 1, max(0, int(math.ceil(q * len(sorted_values))) - 1))
    return sorted_values[k]


def _judge(estimate, interval, threshold):
    if estimate > threshold and interval[0] > 0.0:
        return SLOWER
    if estimate < -threshold and interval[1] < 0.0:
        return FASTER
    return NOISE


def _check(times, what, minimum):
    if len(times) < minimum:
        raise ValueError(f"{what}: {len(times)} rounds, need at least {minimum}")
    if any(not (t > 0.0 and math.isfinite(t)) for t in times):
        raise ValueError(f"{what}: times must be positive and finite")


def adjacent_same_build(base, head, base_first):
    """ln ratios of the runs of one build that ran back to back: with the order alternating
    (A B, B A, A B, ...) the last run of a round and the first of the next are the same build."""
    same = []
    for r in range(len(base) - 1):
        last = head if base_first[r] else base
        first = base if base_first[r + 1] else head
        if last is first:
            same.append(math.log(last[r + 1] / last[r]))
    return same


def paired(base, head, level=0.95, family=1, resamples=4000, seed=1, base_first=None):
    """Compares interleaved rounds: base[r] and head[r] ran back to back in round r, the base
    first where base_first[r] (default: alternating, base first in round 0)."""
    if len(base) != len(head):
        raise ValueError(f"paired rounds: {len(base)} base times against {len(head)} head times")
    _check(base, "base", 4)
    _check(head, "head", 4)
    rng = random.Random(seed)
    d = [math.log(h / b) for b, h in zip(base, head)]
    estimate = statistics.median(d)
    n = len(d)
    boot = sorted(statistics.median(rng.choices(d, k=n)) for _ in range(resamples))
    alpha = 1.0 - level
    interval = (_quantile(boot, alpha / 2), _quantile(boot, 1 - alpha / 2))
    if base_first is None:
        base_first = [r % 2 == 0 for r in range(n)]
    same = adjacent_same_build(base, head, base_first)
    if len(same) < 3:
        raise ValueError("paired rounds: need at least 3 back-to-back runs of one build (alternate the order)")
    null = sorted(abs(statistics.median(rng.choice((-1.0, 1.0)) * v for v in rng.choices(same, k=n)))
                  for _ in range(resamples))
    threshold = _quantile(null, 1 - alpha / max(family, 1))
    return Comparison(statistics.median(base), statistics.median(head), estimate, interval, threshold,
                      _judge(estimate, interval, threshold))


def unpaired(base, head, level=0.95, family=1, resamples=4000, seed=1):
    """Compares two samples taken at different times (a stored baseline against fresh rounds)."""
    _check(base, "base", 3)
    _check(head, "head", 3)
    rng = random.Random(seed)
    lb, lh = [math.log(t) for t in base], [math.log(t) for t in head]
    mb, mh = statistics.median(lb), statistics.median(lh)
    estimate = mh - mb
    boot = sorted(statistics.median(rng.choices(lh, k=len(lh))) - statistics.median(rng.choices(lb, k=len(lb)))
                  for _ in range(resamples))
    alpha = 1.0 - level
    interval = (_quantile(boot, alpha / 2), _quantile(boot, 1 - alpha / 2))
    pooled = [v - mb for v in lb] + [v - mh for v in lh]
    null = sorted(abs(statistics.median(rng.choices(pooled, k=len(lh))) - statistics.median(rng.choices(pooled, k=len(lb))))
                  for _ in range(resamples))
    threshold = _quantile(null, 1 - alpha / max(family, 1))
    return Comparison(statistics.median(base), statistics.median(head), estimate, interval, threshold,
                      _judge(estimate, interval, threshold))
