"""The tables of docs/reproduction.md, from the reference experiments' run folders.

Usage (from the repository root, Python 3 standard library only):
    python3 scripts/reproduction_tables.py artifacts/reference > tables.md

Reads each run's curves.csv (and the Z runs' zmaps.csv, and each report's z_agreement.csv)
under artifacts/reference/{env1-gated,env2-five-rooms,env3-open}, the same under the
authors' code profile (`<env>-authors-code`, where present) and the ablation folders;
95% intervals are percentile bootstraps over the 10 seeds (10,000 resamples, fixed seeds),
differences paired by seed.
"""
import csv, os, random, sys, statistics as st
from collections import defaultdict


def boot(xs, seed=0, n=10000):
    rng = random.Random(seed)
    m = st.mean(xs)
    if len(xs) < 2: return (m, m, m)
    ms = sorted(st.mean(rng.choices(xs, k=len(xs))) for _ in range(n))
    return (m, ms[int(0.025 * (n - 1))], ms[int(0.975 * (n - 1))])

def fmt(e, d=2): return f"{e[0]:.{d}f} [{e[1]:.{d}f}, {e[2]:.{d}f}]"

def load(folder, column='redundant_steps'):
    runs = {}
    for d in sorted(os.listdir(folder)):
        p = os.path.join(folder, d, 'curves.csv')
        if not os.path.isfile(p): continue
        per = defaultdict(dict)
        for r in csv.DictReader(open(p)):
            per[int(r['task'])][int(r['iteration'])] = float(r[column])
        tasks = [ [per[k][i] for i in sorted(per[k])] for k in sorted(per)]
        runs[d] = tasks
    return runs

def avg(tasks): return [st.mean(col) for col in zip(*tasks)]
def auc(tasks): return st.mean(avg(tasks))
def final(tasks): return st.mean(avg(tasks)[-10:])
def name(m, e, s, v=None): return f"{m}-{v}-e{e}-s{s}" if v else f"{m}-e{e}-s{s}"

SEEDS = range(1, 11)

