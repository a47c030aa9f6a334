"""Probe the move policy on the evaluation episodes: actual (deterministic), stochastic move (mean + N(0, exp(log_std))),
and counterfactual observations (slot feature frozen). No training, no writes except stdout/json under runs/diag_traj."""
import sys, json, time, numpy as np, torch
sys.path.insert(0, str(__import__('pathlib').Path(__file__).resolve().parents[2]))
from agents.evaluation import load_run, run_episodes
from agents.safe_io import read_policy_weights
run, variants, episodes = sys.argv[1], sys.argv[2].split(','), int(sys.argv[3])
cfg, agents = load_run(run)
V = cfg.params.scenario.num_uavs
SLOT_IDX = 2 + 2 * (V - 1)
log_std = read_policy_weights(f'{run}/models/move.zip')['log_std'].numpy()
out = {}
REC = []
for var in variants:
    rng = np.random.default_rng(123)
    new = []
    for a in agents:
        res, pred = a[0], a[1]
        if res == ('move',):
            def wrap(obs, pred=pred, var=var):
                if var.startswith('slot='):
                    obs = dict(obs); u = obs['uav'].copy(); u[:, SLOT_IDX] = float(var.split('=')[1]); obs['uav'] = u
                if var.startswith('velscale='):
                    obs = dict(obs); u = obs['uav'].copy(); u[:, -2:] *= float(var.split('=')[1]); obs['uav'] = u
                if var.startswith('centscale='):
                    obs = dict(obs); u = obs['uav'].copy(); u[:, -4:-2] *= float(var.split('=')[1]); obs['uav'] = u
                act = pred(obs)
                if var == 'record':
                    REC.append((obs['uav'].copy(), act.copy()))
                if var == 'stoch':
                    act = np.clip(act + rng.normal(0, 1, act.shape) * np.exp(log_std), -1, 1)
                if var.startswith('bias='):  # add a constant radial action
                    act = np.clip(act + np.array([float(var.split('=')[1]), 0.0]), -1, 1)
                return act
            new.append((res, wrap, True))
        else:
            new.append(a)
    t = time.time()
    m = run_episodes(cfg.params, new, episodes, cfg.eval.seed)
    e = m['e_fly_j']  # [episodes, N]
    out[var] = dict(e_fly=float(e.mean()), e_fly_by_decile=[float(e[:, i:i+10].mean()) for i in range(0, e.shape[1], 10)],
                    cost=float(m['cost'].mean()), delay=float(m['delay_s'].mean()), secs=time.time() - t)
    print(run.split('/')[-1], var, json.dumps({k: (round(v, 2) if isinstance(v, float) else [round(x, 1) for x in v]) for k, v in out[var].items()}), flush=True)
json.dump(out, open(f"{__import__('pathlib').Path(__file__).resolve().parents[2]}/runs/diag_traj/probe_{run.rstrip('/').split('/')[-1]}.json", 'w'), indent=1)
