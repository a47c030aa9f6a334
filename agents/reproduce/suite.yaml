# The scenario suite of `reproduce.py --suite` (read by agents/reproduce/suite.py): the scenarios a user is likely
# to configure, each a preset plus overrides. The default RMAPPO is trained on each (the budget's seeds) with ONE
# configuration, the project's defaults: nothing below tunes an agent to its scenario. Each scenario is evaluated
# on the same episodes (seed `eval_seed`) for every method; `tune_seed`'s episodes choose the best constant speed of
# the constant-speed yardsticks, so no yardstick is tuned on the evaluation episodes.
# `max_mus_per_uav: derived` sets M to the most MUs one UAV can be given in that scenario.

eval_seed: 40000
tune_seed: 41000
tune_episodes: 3

budgets:
  smoke: {overrides: [scenario.num_slots=10, train.total_steps=480, train.rollout_transitions=240,
                      train.batch_size=48, eval.episodes=2], seeds: 1, eval_episodes: 2, tune_episodes: 1}
  quick: {overrides: [train.total_steps=100000], seeds: 3, eval_episodes: 10}
  paper: {overrides: [], seeds: 3, eval_episodes: 20}

scenarios:
  paper:           {preset: paper, overrides: [], about: "the paper preset (3 UAVs, 50 MUs, 500 m, rotary flight)"}
  printed_flight:  {preset: paper, overrides: [uav.flight_model=paper],
                    about: "the paper's printed fixed-wing flight energy (power falls with speed up to V_max)"}
  eta_0.2:         {preset: paper, overrides: [objective.eta=0.2], about: "energy weighs more (η = 0.2)"}
  eta_0.01:        {preset: paper, overrides: [objective.eta=0.01], about: "delay weighs more (η = 0.01)"}
  v5_u120:         {preset: paper, overrides: [scenario.num_uavs=5, scenario.num_mus=120], max_mus_per_uav: derived,
                    about: "a larger network: 5 UAVs, 120 MUs"}
  u20:             {preset: paper, overrides: [scenario.num_mus=20], about: "a sparse network: 20 MUs"}
  area_1km:        {preset: paper, overrides: [scenario.area_side_m=1000], about: "a 1 km × 1 km area"}
  wide_clusters:   {preset: paper, overrides: [scenario.cluster_std_m=150], about: "wide clusters (σ_c = 150 m)"}
  uniform_nearest: {preset: paper, overrides: [scenario.placement=uniform, scenario.association=nearest],
                    max_mus_per_uav: derived, about: "MUs uniform over the area, each served by its nearest UAV"}
  pmax_0.05:       {preset: paper, overrides: [channel.power_dl_max_w=0.05], about: "a 0.05 W downlink budget"}
  heavy_tasks:     {preset: paper, overrides: [scenario.task_bits_min=5.0e+9, scenario.task_bits_max=1.0e+10],
                    about: "heavy tasks: 5–10 Gbit per MU and slot"}
  gauss_markov:    {preset: paper, overrides: [scenario.mobility=gauss_markov], about: "Gauss–Markov MU mobility (1.5 m/s)"}
  dynamic:         {preset: dynamic, overrides: [], about: "the dynamic network: arrivals, departures, mobility, handover"}
  accel_5:         {preset: paper, overrides: [uav.accel_max_mps2=5], about: "a 5 m/s² UAV acceleration limit"}

# The yardsticks evaluated on every scenario (agents.evaluation.BASELINES), plus the constant-speed ones the suite
# adds: each flown at its best constant speed (chosen on tune_seed's episodes) around the MUs' centroid.
baselines: [fairness_all, fairness_all_orbit, random, optimization, optimization_orbit, optimization_hover]
constant_speed: [fairness_all, optimization_orbit]
