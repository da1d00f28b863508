import csv, sys, numpy as np
from scipy.optimize import minimize
run = sys.argv[1]
A = {(r["object"], r["grasp"]): r for r in csv.DictReader(open("/work/main/docs/results/candidates_session24/oracle_features_goag.csv"))}
B = {(r["object"], r["grasp"]): r for r in csv.DictReader(open(f"{run}/features3.csv"))}
keys = [k for k in next(iter(B.values())) if k not in ("object", "grasp")]
rows = [(k, A[k], B[k]) for k in A if k in B]
def fv(v):
    v = float(v) if v not in ("True", "False") else float(v == "True"); return v if np.isfinite(v) else -1.0
objs = np.array([k[0] for k, _, _ in rows]); g = np.array([int(k[1]) // 4 for k, _, _ in rows])
sc = np.array([float(a["score"]) for _, a, _ in rows])
F = {k: np.array([fv(b[k]) for _, _, b in rows]) for k in keys}
for k in ("opp", "balance", "links", "fc06_m", "pen", "valid", "fc"): F[k] = np.array([fv(a[k]) for _, a, _ in rows])
def pick(s, y):
    out = []
    for o in np.unique(objs):
        for gi in np.unique(g[objs == o]):
            i = (objs == o) & (g == gi)
            if i.sum() == 4: out.append(y[i][s[i].argmax()])
    return 100 * np.mean(out)
for P in ["goag-mj-close", "goag-mj-real", "goag-mj-v1"]:
    y = np.array([a[P] == "1" for _, a, _ in rows], float)
    print(P, f"rank_score {pick(sc + 1e-6*np.arange(len(sc))*0, y):.1f}")
    for k, v in F.items():
        c = np.corrcoef(v, y)[0, 1]
        print(f"  {k:12s} corr {c:+.3f}  pick(+) {pick(v + 1e-9*np.random.rand(len(v)), y):.1f} pick(-) {pick(-v + 1e-9*np.random.rand(len(v)), y):.1f}")
