"""The CI main-effect test's criteria on every pair of an experiment's seeds.

Usage (Python 3 standard library only), after
    sef experiment configs/checks/main-effect-heldout.toml --out DIR:
    python3 scripts/main_effect_check.py DIR

For each pair of seeds, as `sharing_beats_independent_learners_on_the_five_rooms` does for
seeds 1 and 2: the pair's mean redundant steps over iterations 451-500 for oracle and Z must
be 5 steps below independent learners' and at most 0.6 of it, and every method must end
below 0.75 of its first 10 iterations.
"""
import itertools, statistics as st, sys

from reproduction_tables import avg, load

runs = {}
for d, tasks in load(sys.argv[1]).items():
    method, e, seed = d.rsplit('-', 2)
    runs[(method, int(seed[1:]))] = avg(tasks)
seeds = sorted({s for _, s in runs})
end = lambda m, s: st.mean(runs[(m, s)][450:500])
first = lambda m, s: st.mean(runs[(m, s)][:10])
passed, total, worst = 0, 0, {}
for a, b in itertools.combinations(seeds, 2):
    total += 1
    ind = (end('independent', a) + end('independent', b)) / 2
    ok = True
    for m in ('oracle', 'z'):
        v = (end(m, a) + end(m, b)) / 2
        ok &= v <= ind - 5 and v <= 0.6 * ind
        gap, ratio = ind - v, v / ind
        w = worst.setdefault(m, [float('inf'), 0.0])
        w[0], w[1] = min(w[0], gap), max(w[1], ratio)
    for m in ('independent', 'compound', 'oracle', 'z'):
        ok &= (end(m, a) + end(m, b)) / 2 < 0.75 * (first(m, a) + first(m, b)) / 2
    passed += ok
print(f"seeds {seeds[0]}-{seeds[-1]}: {passed} of {total} seed pairs pass the test's criteria")
for m, (gap, ratio) in worst.items():
    print(f"  {m}: at least {gap:.1f} steps below independent learners, at most {ratio:.2f} of them, over every pair")
