# Preset "paper": every value of ../shared/SPEC.md's scenario table, SI units (unit in each key's name).
# Source after each value: "paper §V", "Table II", or "chosen" (SPEC's choice where the paper is silent).
# Override any key from the command line:  python train.py --set channel.absorption_per_m=0.01

scenario:
  num_uavs: 3                 # V [-]                       paper §V
  num_mus: 50                 # U [-]                       paper §V
  max_mus_per_uav: 20         # M [-], padded maximum       chosen (covers U up to 60 with V = 3)
  num_slots: 100              # N [-]                       Table II
  slot_s: 1.0                 # τ [s], also t_fly           chosen
  area_side_m: 500.0          # square side [m]             paper §V ("500 m²" read as 500 m × 500 m)
  altitude_m: 50.0            # H [m]                       paper §V
  placement: clusters         # V Gaussian clusters         SPEC (paper's figures speak of clusters)
  cluster_std_m: 60.0         # σ_c per axis [m]            chosen
  association: cluster        # one UAV per cluster, random SPEC
  mobility: static            # MUs static in an episode    SPEC (random_walk | gauss_markov: ours)
  mu_speed_mps: 1.0           # random-walk speed [m/s]     chosen (only with mobility: random_walk)
  gm_memory: 0.8              # Gauss–Markov memory a [-]   SPEC (only with mobility: gauss_markov)
  gm_mean_speed_mps: 1.5      # its mean speed [m/s]        SPEC (pedestrian)
  gm_speed_std_mps: 0.5       # its speed std [m/s]         chosen
  gm_heading_std_rad: 0.6     # its heading std [rad]       chosen
  task_bits_min: 1.0e+9       # D_pre ~ U[1, 3] Gbit [bit]  chosen
  task_bits_max: 3.0e+9       #                             chosen

channel:
  bandwidth_ul_hz: 2.0e+11    # B_ul = 0.2 THz [Hz]         Table II
  bandwidth_dl_hz: 2.0e+11    # B_dl = 0.2 THz [Hz]         Table II
  noise_dbm_per_hz: -175.0    # σ² [dBm/Hz]                 Table II
  gain_ref_db: -40.0          # g0 at 1 m [dB]              Table II ("h0 = −40 dBm")
  absorption_per_m: 0.005     # a [1/m]                     Table II
  power_ul_w: 0.5             # p_ul [W]                    Table II
  power_dl_max_w: 5.0         # P_max [W]                   Table II
  rate_min_bps: 5.0e+10       # R_min = 0.05 Tbps [bit/s]   Table II
  rate_floor_bps: 1.0e+9      # rate used for delays of a zero allocation [bit/s]  chosen (ours)

compute:
  cycles_per_bit_mu: 0.2      # β_u [cycle/bit]             chosen
  cycles_per_bit_uav: 0.2     # β_v [cycle/bit]             chosen
  cpu_min_hz: 1.0e+8          # C_u^min = 0.1 GHz [Hz]      chosen
  cpu_mu_max_hz: 1.0e+9       # C_u^max = 1 GHz [Hz]        chosen
  cpu_uav_max_hz: 2.0e+10     # C_v^max = 20 GHz [Hz]       chosen
  capacitance_mu: 1.0e-28     # q_u [-]                     common in the cited MEC works
  capacitance_uav: 1.0e-28    # q_v [-]                     common in the cited MEC works
  result_ratio: 0.2           # δ [-]                       chosen
  delay_model: sequential     # T = t_loc + t_ul + t_mec + t_dl   paper (parallel: T = max(t_loc, t_ul + t_mec + t_dl))
  p11_solver: exact           # closed form + KKT (cvxpy: reference)   ours

uav:
  speed_max_mps: 20.0         # V_max [m/s]                 chosen
  separation_min_m: 20.0      # L_min [m]                   chosen
  flight_model: rotary        # Zeng, Xu & Zhang 2019       SPEC (paper prints the fixed-wing model)
  blade_power_w: 79.86        # P0 [W]                      Zeng, Xu & Zhang 2019
  induced_power_w: 88.63      # P_i [W]                     Zeng, Xu & Zhang 2019
  tip_speed_mps: 120.0        # U_tip [m/s]                 Zeng, Xu & Zhang 2019
  induced_velocity_mps: 4.03  # v0 [m/s]                    Zeng, Xu & Zhang 2019
  fuselage_drag_ratio: 0.6    # d0 [-]                      Zeng, Xu & Zhang 2019
  air_density_kg_per_m3: 1.225  # ρ [kg/m³]                 Zeng, Xu & Zhang 2019
  rotor_solidity: 0.05        # s [-]                       Zeng, Xu & Zhang 2019
  rotor_area_m2: 0.503        # A [m²]                      Zeng, Xu & Zhang 2019
  fixed_wing_c1: 9.26e-4      # c1 [kg/m]                   Zeng & Zhang 2017 (flight_model: paper)
  fixed_wing_c2: 2250.0       # c2 [kg m³/s⁴]               Zeng & Zhang 2017 (flight_model: paper)
  speed_floor_mps: 1.0        # speed floor of the printed model [m/s]   chosen (ours)
  accel_max_mps2: 0.0         # a_max, |v(n) - v(n-1)| <= a_max τ [m/s²]; 0: no limit   paper (none); SPEC offers 5

objective:
  eta: 0.05                   # η [-]: energy (J) vs delay (s) weight    chosen

