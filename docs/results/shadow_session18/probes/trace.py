import sys, numpy as np, torch
from goag.plan.planner import GraspPlanner, PlannerConfig
from goag.plan.objects import load_object, resolve_object
from goag.plan.closing import link_distances, close_hand, ClosingConfig
p=GraspPlanner.from_pretrained("shadow", PlannerConfig(candidates=1, closing=None), device="cpu")
g_=p.gripper; names=g_.link_names; J=list(g_.joint_names)
obj=load_object(resolve_object(sys.argv[1])); prep=p.prepare(obj)
gr=p.plan(prep,12,seed=0)
T=torch.as_tensor(gr.T_object_palm,dtype=torch.float32); q0=torch.as_tensor(gr.q,dtype=torch.float32)
ch=close_hand(g_,obj,T,q0,ClosingConfig())
d0=link_distances(g_,obj,T,q0).numpy(); d1=link_distances(g_,obj,T,ch.q).numpy()
pairs=g_.collision_pairs
pen0=g_.pair_penetration(q0,pairs).numpy(); pen1=g_.pair_penetration(ch.q,pairs).numpy()
dig=lambda nm: nm[:2] if nm[:2] in ("ff","mf","rf","lf","th") else "palm"
for b in range(12):
    row=[]
    for dg in ["ff","mf","rf","lf","th"]:
        li=[i for i,nm in enumerate(names) if dig(nm)==dg]
        row.append(f"{dg} {1000*d0[b,li].min():5.1f}->{1000*d1[b,li].min():5.1f}")
    top=np.argsort(-pen1[b])[:2]
    sc=", ".join(f"{names[pairs[k][0]]}-{names[pairs[k][1]]} {1000*pen0[b,k]:.1f}->{1000*pen1[b,k]:.1f}" for k in top if pen1[b,k]>0)
    mf=[J.index(x) for x in ("MFJ3","MFJ2","RFJ3","RFJ2")]
    print(b," | ".join(row), "| MFJ3,2 RFJ3,2", np.round(q0[b,mf].numpy(),2), "->", np.round(ch.q[b,mf].numpy(),2), "| sc:", sc)
print("upper", {J[j]: round(float(g_.upper[j]),2) for j in mf})
th=[J.index(x) for x in ("THJ5","THJ4","THJ3","THJ2","THJ1")]
print("TH lower", np.round(g_.lower[th].numpy(),2), "upper", np.round(g_.upper[th].numpy(),2), "closing", [g_.closing_directions[J[j]] for j in th])
for b in range(12):
    print(b, "TH q*", np.round(q0[b,th].numpy(),2), "-> closed", np.round(ch.q[b,th].numpy(),2))
