import csv, sys
for run in sys.argv[1:]:
    rows = [r for r in csv.DictReader(open(f"{run}/grasps.csv")) if r["protocol"] == "goag-mj-close"]
    out = []
    for v in ("goag", "random"):
        rs = [r for r in rows if r["variant"] == v]
        c = sum(float(r["initial_self_penetration_m"] or 0) > 0.002 for r in rs)
        out.append(f"{v} {c}/{len(rs)}")
    print(run.split("/")[-1], *out)
