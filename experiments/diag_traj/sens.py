import sys, numpy as np, torch
sys.path.insert(0, str(__import__('pathlib').Path(__file__).resolve().parents[2]))
from agents.evaluation import load_run, run_episodes
run=sys.argv[1]
cfg, agents = load_run(run)
rec=[]
new=[]
for a in agents:
    if a[0]==('move',):
        pred=a[1]
        cells={c.cell_contents.__class__.__name__:c.cell_contents for c in pred.__closure__}
        model=[c.cell_contents for c in pred.__closure__ if hasattr(c.cell_contents,'policy')][0]
        norm=[c.cell_contents for c in pred.__closure__ if not hasattr(c.cell_contents,'policy')][0]
        def w(obs,pred=pred): rec.append({k:v.copy() for k,v in obs.items()}); return pred(obs)
        new.append((a[0],w,True))
    else: new.append(a)
m=run_episodes(cfg.params,new,5,cfg.eval.seed)
obs={k:np.concatenate([r[k] for r in rec]) for k in rec[0]}
n=norm(obs); t={k:torch.as_tensor(v) for k,v in n.items()}
def mean_act(t):
    with torch.no_grad():
        return model.policy._predict(t,deterministic=True).numpy()  # unclipped? _predict returns mean for Box
base=mean_act(t)
rng=np.random.default_rng(0)
print(run.split('/')[-1], 'mean |a| %.3f  mean a_rad %.3f a_tan %.3f  clip frac %.3f' % (np.hypot(*np.clip(base,-1,1).T).mean(), base[:,0].mean(), base[:,1].mean(), (np.abs(base)>1).mean()))
groups={'own_xy':('uav',slice(0,2)),'others':('uav',slice(2,6)),'slot':('uav',slice(6,7)),'centroid':('uav',slice(7,9)),'velocity':('uav',slice(9,11)),
        'mu_relxy':('mus',(slice(None),slice(0,2))),'mu_dist':('mus',(slice(None),slice(2,3))),'mu_task':('mus',(slice(None),slice(3,4)))}
for g,(key,sl) in groups.items():
    tt={k:v.clone() for k,v in t.items()}
    x=tt[key].numpy().copy()
    if key=='uav': x[:,sl]=x[rng.permutation(len(x))][:,sl]
    else:
        perm=rng.permutation(len(x)); x[(slice(None),)+sl]=x[perm][(slice(None),)+sl]
        # keep padded rows zero
        x=x*tt['mu_mask'].numpy()[...,None]
    tt[key]=torch.as_tensor(x)
    a=mean_act(tt)
    print(f'  shuffle {g:9s}: mean |Δa| {np.abs(a-base).sum(1).mean():.3f}  Δspeed(m/s) {20*(np.hypot(*np.clip(a,-1,1).T)-np.hypot(*np.clip(base,-1,1).T)).mean():+.2f}')
