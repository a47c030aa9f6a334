# The reproduction grid of reproduce.py (read by agents/reproduce/grid.py): budgets, trained methods, baselines.

budgets:
  smoke:        # a few minutes: the whole pipeline on a tiny budget (CI runs it)
    overrides: [scenario.num_slots=10, train.total_steps=480, train.rollout_transitions=240, train.batch_size=48,
                eval.episodes=2]
    seeds: 1
    eval_episodes: 2
    num_mus: [20, 50, 80]
    etas: [0.05, 0.5]
    arrival_rates: [0.25, 1.0]
    mu_speeds_mps: [0.0, 5.0]
  quick:        # 100,000 steps per run
    overrides: [train.total_steps=100000]
    seeds: 3
    eval_episodes: 10
    num_mus: [20, 35, 50, 65, 80]
    etas: [0.01, 0.05, 0.2, 0.5, 0.9]
    arrival_rates: [0.1, 0.25, 0.5, 1.0]      # the churn study (preset dynamic; MU lifetime 100 slots)
    mu_speeds_mps: [0.0, 1.5, 5.0, 15.0]      # the mobility study (Gauss–Markov mean speed)
  paper:        # the paper's 200,000 steps
    overrides: []
    seeds: 3
    eval_episodes: 20
    num_mus: [20, 35, 50, 65, 80]
    etas: [0.01, 0.05, 0.2, 0.5, 0.9]
    arrival_rates: [0.1, 0.25, 0.5, 1.0]      # the churn study (preset dynamic; MU lifetime 100 slots)
    mu_speeds_mps: [0.0, 1.5, 5.0, 15.0]      # the mobility study (Gauss–Markov mean speed)

# Every trained method: its extra overrides; the label doubles as train.algo unless an override sets it.
# serve_up_to_mus: the method is the pooled-encoder one of the generalisation study, trained with enough MU
# slots M for that many MUs (derived from the scenario: ceil(U / V) under cluster association).
# preset: the method trains on another preset than paper (it then joins the studies of that preset only).
# retrain_at_mus: the method is also trained at each of these U (label <method>_at<U>, retrain_seeds seeds),
# the yardstick of its generalisation loss; seeds: a method's cap on the training seeds.
# loss_against: the method's generalisation loss at each U of the study is against that method trained at U (its
# <method>_at<U>, and the method itself at the preset's U).
methods:
  rmappo: {}
  rmappo_opt: {}
  gmappo: {}
  fairness_w: {}
  fairness_p: {}
  fixed_alpha_0.3: {overrides: [train.algo=fixed_alpha, train.fixed_alpha=0.3]}
  fixed_alpha_0.5: {overrides: [train.algo=fixed_alpha, train.fixed_alpha=0.5]}
  fixed_alpha_0.7: {overrides: [train.algo=fixed_alpha, train.fixed_alpha=0.7]}
  rmappo_mean: {overrides: [train.algo=rmappo, train.pooling=mean], serve_up_to_mus: 80,   # the set version
                retrain_at_mus: [20, 35, 65, 80], retrain_seeds: 1, seeds: 3}   # + rmappo_mean_at20 ...: trained at each U
  rmappo_range: {overrides: [train.algo=rmappo, train.pooling=mean, scenario.num_mus=80, train.num_mus_min=20],
                 serve_up_to_mus: 80, loss_against: rmappo_mean, seeds: 3}   # one set model trained over U ∈ [20, 80]
  rmappo_dynamic: {overrides: [train.algo=rmappo], preset: dynamic, seeds: 3}   # trained under churn
# (the studies' methods stop at 3 seeds: --seeds 5 adds seeds to the methods of the paper's comparison only)

baselines: [fairness_all, fairness_all_orbit, random, optimization, optimization_orbit, optimization_hover]
