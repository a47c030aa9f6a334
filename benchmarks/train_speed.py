"""Training-speed benchmark: the stacked training path against the fast one, and against independent SB3 learners.

    python benchmarks/train_speed.py [--rollouts 3] [--rounds 3] [--skip-independent] [--with-reference]

Measured side by side in one run on the paper preset (RMAPPO, default hyperparameters, K = 8), the setups
interleaved round by round so that a busy machine slows them alike (the median round is reported):

- **fast**: ``train.kernels=fast``, the five models updated one after another (the baseline of the ratios),
  and on two threads (``--workers 2``; the result is the same bit for bit as with one);
- **stacked**: ``train.kernels=stacked``: the four per-MU agents computed and trained as one network with a
  model axis (:mod:`agents.stacked`), the move agent beside it; on one thread and on two (the stacked update
  on one, the move agent's on the other);
- with ``--with-reference`` also ``train.kernels=reference`` (``nn.MultiheadAttention``, SB3's single-tensor
  Adam): the training path before the speed work, bit-identical history.

Each round starts with a calibration: the GFLOP/s of a 256×647×256 float32 matmul on one thread, so that
transitions/s can be compared across machines as transitions/s per matmul GFLOP/s.

For each setup: transitions/s and the per-phase breakdown of one round (rollout = act (the policies' forward
and sampling), sim (the simulator core) and the rest (rewards, normalisation, buffer writes); in the
updates, forward = ``evaluate_actions``, optimiser = ``optimizer.step``, backward = the rest of the update:
minibatch gathers, loss, backward, gradient clipping; with two workers the phases overlap and only the
update's wall time is shown). Then, as before, the coordinator against the same five models trained as five
independent SB3 learners (``model.learn`` on real VecEnvs), and the projected wall time of the default run.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from stable_baselines3.common.vec_env import VecEnv  # noqa: E402

from agents.config import load_run_config  # noqa: E402
from agents.coordinator import Coordinator  # noqa: E402
from thz_uav import views  # noqa: E402
from thz_uav.baselines import fairness_all  # noqa: E402
from thz_uav.core import SimCore  # noqa: E402
from thz_uav.rewards import RewardModel  # noqa: E402


class OneAgentVecEnv(VecEnv):
    """A real VecEnv of K·V rows for one resource agent; the other resources follow Fairness_All."""

    def __init__(self, cfg, resources):
        self.params = cfg.params
        self.resources = resources
        self.core = SimCore(self.params, cfg.train.num_scenarios)
        self.core.reset(seed=cfg.seed)
        self.others = fairness_all(self.params, tuple(r for r in views.RESOURCES if r not in resources))
        self.rewards = RewardModel(self.params, {"agent": tuple(resources)})
        self.encoding_of = {**views.encodings(self.others.resources, self.params, learned=False),
                            **views.encodings(resources, self.params)}
        K, V = self.core.num_scenarios, self.params.scenario.num_uavs
        super().__init__(K * V, views.observation_space(self.params), views.action_space(self.params, resources))
        self._actions = None

    def reset(self):
        return views.rows(views.observe(self.core))

    def step_async(self, actions):
        self._actions = actions

    def step_wait(self):
        K, V = self.core.num_scenarios, self.params.scenario.num_uavs
        obs = views.rows(views.observe(self.core))
        blocks = views.split_action(np.asarray(self._actions).reshape(K, V, -1), self.resources, self.params)
        if self.others.resources:
            blocks.update(views.split_action(self.others.predict(obs)[0].reshape(K, V, -1), self.others.resources, self.params))
        result = self.core.step(views.physical_actions(self.core, blocks, self.encoding_of))
        rewards = self.rewards(result, blocks, self.encoding_of)[0]["agent"].reshape(-1).astype(np.float32)
        dones = np.full(self.num_envs, result.truncated)
        infos = [{} for _ in range(self.num_envs)]
        if result.truncated:
            terminal = views.rows(views.observe(self.core))
            for i, info in enumerate(infos):
                info["terminal_observation"] = {k: v[i] for k, v in terminal.items()}
                info["TimeLimit.truncated"] = True
            self.core.reset()
            self.rewards.reset()
        return views.rows(views.observe(self.core)), rewards, dones, infos

    def close(self):
        pass

    def get_attr(self, attr_name, indices=None):
        return [None] * self.num_envs

    def set_attr(self, attr_name, value, indices=None):
        pass

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [None] * self.num_envs

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * self.num_envs


SETUPS = [("fast kernels, 1 worker", ["train.kernels=fast"], 1),
          ("fast kernels, 2 workers", ["train.kernels=fast"], 2),
          ("stacked, 1 worker", ["train.kernels=stacked"], 1),
          ("stacked, 2 workers", ["train.kernels=stacked"], 2)]
"""(label, overrides, workers) of the training paths compared; the first is the baseline of the ratios."""
REFERENCE = ("reference kernels, 1 worker", ["train.kernels=reference"], 1)
"""The training path before the speed work (``--with-reference``)."""


def matmul_gflops(repeats: int = 200) -> float:
    """GFLOP/s of a 256×647×256 float32 matmul on this thread (the best of 5 timings of ``repeats`` products)."""
    a, b = torch.randn(256, 647), torch.randn(647, 256)
    out = torch.empty(256, 256)
    for _ in range(10):
        torch.mm(a, b, out=out)
    best = float("inf")
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(repeats):
            torch.mm(a, b, out=out)
        best = min(best, (time.perf_counter() - start) / repeats)
    return 2 * 256 * 647 * 256 / best / 1e9


class PhaseTimer:
    """Wall time of the rollout, the updates, and inside the updates of ``evaluate_actions`` and
    ``optimizer.step`` (instance-level wrappers on the coordinator's models; nothing else changes)."""

    def __init__(self, coordinator: Coordinator):
        self.seconds = {"rollout": 0.0, "act": 0.0, "update": 0.0, "forward": 0.0, "optimiser": 0.0}
        self.coordinator = coordinator
        for model in coordinator.models.values():
            policy = model.policy
            policy.evaluate_actions = self._timed("forward", policy.evaluate_actions)
            policy.optimizer.step = self._timed("optimiser", policy.optimizer.step)
        for _, group in coordinator.groups:
            group.evaluate_actions = self._timed("forward", group.evaluate_actions)
            group.optimizer.step = self._timed("optimiser", group.optimizer.step)
        coordinator.tick = self._timed("rollout", coordinator.tick)
        coordinator.act = self._timed("act", coordinator.act)
        coordinator._update = self._timed("update", coordinator._update)

    def _timed(self, phase: str, fn):
        def wrapper(*args, **kwargs):
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds[phase] += time.perf_counter() - start
        return wrapper

    def breakdown(self) -> dict[str, float]:
        s = dict(self.seconds)
        s["backward"] = s["update"] - s["forward"] - s["optimiser"]
        s["sim"] = self.coordinator.sim_seconds
        s["rollout_rest"] = s["rollout"] - s["act"] - s["sim"]
        return s


def bench_coordinator(num_scenarios: int, rollouts: int, overrides=(), workers: int = 1,
                      phases: bool = False) -> dict[str, float]:
    cfg = load_run_config("paper", [f"train.num_scenarios={num_scenarios}", *overrides])
    coordinator = Coordinator(cfg, workers=workers)
    timer = PhaseTimer(coordinator) if phases else None
    steps = rollouts * coordinator.rollout_steps
    start = time.perf_counter()
    coordinator.learn(total_steps=steps)
    elapsed = time.perf_counter() - start
    coordinator.close()
    ticks = steps // coordinator.rows
    result = {"K": num_scenarios, "seconds": elapsed, "ticks_per_s": ticks / elapsed, "transitions_per_s": steps / elapsed,
              "sim_share": coordinator.sim_seconds / elapsed, "steps": steps}
    if timer is not None:
        result["phases"] = timer.breakdown()
    return result


def bench_paths(rollouts: int, rounds: int, setups=SETUPS) -> tuple[dict[str, list[dict]], list[float]]:
    """Every setup once per round, in turn, after the round's matmul calibration; the per-phase breakdown in
    every round. Returns the runs per setup and the calibrations (GFLOP/s)."""
    results: dict[str, list[dict]] = {label: [] for label, _, _ in setups}
    gflops = []
    for _ in range(rounds):
        gflops.append(matmul_gflops())
        for label, overrides, workers in setups:
            results[label].append(bench_coordinator(8, rollouts, overrides, workers, phases=True))
    return results, gflops


def median_round(runs: list[dict]) -> dict:
    return sorted(runs, key=lambda r: r["transitions_per_s"])[len(runs) // 2]


def bench_independent(num_scenarios: int, rollouts: int) -> dict[str, float]:
    """Five ``PPO.learn`` runs, one per resource, each with its own VecEnv and core."""
    cfg = load_run_config("paper", [f"train.num_scenarios={num_scenarios}"])
    coordinator = Coordinator(cfg)  # only to build identically configured models
    total = 0.0
    steps = rollouts * coordinator.rollout_steps
    for spec in coordinator.specs:
        model = coordinator.models[spec.name]
        model.set_env(OneAgentVecEnv(cfg, spec.resources))
        start = time.perf_counter()
        model.learn(total_timesteps=steps, reset_num_timesteps=True)
        total += time.perf_counter() - start
    return {"K": num_scenarios, "seconds": total, "transitions_per_s": steps / total, "steps": steps}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rollouts", type=int, default=3, help="PPO updates timed per measurement")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds of the training paths")
    parser.add_argument("--skip-independent", action="store_true", help="skip the independent-learner comparison")
    parser.add_argument("--with-reference", action="store_true", help="also time train.kernels=reference")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    setups = SETUPS + [REFERENCE] * args.with_reference
    print(f"RMAPPO on the paper preset, K = 8, {args.rollouts} rollouts per measurement, {args.rounds} interleaved "
          "rounds (torch threads = 1 per worker)")
    paths, gflops = bench_paths(args.rollouts, args.rounds, setups)
    calibration = float(np.median(gflops))
    print(f"matmul 256x647x256 float32, 1 thread: {calibration:.1f} GFLOP/s (median; rounds: "
          + ", ".join(f"{g:.1f}" for g in gflops) + ")")
    base = median_round(paths[setups[0][0]])
    print(f"\n{'training path':<28} {'trans/s':>8} {'/GFLOP/s':>8} {'x fast':>6} | {'rollout':>7} {'act':>6} {'sim':>6} "
          f"{'rest':>6} | {'update':>7} {'forward':>7} {'backward':>8} {'optim':>6}   (seconds of the median round)")
    for label, _, workers in setups:
        r = median_round(paths[label])
        ph = r["phases"]
        inner = (f"{ph['forward']:>7.2f} {ph['backward']:>8.2f} {ph['optimiser']:>6.2f}" if workers == 1
                 else f"{'(overlapping threads)':>23}")
        print(f"{label:<28} {r['transitions_per_s']:>8.0f} {r['transitions_per_s'] / calibration:>8.2f} "
              f"{r['transitions_per_s'] / base['transitions_per_s']:>6.2f} | {ph['rollout']:>7.2f} {ph['act']:>6.2f} "
              f"{ph['sim']:>6.2f} {ph['rollout_rest']:>6.2f} | {ph['update']:>7.2f} {inner}")
        print(f"{'':<28} rounds: " + ", ".join(f"{x['transitions_per_s']:.0f}" for x in paths[label]) + " transitions/s")
    cfg = load_run_config("paper")
    for label, _, _ in setups:
        r = median_round(paths[label])
        print(f"projected wall time of the default {cfg.train.total_steps}-step run, {label}: "
              f"{r['seconds'] / r['steps'] * cfg.train.total_steps / 60:.1f} min (+ evaluation)")
    if args.skip_independent:
        return
    print(f"\n{'setup (fast kernels, 1 worker)':<34} {'seconds':>8} {'ticks/s':>8} {'transitions/s':>14} {'sim share':>10}")
    results = {}
    for K in (1, 8):
        c = bench_coordinator(K, args.rollouts)
        results[K] = c
        print(f"{'coordinator, K = ' + str(K):<34} {c['seconds']:>8.2f} {c['ticks_per_s']:>8.1f} "
              f"{c['transitions_per_s']:>14.0f} {100 * c['sim_share']:>9.1f}%")
    ind = bench_independent(8, args.rollouts)
    print(f"{'5 independent SB3 learners, K = 8':<34} {ind['seconds']:>8.2f} {'':>8} {ind['transitions_per_s']:>14.0f}")
    ratio = results[8]["seconds"] / ind["seconds"]
    print(f"\ncoordinator / independent learners (K = 8, same transitions per model): {ratio:.3f}")


if __name__ == "__main__":
    main()
