"""Does ``torch.compile`` pay for the stacked update on the CPU? One minibatch step (forward, PPO loss, backward)
of the four stacked per-MU models on the default preset, eager against compiled, interleaved, on the same
weights and batches; the compiled step's loss and gradients are checked against eager's first.

    python benchmarks/compile_stacked.py [--repeats 30] [--mode default]

Prints the compile time, the median step time of each (and each round's), and the largest gradient difference.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents.config import load_run_config  # noqa: E402
from agents.coordinator import Coordinator  # noqa: E402


def minibatch(c: Coordinator, names: list[str], rows: int, seed: int = 0):
    """A minibatch of observations and each named model's actions, from one rollout of the coordinator."""
    for _ in range(c.n_steps):
        c.tick()
    rng = np.random.default_rng(seed)
    bufs = [c.models[n].rollout_buffer for n in names]
    idx = rng.choice(bufs[0].buffer_size * bufs[0].n_envs, rows, replace=False)
    obs = {k: torch.from_numpy(np.stack([b.observations[k].reshape(-1, *b.observations[k].shape[2:])[idx]
                                         for b in bufs])) for k in bufs[0].observations}
    actions = torch.from_numpy(np.stack([b.actions.reshape(-1, b.actions.shape[-1])[idx] for b in bufs]))
    return obs, actions


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--mode", default="default")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    cfg = load_run_config("paper", ["train.kernels=stacked"])
    c = Coordinator(cfg)
    (names, group), = c.groups  # the four per-MU models, as the coordinator stacks them
    obs, actions = minibatch(c, names, c.models[names[0]].batch_size)
    adv = torch.randn(actions.shape[:2], generator=torch.Generator().manual_seed(1))

    def step(obs, actions, adv):
        values, log_prob, entropy = group.evaluate_actions(obs, actions)
        ratio = torch.exp(log_prob - log_prob.detach() + 0.01)
        loss = (-torch.min(adv * ratio, adv * torch.clamp(ratio, 0.8, 1.2)).mean(dim=1)
                + 0.5 * (values - adv).pow(2).mean(dim=1) - 0.01 * entropy.mean(dim=1))
        loss.sum().backward()
        return loss.detach()

    def grads():
        out = [p.grad.clone() for p in group.optimizer.param_groups[0]["params"]]
        group.optimizer.zero_grad()
        return out

    compiled = torch.compile(step, mode=None if args.mode == "default" else args.mode, dynamic=False)
    group.optimizer.zero_grad()
    eager_loss = step(obs, actions, adv)
    eager_grads = grads()
    t0 = time.perf_counter()
    comp_loss = compiled(obs, actions, adv)
    compile_s = time.perf_counter() - t0
    comp_grads = grads()
    loss_diff = float((eager_loss - comp_loss).abs().max())
    grad_diff = max(float(((a - b).abs().max() / (a.abs().max() + 1e-12))) for a, b in zip(eager_grads, comp_grads))
    print(f"compile (first call) {compile_s:.1f} s; loss max |diff| {loss_diff:.2e}, gradients max relative diff {grad_diff:.2e}")
    times = {"eager": [], "compiled": []}
    for _ in range(args.rounds):
        for label, fn in (("eager", step), ("compiled", compiled)):
            samples = []
            for _ in range(args.repeats):
                t = time.perf_counter()
                fn(obs, actions, adv)
                group.optimizer.zero_grad()
                samples.append(time.perf_counter() - t)
            times[label].append(statistics.median(samples))
    for label, rounds in times.items():
        print(f"{label:>9}: {1e3 * statistics.median(rounds):7.1f} ms per minibatch step "
              f"(rounds: {', '.join(f'{1e3 * r:.1f}' for r in rounds)})")
    print(f"compiled / eager: {statistics.median(times['eager']) / statistics.median(times['compiled']):.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
