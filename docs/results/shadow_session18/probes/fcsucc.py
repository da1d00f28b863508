"""Realised FC / touching digits of returned grasps vs goag-mj-close success.

python fcsucc.py HAND OBJ1,OBJ2 N [CLOSING_JSON]   (CLOSING_JSON: ClosingConfig fields, e.g. '{"self_contact": 0.005}')"""
import sys, numpy as np, torch
from goag.plan.planner import GraspPlanner
from goag.plan.objects import load_object, resolve_object
from goag.plan.ranking import touching_points
from goag.eval.sim.physics import GraspSimulator
from goag.eval.sim.protocol import GOAG_MJ_CLOSE
hand=sys.argv[1]; objs=sys.argv[2].split(","); n=int(sys.argv[3])
import json
from goag.plan.planner import PlannerConfig
from goag.plan.closing import ClosingConfig
kw=json.loads(sys.argv[4]) if len(sys.argv)>4 else {}
p=GraspPlanner.from_pretrained(hand, PlannerConfig(closing=ClosingConfig(**kw)), device="cpu")
names=p.gripper.link_names
digit={i:(nm[:2] if nm[:2] in ("ff","mf","rf","lf","th") else "palm") for i,nm in enumerate(names)}
allr=[]
for o in objs:
    obj=load_object(resolve_object(o))
    prep=p.prepare(obj)
    g=p.plan(prep,n,seed=0)
    T=torch.as_tensor(g.T_object_palm,dtype=torch.float32); q=torch.as_tensor(g.q,dtype=torch.float32)
    tp=touching_points(p.gripper,obj,T,q)
    fc=p.realised_force_closure(prep,T,tp).numpy()
    links=tp.links.numpy(); near=tp.near.numpy()
    sim=GraspSimulator(p.gripper,obj.mesh,GOAG_MJ_CLOSE)
    ok=np.array([sim.simulate(g.T_object_palm[i],g.q[i]).strict_success for i in range(len(g))])
    th=np.array([any(digit[l]=="th" for l in set(links[b][near[b]].tolist())) for b in range(len(g))])
    nd=np.array([len({digit[l] for l in set(links[b][near[b]].tolist())}) for b in range(len(g))])
    for b in range(len(g)): allr.append((o,fc[b],th[b],nd[b],ok[b]))
    print(f"{o:12s} ok {ok.mean():.2f} realFC {fc.mean():.2f} ok|FC {ok[fc].mean() if fc.any() else float('nan'):.2f} ok|~FC {ok[~fc].mean() if (~fc).any() else float('nan'):.2f} thumb {th.mean():.2f} ok|th {ok[th].mean() if th.any() else float('nan'):.2f} digits {nd.mean():.1f}", flush=True)
a=np.array([(r[1],r[2],r[3],r[4]) for r in allr],dtype=float)
fc,th,nd,ok=a.T
print("ALL ok %.2f realFC %.2f ok|FC %.2f ok|~FC %.2f thumb %.2f ok|th %.2f ok|~th %.2f"%(ok.mean(),fc.mean(),ok[fc>0].mean(),ok[fc==0].mean(),th.mean(),ok[th>0].mean(),ok[th==0].mean()))
