import csv, sys, numpy as np, itertools
from scipy.optimize import minimize
A = {(r["object"], r["grasp"]): r for r in csv.DictReader(open("/work/main/docs/results/candidates_session24/oracle_features_goag.csv"))}
B = {(r["object"], r["grasp"]): r for r in csv.DictReader(open("/work/exp/s25/runs/shadow-real80-k1/features3.csv"))}
ks=[k for k in A if k in B]
def fv(v):
    v = float(v) if v not in ("True", "False") else float(v == "True"); return v if np.isfinite(v) else -1.0
names=["opp","balance","links","fc06_m","valid","fc","pen"]+[k for k in B[ks[0]] if k not in ("object","grasp")]
X=np.array([[fv(A[k][n]) if n in A[k] else fv(B[k][n]) for n in names] for k in ks])
X=(X-X.mean(0))/X.std(0)
objs=np.array([k[0] for k in ks]); g=np.array([int(k[1])//4 for k in ks])
sc=np.array([float(A[k]["score"]) for k in ks])
def fit(X,y):
    X=np.c_[X,np.ones(len(X))]
    f=lambda w: np.sum(np.logaddexp(0,X@w)-y*(X@w))+0.5*np.sum(w[:-1]**2)
    return minimize(f,np.zeros(X.shape[1]),method="L-BFGS-B").x
def looo(cols,y):
    picks=[]
    for o in np.unique(objs):
        tr=objs!=o; w=fit(X[tr][:,cols],y[tr]); s=X[~tr][:,cols]@w[:-1]
        yy=y[~tr]; gg=g[~tr]
        for gi in np.unique(gg):
            i=gg==gi
            if i.sum()==4: picks.append(yy[i][s[i].argmax()])
    return 100*np.mean(picks)
y=np.array([A[k]["goag-mj-close"]=="1" for k in ks],float)
res=[]
for combo in [["opp"],["opp","enclosure"],["opp","n_fingers"],["opp","fc06_m"],["opp","balance","enclosure"],["finger_opp","enclosure","imbalance"],["opp","thumb_opp","enclosure","n_fingers"],names]:
    cols=[names.index(c) for c in combo]
    print(combo, round(looo(cols,y),1), "real", round(looo(cols,np.array([A[k]["goag-mj-real"]=="1" for k in ks],float)),1), "v1", round(looo(cols,np.array([A[k]["goag-mj-v1"]=="1" for k in ks],float)),1))
