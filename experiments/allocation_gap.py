"""Where a trained run's allocation loses to the exact per-slot one: its MU cost split into α and the resources.

    python experiments/allocation_gap.py wide_clusters runs/suite_paper/wide_clusters__s0 [--episodes 3]

The run acts on the suite scenario's evaluation episodes (seed ``eval_seed`` of ``suite.yaml``). On every slot, at the
run's own UAV positions and tasks, the MU part of the cost (flight left out) is evaluated under:

- ``learned``: the run's allocation (its α, shares and powers; the CPU frequencies by P1.1, as the core does);
- ``learned α, exact resources``: the run's α with the shares, powers and frequencies the reference's blocks solve
  for that α (``w_ul``, ``w_dl``, ``power``, ``cpu`` iterated to convergence, α fixed);
- one resource exact: the run's allocation with one of ``w_ul``, ``w_dl`` or ``power`` replaced by its exact block
  given the run's other choices;
- ``reference``: the reference's BCD optimum (:meth:`OptimizationReference.solve_slot`).

So ``learned − learned α, exact resources`` is what the share and power agents lose, and ``learned α, exact
resources − reference`` what α loses. ``reference`` plus the run's flight, against `optimization`'s cost on the same
episodes (the suite's cache), is what the flight leaves if α were exact. Prints each as a cost per slot and in % of
the reference's MU cost, with a 95 % CI over episodes, the α agreement, and how sure the α policy was (its Bernoulli
probability of offloading) where it agrees with the reference and where it does not. Writes nothing.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch
from gymnasium import spaces

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents.evaluation import episode_slots, load_run  # noqa: E402
from agents.reproduce.suite import SUITE, scenario_params  # noqa: E402
from thz_uav.metrics import ci95  # noqa: E402
from thz_uav.reference import OptimizationReference  # noqa: E402

VARIANTS = ("learned", "exact w_ul", "exact w_dl", "exact power", "learned α, exact resources", "reference")


class AlphaProbabilities:
    """Records the α agent's offloading probabilities ``[rows, M]`` on every call of its deterministic predict
    (``agents.evaluation.model_predict`` wrapped while the run is loaded; the actions are unchanged)."""

    def __init__(self):
        self.last: np.ndarray | None = None

    def install(self):
        import agents.evaluation as evaluation

        original = evaluation.model_predict

        def model_predict(model, normalizer):
            predict = original(model, normalizer)
            if not isinstance(model.action_space, spaces.MultiBinary):
                return predict

            def recording(obs):
                tensors = {k: torch.as_tensor(v) for k, v in normalizer(obs).items()}
                with torch.no_grad():
                    self.last = model.policy.get_distribution(tensors).distribution.probs.cpu().numpy()
                return predict(obs)
            return recording
        evaluation.model_predict = model_predict
        return original


def allocation_state(ref: OptimizationReference, g, r) -> dict:
    """The run's allocation of slot ``r`` as the reference's internal state (frequencies by P1.1)."""
    alpha = np.where(g["mask"], np.asarray(r.alpha, dtype=np.float64).reshape(g["mask"].shape), 0.0)
    shape = g["mask"].shape
    st = {"alpha": alpha, "w_ul": np.reshape(r.w_ul, shape).astype(np.float64),
          "w_dl": np.reshape(r.w_dl, shape).astype(np.float64), "p": np.reshape(r.p_dl_w, shape).astype(np.float64)}
    c_in, c_mec = ref._p11(g, alpha)
    return {**st, "c_in": c_in, "c_mec": c_mec}


def _exact_resources(ref: OptimizationReference, g, st: dict, iterations: int = 30) -> dict:
    """The resource blocks of the reference iterated with α fixed, each step kept only where it lowers the cost."""
    cost = ref._cost(g, st)
    for _ in range(iterations):
        start = cost
        for block in (ref._block_w_ul, ref._block_w_dl, ref._block_power, ref._block_cpu):
            new = block(g, st)
            new_cost = ref._cost(g, new)
            better = new_cost < cost
            st = {k: np.where(better[..., None], new[k], v) for k, v in st.items()}
            cost = np.where(better, new_cost, cost)
        if np.all((start - cost) <= 1e-9 * np.abs(start)):
            break
    return st


def slot_costs(ref: OptimizationReference, r) -> dict[str, np.ndarray]:
    """Each episode's network MU cost ``[K]`` of one slot under each of :data:`VARIANTS`, and the α agreement."""
    K, V, M = r.mu_mask.shape
    g = ref._geometry(np.reshape(r.distance_m, (-1, M)), np.reshape(r.task_bits, (-1, M)), np.reshape(r.mu_mask, (-1, M)))
    st = allocation_state(ref, g, r)

    def network(cost):
        return np.reshape(cost, (K, V)).sum(axis=-1)

    out = {"learned": network(ref._cost(g, st))}
    for name, block in (("exact w_ul", ref._block_w_ul), ("exact w_dl", ref._block_w_dl),
                        ("exact power", ref._block_power)):
        out[name] = network(ref._cost(g, block(g, st)))
    out["learned α, exact resources"] = network(ref._cost(g, _exact_resources(ref, g, st)))
    sol = ref.solve_slot(r.distance_m, r.task_bits, r.mu_mask)
    out["reference"] = np.reshape(sol["cost"], (K, V)).sum(axis=-1)
    m = np.asarray(r.mu_mask, dtype=bool)
    same = (np.asarray(r.alpha) > 0.5) == (sol["alpha"].reshape(K, V, M) > 0.5)
    out["_same"] = same
    out["agree"] = np.array([same[k][m[k]].mean() if m[k].any() else 1.0 for k in range(K)])
    learned_off, ref_off = np.asarray(r.alpha) > 0.5, sol["alpha"].reshape(K, V, M) > 0.5
    out["learned offloads, reference not"] = (m & learned_off & ~ref_off).sum(axis=(1, 2)).astype(float)
    out["reference offloads, learned not"] = (m & ~learned_off & ref_off).sum(axis=(1, 2)).astype(float)
    out["MUs"] = m.sum(axis=(1, 2)).astype(float)
    out["flight"] = ref.params.objective.eta * np.asarray(r.e_fly_j, dtype=np.float64).sum(axis=-1)
    return out


