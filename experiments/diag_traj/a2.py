import numpy as np, pandas as pd, sys
from thz_uav.energy import rotary_power_w
R=str(__import__('pathlib').Path(__file__).resolve().parents[2] / 'runs' / 'reproduce_paper')
def load(d):
    u=pd.read_csv(f'{d}/trace_uav.csv'); m=pd.read_csv(f'{d}/trace_mu.csv', usecols=['episode','scenario','slot','uav','mu','mu_x_m','mu_y_m'])
    c=m.groupby(['episode','scenario','slot','uav'])[['mu_x_m','mu_y_m']].mean().rename(columns={'mu_x_m':'cx','mu_y_m':'cy'})
    u=u.join(c,on=['episode','scenario','slot','uav'])
    u=u.sort_values(['episode','scenario','uav','slot'])
    g=u.groupby(['episode','scenario','uav'])
    u['px']=g.x_m.shift(1); u['py']=g.y_m.shift(1)   # position before this slot's move
    u['dx']=u.x_m-u.px; u['dy']=u.y_m-u.py
    rx=u.cx-u.px; ry=u.cy-u.py; r=np.hypot(rx,ry)
    u['dist_pre']=r
    u['v_rad']=(u.dx*rx+u.dy*ry)/r   # towards centroid positive
    u['v_tan']=(-u.dx*ry+u.dy*rx)/r  # ccw
    u['dist']=np.hypot(u.cx-u.x_m,u.cy-u.y_m)
    return u
def summarize(u, label):
    st=u[u.slot>=10]; ap=u[u.slot<10]
    sp=st.speed_mps
    out=dict(run=label, efly_all=u.groupby('slot').e_fly_j.sum().mean()/u.episode.nunique(),
             efly_app=ap.e_fly_j.mean()*3, efly_st=st.e_fly_j.mean()*3,
             v_med_st=sp.median(), v_mean_st=sp.mean(),
             hover_lt3=(sp<3).mean(), slow3_7=((sp>=3)&(sp<7)).mean(), econ7_13=((sp>=7)&(sp<=13)).mean(), mid13_15=((sp>13)&(sp<=15)).mean(), fast_gt15=(sp>15).mean(),
             dist_med_st=st.dist.median(), dist_p90_st=st.dist.quantile(.9),
             tan_share=(st.v_tan.abs()/(st.speed_mps+1e-9)).median(),
             rad_signflip=st.assign(s=np.sign(st.v_rad)).groupby(['episode','scenario','uav']).s.apply(lambda x:(x.diff().abs()>0).mean()).mean(),
             tan_signflip=st.assign(s=np.sign(st.v_tan)).groupby(['episode','scenario','uav']).s.apply(lambda x:(x.diff().abs()>0).mean()).mean(),
             )
    return out