reward:
  basis: utility              # -c_v(n)/cost_scale (ours, trains better); delta: c_v(n-1) - c_v(n), the paper's
  cost_scale: 10.0            # [-]                         chosen
  zeta_ul: 1.0                # ζ_ul per unit share over 1  chosen
  zeta_dl: 1.0                # ζ_dl per unit share over 1  chosen
  nu_per_w: 1.0               # ν per watt over P_max       chosen
  xi: 1.0                     # ξ for a UAV closer than L_min   chosen
  credit: counterfactual      # shares/power/α agents: (c_v with own resources idle − c_v)/scale   ours (paper: shared)
  move_credit: basis          # trajectory agent: basis | proxy (MU cost under idle allocations, minus at the centroid) | team (basis averaged over UAVs)   ours
  alpha_credit: auto          # learned α in the PPO update: auto (per_mu under the binary map, else slot) | per_mu ((1 − π) × (c_v with α_u flipped − c_v)/scale per MU) | slot (one advantage per UAV)   ours (paper: slot)

actions:
  budget: softmax             # shares, powers: masked softmax over present MUs (feasible)   ours (paper: penalty)
  softmax_scale: 3.0          # logit per unit action [-]   chosen
  share_weight: offload       # equal | offload (softmax weighted by α: zero action = equal split among offloaders)   ours
  alpha: auto                 # binary (Bernoulli) under the sequential delay model, box under the parallel one   ours (paper: box)
  move_frame: cruise          # learned move axes: world (Δx, Δy) | centroid (radial, tangential to its MUs' centroid) | orbit (centroid, added to the economical orbit's step) | flight (the same on the economical flight) | cruise (the same at exactly v* every slot)   ours
  move_centre: demand         # the frames' centre: own (its MUs' centroid) | demand (with the blocked MUs at the nearest UAV with room; an idle UAV to the network's MUs; = own without churn)   ours
  move_residual_scale: 0.25   # orbit / flight / cruise frames: the residual's largest move over V_max τ (1: any move)   ours
  allocation: agents          # agents | optimal (the hybrid rmappo_opt: shares/powers solved for the slot's α)   ours

observation:
  motion: true                # + MUs' centroid relative to the UAV and its last velocity   ours
  mu_count: true              # + the number of its MUs / M (the set encoder's mean cannot count them)   ours
  centre: own                 # the centroid in motion: own (its MUs') | frame (the move frame's centre: differs under churn with actions.move_centre=demand)   ours

network:                      # the dynamic network, off here (preset dynamic turns it on)   ours, SPEC
  arrival_rate_per_slot: 0.0  # λ, Poisson MU arrivals per slot network-wide; 0: none
  mean_lifetime_slots: 0.0    # mean geometric MU lifetime [slots]; 0: MUs never leave
  handover: false             # re-associate each slot to the nearest UAV (needs association: nearest)
  handover_margin_m: 10.0     # hysteresis [m]: hand over only to a UAV closer by more than this
  unserved_cost: local        # a blocked arrival computes each task locally (α = 0), cost to the UAV that refused it; none: free   ours

checks:
  unbounded: []               # keys allowed outside their plausible range (thz_uav.params.PLAUSIBLE)   ours

# ----- training run (agents/config.py documents every key) -----
seed: 0                       # the one seed: simulator episodes, models, torch and numpy

train:
  algo: rmappo                # rmappo | gmappo | fairness_w | fairness_p | fixed_alpha | fairness_all | random
  fixed_alpha: 0.5            # α of algo fixed_alpha (paper: 0.3, 0.5, 0.7)
  total_steps: 200000         # transitions (one UAV row, one slot)   Table II "max steps"
  num_scenarios: 8            # K scenarios side by side (rows = K·V)  ours
  num_mus_min: null           # train over U drawn per episode from [this, scenario.num_mus]; null: U fixed   ours
  rollout_transitions: 2304   # per model per update (≈ 2,560 of the authors; 9 minibatches of 256)
  batch_size: 256             # Table II
  n_epochs: 3                 # authors' trainer
  learning_rate: 3.0e-4       # Table II
  lr_schedule: linear         # authors' trainer
  clip_range: 0.2             # authors' trainer
  gae_lambda: 0.95            # authors' trainer
  gamma: 0.99                 # authors' trainer
  ent_coef: 0.01              # authors' trainer
  vf_coef: 0.5                # SB3 default
  max_grad_norm: 0.5          # SB3 default
  log_std_init: -2.0          # ours (SB3: 0): std 0.14 at start, measured better (README)
  hidden_units: 256           # Table II
  hidden_layers: 2            # Table II (MAPPO_RS)
  gmappo_hidden_layers: 3     # Table II (MAPPO_UAV)
  embed_dim: 32               # attention width, ours (64 is 1.6x slower to train, see benchmarks)
  num_heads: 4                # ours
  pooling: concat             # the paper's Concat(Att_1 ... Att_max); mean: any number of MUs
  head: per_mu                # per-MU agents' actor: mlp (paper) | per_mu (one MLP shared by the MU slots)   ours
  per_mu_hidden: 64           # width of the per_mu head's two layers   ours
  alpha_loss: ppo             # the α agent's loss under the per-MU credit: ppo (clipped surrogate) | target (cross-entropy toward the better choice)   ours
  move_decay: 0.05            # the move agent's mean action × (1 − this) after each update (0: off)   ours
  kernels: fast               # fast | stacked (the per-MU agents as one network with a model axis) | reference (nn.MultiheadAttention, single-tensor Adam): same function, float32 rounding apart   ours
  normalize_obs: true         # authors' trainer (normalize: true)
  normalize_reward: true      # ours: per-agent return scaling (penalties and costs differ by 1000x)
  checkpoint_steps: 20000     # ours
  keep_checkpoints: 2         # ours

eval:
  episodes: 5                 # at the end of train.py (evaluate.py: 20)
  seed: 10000                 # evaluation episodes, the same for every run and baseline
  trace_episodes: 1           # episodes written to eval/trace_*.csv
