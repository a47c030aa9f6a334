# Preset "dynamic": the paper preset with a dynamic network (ours, ../shared/SPEC.md "Dynamic network").
# MUs arrive, leave, walk by Gauss–Markov and hand over between UAVs within an episode; the agents use the
# set version of the attention encoder (any number of MUs up to M). Every other key is paper.yaml's.
#   python train.py --config dynamic
extends: paper

scenario:
  association: nearest        # re-evaluated every slot with hysteresis (network.handover)
  mobility: gauss_markov      # memory 0.8, mean 1.5 m/s (pedestrian)   SPEC
  max_mus_per_uav: 24         # M: capacity of a UAV; arrivals beyond it are blocked

network:
  arrival_rate_per_slot: 0.5  # λ MUs per slot network-wide            SPEC
  mean_lifetime_slots: 100.0  # geometric lifetimes: λ × 100 = 50 MUs in the steady state   SPEC
  handover: true              # to the nearest UAV with a free slot ...
  handover_margin_m: 10.0     # ... when it is closer by more than 10 m  SPEC
  unserved_cost: local        # a blocked MU computes its tasks itself; the refusing UAV pays   ours (none: free)

train:
  pooling: mean               # the set version: masked-mean context, per-MU head, critic on the pooled features
