"""Evaluate pick rules on oracle_features_*.csv: groups of K consecutive grasps per object."""
import csv, sys
from collections import defaultdict
f, K = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 4
rows = list(csv.DictReader(open(f)))
protocols = [c for c in rows[0] if c.startswith("goag-mj")]
for r in rows:
    for k in ("score", "opp", "balance", "pen"): r[k] = float(r[k])
    r["links"] = int(r["links"]); r["fc"] = r["fc"] == "True"; r["valid"] = r["valid"] == "True"
groups = defaultdict(list)
for r in rows:
    groups[(r["object"], int(r["grasp"]) // K)].append(r)
groups = {g: v for g, v in groups.items() if len(v) == K}
rules = {
    "first (k=1)": lambda r: -int(r["grasp"]),
    "rank_score": lambda r: r["score"],
    "balance for opp": lambda r: 4 * r["fc"] + 2 * r["valid"] + 0.99 * (1 - min(r["balance"], 1)) + 0.01 * r["links"] / 30,
    "opp+balance": lambda r: 4 * r["fc"] + 2 * r["valid"] + 0.5 * (r["opp"] + 1) / 2 + 0.49 * (1 - min(r["balance"], 1)) + 0.01 * r["links"] / 30,
    "valid, balance, opp (no fc)": lambda r: 2 * r["valid"] + 0.5 * (r["opp"] + 1) / 2 + 0.49 * (1 - min(r["balance"], 1)),
    "opp only": lambda r: r["opp"],
    "links only": lambda r: r["links"],
}
print(f"{len(groups)} groups of {K}")
for p in protocols:
    print(p)
    base = sum(r[p] == "1" for r in rows) / len(rows)
    print(f"  all candidates {100*base:.1f}")
    orc = sum(any(r[p] == "1" for r in v) for v in groups.values()) / len(groups)
    for name, key in rules.items():
        s = sum(max(v, key=key)[p] == "1" for v in groups.values()) / len(groups)
        print(f"  {name:30s} {100*s:.1f}")
    print(f"  {'oracle (any holds)':30s} {100*orc:.1f}")
# bins
p = "goag-mj-close" if "goag-mj-close" in protocols else protocols[0]
print("success by opp bin,", p)
for lo, hi in [(-1.01, -0.99), (-0.99, 0), (0, 0.5), (0.5, 0.8), (0.8, 0.95), (0.95, 1.01)]:
    s = [r[p] == "1" for r in rows if lo <= r["opp"] < hi]
    print(f"  opp [{lo:.2f},{hi:.2f}) n={len(s):4d} {100*sum(s)/max(len(s),1):.1f}")
print("success by balance bin,", p)
for lo, hi in [(0, 0.05), (0.05, 0.2), (0.2, 0.5), (0.5, 0.9), (0.9, 1.01)]:
    s = [r[p] == "1" for r in rows if lo <= r["balance"] < hi]
    print(f"  bal [{lo:.2f},{hi:.2f}) n={len(s):4d} {100*sum(s)/max(len(s),1):.1f}")
for k in ("fc", "valid"):
    for val in (True, False):
        s = [r[p] == "1" for r in rows if r[k] == val]
        print(f"  {k}={val} n={len(s)} {100*sum(s)/max(len(s),1):.1f}")