def suite_runs_parser(doc: str) -> argparse.ArgumentParser:
    """The command line of a script that acts with trained runs on a suite scenario's first evaluation episodes."""
    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenario", help="the scenario of agents/reproduce/suite.yaml the runs were trained on (checked)")
    parser.add_argument("runs", type=Path, nargs="+")
    parser.add_argument("--episodes", type=int, default=3)
    return parser


def check_scenario(cfg, run: Path, scenario: str) -> None:
    """Warn where ``run`` (its config ``cfg``) was not trained on the suite's ``scenario``."""
    if cfg.params != scenario_params(scenario):
        print(f"warning: {run} was not trained on the suite's {scenario} (its simulator settings differ)")


def main(argv=None) -> int:
    args = suite_runs_parser(__doc__).parse_args(argv)
    torch.set_num_threads(1)
    probs = AlphaProbabilities()
    import agents.evaluation as evaluation

    for run in args.runs:
        original = probs.install()
        try:
            cfg, agents = load_run(run)
        finally:
            evaluation.model_predict = original
        check_scenario(cfg, run, args.scenario)
        ref = OptimizationReference(cfg.params)
        slots, sure = [], {"agree": [], "disagree": []}
        for r in episode_slots(cfg.params, agents, args.episodes, SUITE["eval_seed"]):
            slots.append(slot_costs(ref, r))
            if probs.last is not None:
                p_off = probs.last.reshape(r.mu_mask.shape)
                same = slots[-1].pop("_same")
                m = np.asarray(r.mu_mask, dtype=bool)
                sure["agree"].append(p_off[m & same])
                sure["disagree"].append(p_off[m & ~same])
            else:
                slots[-1].pop("_same")
        per_episode = {k: np.mean([s[k] for s in slots], axis=0) for k in slots[0]}  # [episodes], per slot
        _report(run, per_episode, len(slots))
        _against_optimization(args.scenario, per_episode)
        wrong = np.array([s["learned offloads, reference not"] + s["reference offloads, learned not"] for s in slots])
        cut = min(20, len(slots))
        print(f"  disagreements per slot and episode: slots 0–{cut - 1} {wrong[:cut].mean():.2f}, "
              f"slots {cut}–{len(slots) - 1} {wrong[cut:].mean() if len(slots) > cut else float('nan'):.2f}")
        if sure["agree"]:
            for k in ("agree", "disagree"):
                p_off = np.concatenate(sure[k])
                margin = np.abs(p_off - 0.5)
                print(f"  α probability where the policy {'agrees' if k == 'agree' else 'disagrees'} with the reference "
                      f"({p_off.size} MU slots): |p − 0.5| median {np.median(margin):.3f}, below 0.1 for "
                      f"{100 * np.mean(margin < 0.1):.0f} %, above 0.4 for {100 * np.mean(margin > 0.4):.0f} %")
    return 0


def _against_optimization(scenario: str, e: dict[str, np.ndarray]) -> None:
    """The cost per slot with the exact allocation at the run's own flight (the reference's MU cost at its positions
    plus its flight) against `optimization`'s own on the same episodes, as the suite cached it: what the flight alone
    leaves between the run and `optimization` if α were exact."""
    import json

    cache = Path(__file__).resolve().parent.parent / "results" / "suite" / "scenarios" / f"{scenario}.json"
    if not cache.exists():
        return
    opt = np.asarray(json.loads(cache.read_text())["methods"]["optimization"]["cost"][:len(e["reference"])])
    exact = e["reference"] + e["flight"]
    mean, half, _ = ci95((exact - opt) / opt.mean())
    print(f"  the run's flight with the exact allocation {exact.mean():.4f} per slot (flight {e['flight'].mean():.4f}), "
          f"`optimization` {opt.mean():.4f} on the same episodes: {100 * mean:+.3f} % ± {100 * half:.3f}")


def _report(run: Path, e: dict[str, np.ndarray], slots: int) -> None:
    ref = e["reference"]
    print(f"{run}: {len(ref)} episodes of {slots} slots (the suite's seed {SUITE['eval_seed']}); "
          f"α agreement with the reference {e['agree'].mean():.3f}")
    for k in VARIANTS:
        mean, half, _ = ci95((e[k] - ref) / ref.mean())
        print(f"  {k:28s} {e[k].mean():9.4f} per slot   above the reference {100 * mean:+.3f} % ± {100 * half:.3f}")
    print(f"  per slot: {e['MUs'].mean():.1f} MUs; the learned α offloads where the reference does not: "
          f"{e['learned offloads, reference not'].mean():.2f}, the reverse: {e['reference offloads, learned not'].mean():.2f}")
    resources = (e["learned"] - e["learned α, exact resources"]).mean() / ref.mean()
    alpha = (e["learned α, exact resources"] - ref).mean() / ref.mean()
    print(f"  of the reference's MU cost: the shares and powers lose {100 * resources:+.3f} %, α {100 * alpha:+.3f} %")


if __name__ == "__main__":
    sys.exit(main())
