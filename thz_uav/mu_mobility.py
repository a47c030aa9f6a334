"""How the MUs move (``scenario.mobility``), one object per model, used by the core's population
(:mod:`thz_uav.population`): what each draws at reset and, under the dynamic network, the whole episode's paths.

Each model draws from the generator it is given in a fixed order, so a scenario's draws, and every trace, depend on
its seed only. :data:`MODELS` maps the configuration's names to them; a new model is one class here and one name.
"""
from __future__ import annotations

import numpy as np

from thz_uav import network


class StaticMus:
    """MUs that stay where they were placed (``static``)."""

    moves_in_static_network = False
    """Whether the static network's core moves the MUs slot by slot (by :meth:`reset_steps_m`)."""

    def reset_steps_m(self, rng: np.random.Generator, scenario, num_mus: int) -> np.ndarray | None:
        """A static network's per-slot displacements of its MUs ``[N + 1, U, 2]`` in m, drawn at reset (None: none)."""
        return None

    def network_draws(self, rng: np.random.Generator, scenario, initial_steps_m: np.ndarray, num_new: int) -> tuple:
        """The dynamic network's draws for one scenario's U initial MUs and ``num_new`` arrivals."""
        return ()

    def paths_m(self, scenario, start_xy_m: np.ndarray, draws: list[tuple], arrive_slot: np.ndarray) -> np.ndarray:
        """Every MU's position in every slot ``[N + 1, K, cap, 2]`` from the starts ``[K, cap, 2]`` and each scenario's
        :meth:`network_draws` (its MUs first, the rest padding that never moves)."""
        return np.broadcast_to(start_xy_m, (scenario.num_slots + 1, *start_xy_m.shape))


class RandomWalk(StaticMus):
    """A Gaussian step of standard deviation ``mu_speed_mps`` τ per axis and slot (``random_walk``)."""

    moves_in_static_network = True

    def reset_steps_m(self, rng, scenario, num_mus):
        return rng.normal(0.0, scenario.mu_speed_mps * scenario.slot_s, size=(scenario.num_slots + 1, num_mus, 2))

    def network_draws(self, rng, scenario, initial_steps_m, num_new):
        # the initial U walk as in the static model, the newcomers likewise
        new = rng.normal(0.0, scenario.mu_speed_mps * scenario.slot_s, size=(scenario.num_slots + 1, num_new, 2))
        return (np.concatenate([initial_steps_m, new], axis=1),)

    def paths_m(self, scenario, start_xy_m, draws, arrive_slot):
        steps = np.zeros((scenario.num_slots + 1, *start_xy_m.shape))
        for k, (walk,) in enumerate(draws):
            steps[:, k, :walk.shape[1]] = walk
        return network.random_walk_path_m(start_xy_m, steps, arrive_slot, scenario.area_side_m)


class GaussMarkov(StaticMus):
    """Gauss–Markov speed and heading (``gauss_markov``, the dynamic network only)."""

    def network_draws(self, rng, scenario, initial_steps_m, num_new):
        return network.gauss_markov_draws(rng, initial_steps_m.shape[1] + num_new, scenario.num_slots)

    def paths_m(self, scenario, start_xy_m, draws, arrive_slot):
        s = scenario
        K, cap = start_xy_m.shape[:2]
        mean_heading, noise = np.zeros((K, cap)), np.zeros((s.num_slots + 1, 2, K, cap))
        for k, (heading, scenario_noise) in enumerate(draws):
            n = heading.shape[0]
            mean_heading[k, :n], noise[:, :, k, :n] = heading, scenario_noise
        return network.gauss_markov_path_m(start_xy_m, arrive_slot, mean_heading, noise, s.slot_s, s.area_side_m,
                                           s.gm_memory, s.gm_mean_speed_mps, s.gm_speed_std_mps, s.gm_heading_std_rad)


MODELS = {"static": StaticMus(), "random_walk": RandomWalk(), "gauss_markov": GaussMarkov()}
"""``scenario.mobility`` -> its model."""


def model(name: str) -> StaticMus:
    """The mobility model named ``name``."""
    if name not in MODELS:
        raise ValueError(f"unknown MU mobility '{name}'; choose from {', '.join(MODELS)}")
    return MODELS[name]


__all__ = ["StaticMus", "RandomWalk", "GaussMarkov", "MODELS", "model"]
