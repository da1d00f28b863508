import torch, numpy as np
from goag.hand.gripper import Gripper
g=Gripper.from_name("shadow")
names=list(g.joint_names)
T=g.link_poses  # (B,L,4,4)?
L=list(g.link_names)
def tip(q, link):
    P=g.link_poses(q[None])[0]
    return P[L.index(link)][:3,3].numpy()
c=np.array(g.config.palm_center)
for base in ["quarter","mid"]:
    q=(g.lower+(0.25 if base=="quarter" else 0.5)*(g.upper-g.lower)).clone()
    print("==",base)
    for v in [-1.0,-0.5,0,0.5,1.0]:
        qq=q.clone(); qq[names.index("THJ5")]=v
        t=tip(qq,"thdistal"); f=tip(qq,"ffdistal"); m=tip(qq,"mfdistal")
        print(f"THJ5={v:+.1f} thdistal {np.round(t,3)} dist to ffdistal {np.linalg.norm(t-f):.3f} mf {np.linalg.norm(t-m):.3f}  front(-y) of palm centre {(c[1]-t[1]):.3f}")