def main(ROOT):
    # The paper's settings and, where its runs are there, the authors' code profile.
    envs = [(env + profile, n) for env, n in [('env1-gated', 2), ('env2-five-rooms', 4), ('env3-open', 4)]
            for profile in ('', '-authors-code') if os.path.isdir(os.path.join(ROOT, env + profile))]
    RUNS = {env: load(os.path.join(ROOT, env)) for env, _ in envs}
    out = []
    def p(*a): out.append(' '.join(str(x) for x in a))

    def grid():
        """(environment, its number of tasks, E, its runs) for every row of the per-E tables."""
        for env, n in envs:
            for e in (8, 16, 24):
                yield env, n, e, RUNS[env]

    p("### C1, C4: independent learners' redundant steps minus SEF's, per E (mean over iterations 1-1000; paired by seed, 95% bootstrap CI)\n")
    p("| environment | E | independent AUC | oracle AUC | z AUC | independent − oracle | independent − z |")
    p("|---|---|---|---|---|---|---|")
    for env, n, e, runs in grid():
        a = {m: [auc(runs[name(m, e, s)]) for s in SEEDS] for m in ('independent', 'oracle', 'z')}
        d_o = [x - y for x, y in zip(a['independent'], a['oracle'])]
        d_z = [x - y for x, y in zip(a['independent'], a['z'])]
        p(f"| {env} | {e} | {fmt(boot(a['independent']))} | {fmt(boot(a['oracle']))} | {fmt(boot(a['z']))} | {fmt(boot(d_o, 1))} | {fmt(boot(d_z, 2))} |")
    p("")
    p("### Final redundant steps (mean over iterations 991-1000, 95% bootstrap CI over 10 seeds)\n")
    p("| environment | E | independent | compound | oracle | z |")
    p("|---|---|---|---|---|---|")
    for env, n, e, runs in grid():
        cells = [fmt(boot([final(runs[name(m, e, s)]) for s in SEEDS])) for m in ('independent', 'compound', 'oracle', 'z')]
        p(f"| {env} | {e} | " + " | ".join(cells) + " |")
    p("")
    p("### Mean return over tasks at iterations 500 and 1000 (each the mean of iterations 491-500 and 991-1000), 95% bootstrap CI over 10 seeds\n")
    p("| environment | E | iteration | independent | compound | oracle | z |")
    p("|---|---|---|---|---|---|---|")
    RETURNS = {env: load(os.path.join(ROOT, env), 'return') for env, _ in envs}
    for env, n, e, _ in grid():
        for it in (500, 1000):
            cells = [fmt(boot([st.mean(avg(RETURNS[env][name(m, e, s)])[it - 10:it]) for s in SEEDS]), 3)
                     for m in ('independent', 'compound', 'oracle', 'z')]
            p(f"| {env} | {e} | {it} | " + " | ".join(cells) + " |")
    # The authors' logged runs of environment 2 (one run per method and E; no compound).
    logs = defaultdict(list)
    for r in csv.DictReader(l for l in open(os.path.join(ROOT, '..', '..', 'configs', 'checks', 'authors-logs-map2.csv')) if not l.startswith('#')):
        logs[(r['method'], int(r['rollouts']))].append(float(r['return']))
    for e in (8, 16, 24):
        for it in (500, 1000):
            cells = [f"{st.mean(logs[(m, e)][it - 10:it]):.3f}" if (m, e) in logs else "-" for m in ('independent', 'compound', 'oracle', 'z')]
            p(f"| the authors' logged runs (environment 2, one run each) | {e} | {it} | " + " | ".join(cells) + " |")
    p("")
    p("### C2: tasks stuck at the end (a task's mean redundant steps over iterations 991-1000 above 10), out of 10 seeds × tasks\n")
    p("| environment | E | independent | compound | oracle | z |")
    p("|---|---|---|---|---|---|")
    for env, n, e, runs in grid():
        cells = []
        for m in ('independent', 'compound', 'oracle', 'z'):
            stuck = sum(1 for s in SEEDS for t in runs[name(m, e, s)] if st.mean(t[-10:]) > 10)
            cells.append(f"{stuck}/{10 * n}")
        p(f"| {env} | {e} | " + " | ".join(cells) + " |")
    p("")
    p("### C3: Z against oracle sharing (z − oracle, paired by seed, 95% CI), and the share of oracle's gain over independent learners that Z keeps\n")
    p("| environment | E | AUC: z − oracle | final: z − oracle | (indep. − z) / (indep. − oracle), AUC |")
    p("|---|---|---|---|---|")
    for env, n, e, runs in grid():
        az = [auc(runs[name('z', e, s)]) for s in SEEDS]; ao = [auc(runs[name('oracle', e, s)]) for s in SEEDS]
        ai = [auc(runs[name('independent', e, s)]) for s in SEEDS]
        fz = [final(runs[name('z', e, s)]) for s in SEEDS]; fo = [final(runs[name('oracle', e, s)]) for s in SEEDS]
        # A share of the oracle's gain means nothing where the oracle gains nothing.
        gain = st.mean(ai) - st.mean(ao)
        kept = f"{(st.mean(ai) - st.mean(az)) / gain:.0%}" if gain > 0 else "n/a"
        p(f"| {env} | {e} | {fmt(boot([x - y for x, y in zip(az, ao)], 3))} | {fmt(boot([x - y for x, y in zip(fz, fo)], 4))} | {kept} |")
    p("")
    p("### C5: Z's precision and recall against the oracle (Z(share | s) > 0.5 on every free cell), E = 16, mean over 10 seeds [95% CI]; `base` = the oracle's share of cells (a Z sharing everywhere has that precision)\n")
    p("| environment | pair | iteration | precision | base | recall |")
    p("|---|---|---|---|---|---|")
    for env, n in envs:
        f = os.path.join(ROOT, env, 'z_agreement.csv')
        for r in csv.DictReader(open(f)):
            if r['rollouts'] == '16' and r['iteration'] in ('1', '300', '1000'):
                pr = (float(r['precision']), float(r['precision_lo']), float(r['precision_hi'])) if r['precision'] else None
                rc = (float(r['recall']), float(r['recall_lo']), float(r['recall_hi'])) if r['recall'] else None
                p(f"| {env} | ({r['task_i']}, {r['task_j']}) | {r['iteration']} | {fmt(pr) if pr else '-'} | {float(r['oracle_share']):.2f} | {fmt(rc) if rc else '-'} |")
    p("")
    abls = [('ablation-zc', ['z'], 'zc03', ['zc01']), ('ablation-variant', ['oracle', 'z'], 'c09', ['head']),
            ('ablation-z-advantage', ['z'], 'sum', ['mean']), ('ablation-hidden', ['independent', 'oracle', 'z'], 'h256x256', ['h256']),
            ('ablation-starts', ['independent', 'oracle', 'z'], 'seeded', ['table']),
            ('ablation-hidden-variant', ['oracle', 'z'], 'h256x256-c09', ['h256x256-head', 'h256-c09', 'h256-head'])]
    p("### Ablations (environment 2, E = 8, 16, 24, 10 seeds; against the default; differences paired by seed, 95% CI)\n")
    p("| ablation | E | method | AUC, default | AUC, other | AUC: other − default | final: other − default |")
    p("|---|---|---|---|---|---|---|")
    ABL = {}
    for exp, methods, dflt, others in abls:
        folder = os.path.join(ROOT, exp)
        if not os.path.isdir(folder): continue
        runs = ABL[exp] = load(folder)
        want = [name(m, e, s, v) for e in (8, 16, 24) for m in methods for v in [dflt] + others for s in SEEDS]
        if any(w not in runs for w in want):  # the ablations' runs are not committed: regenerate them first
            p(f"| {exp.removeprefix('ablation-')} | | (runs missing in {folder}) | | | | |")
            ABL.pop(exp)
            continue
        for e in (8, 16, 24):
            for m in methods:
                for other in others:
                    ad = [auc(runs[name(m, e, s, dflt)]) for s in SEEDS]; ao = [auc(runs[name(m, e, s, other)]) for s in SEEDS]
                    fd = [final(runs[name(m, e, s, dflt)]) for s in SEEDS]; fo = [final(runs[name(m, e, s, other)]) for s in SEEDS]
                    p(f"| {exp.removeprefix('ablation-')}: {dflt} vs {other} | {e} | {m} | {fmt(boot(ad))} | {fmt(boot(ao))} | {fmt(boot([y - x for x, y in zip(ad, ao)], 5))} | {fmt(boot([y - x for x, y in zip(fd, fo)], 6))} |")
    if 'ablation-hidden-variant' in ABL:
        runs = ABL['ablation-hidden-variant']
        p("")
        p("### Hidden layers × policy-batch rule (environment 2): the HEAD rule's effect on AUC (head − c09, paired by seed) with one hidden layer and with two, and their difference (the interaction), 95% CI\n")
        p("| E | method | head − c09, [256] | head − c09, [256, 256] | interaction: [256] − [256, 256] | AUC, [256] + head | AUC, [256, 256] + c09 (default) |")
        p("|---|---|---|---|---|---|---|")
        for e in (8, 16, 24):
            for m in ('oracle', 'z'):
                a = lambda v: [auc(runs[name(m, e, s, v)]) for s in SEEDS]
                one = [y - x for x, y in zip(a('h256-c09'), a('h256-head'))]
                two = [y - x for x, y in zip(a('h256x256-c09'), a('h256x256-head'))]
                p(f"| {e} | {m} | {fmt(boot(one, 7))} | {fmt(boot(two, 8))} | {fmt(boot([x - y for x, y in zip(one, two)], 9))} | {fmt(boot(a('h256-head')))} | {fmt(boot(a('h256x256-c09')))} |")

    def zshare_fraction(folder, e, it):
        res = defaultdict(list)
        for s in SEEDS:
            cnt = defaultdict(lambda: [0, 0])
            for r in csv.DictReader(open(os.path.join(folder, name('z', e, s), 'zmaps.csv'))):
                if int(r['iteration']) == it:
                    c = cnt[(int(r['task_i']), int(r['task_j']))]
                    c[0] += float(r['z_share']) > 0.5; c[1] += 1
            for k, (a, b) in cnt.items(): res[k].append(a / b)
        return res
    p('')
    p("### C5: the fraction of free cells where Z(share | s) > 0.5, per pair, E = 16, mean over 10 seeds [95% CI]\n")
    p("| environment | pair | iteration 1 | iteration 500 | iteration 1000 |")
    p("|---|---|---|---|---|")
    for env, n in envs:
        f = os.path.join(ROOT, env)
        by = {it: zshare_fraction(f, 16, it) for it in (1, 500, 1000)}
        for k in sorted(by[1]):
            p(f"| {env} | {k} | " + " | ".join(fmt(boot(by[it][k], 9)) for it in (1, 500, 1000)) + " |")
    print('\n'.join(out))

if __name__ == '__main__':
    main(sys.argv[1])  # artifacts/reference
