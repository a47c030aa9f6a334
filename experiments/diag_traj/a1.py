import json, io, zipfile, os, numpy as np, pandas as pd, torch
R=str(__import__('pathlib').Path(__file__).resolve().parents[2] / 'runs' / 'reproduce_paper')
methods=['rmappo','fairness_p','rmappo_opt','fairness_w','gmappo','fixed_alpha_0.3','fixed_alpha_0.5','fixed_alpha_0.7']
rows=[]
for m in methods:
    for s in range(3):
        d=f'{R}/{m}__s{s}'
        h=pd.read_csv(f'{d}/history.csv')
        summ=json.load(open(f'{d}/eval/summary.json'))
        ev=summ['policy']['e_fly_j']['mean']
        mz=f'{d}/models/move.zip' if os.path.exists(f'{d}/models/move.zip') else f'{d}/models/gmappo.zip'
        sd=torch.load(io.BytesIO(zipfile.ZipFile(mz).read('policy.pth')),weights_only=True,map_location='cpu')
        ls=[k for k in sd if k.endswith('log_std')]
        lsv=sd['log_std'].numpy()
        e=h['e_fly_j'].values
        last20=e[-20:]; slope=np.polyfit(np.arange(20),last20,1)[0]
        rows.append(dict(method=m,seed=s,eval_efly=ev,hist_first5=e[:5].mean(),hist_last10=e[-10:].mean(),
                         hist_last20_slope_per10ep=slope*10, hist_min=e.min(), hist_argmin=int(h['episode'][e.argmin()]),
                         log_std=np.round(lsv,3).tolist() if lsv.size<=4 else f'{lsv.size} entries mean {lsv.mean():.3f}',
                         eval_cost=summ['policy']['cost']['mean'], eval_delay=summ['policy']['delay_s']['mean'],
                         hist_last10_cost=h['cost'].values[-10:].mean(), move_rew_last10=h['move/reward'].values[-10:].mean() if 'move/reward' in h else np.nan))
df=pd.DataFrame(rows)
pd.set_option('display.width',250); pd.set_option('display.max_columns',30)
print(df.round(2).to_string())
df.to_csv('/tmp/diag/a1.csv',index=False)
