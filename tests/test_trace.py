"""TraceWriter: column layout, exact round trip, and physics recomputed from the CSV columns alone."""


import numpy as np
import pandas as pd
import pytest
import yaml

from thz_uav import channel, computation, energy
from thz_uav.core import PhysicalActions, SimCore
from thz_uav.params import Params, from_dict, load_params
from thz_uav.trace import MU_COLUMNS, UAV_COLUMNS, TraceWriter, read_params, read_trace

RTOL = 1e-9
K = 2
EPISODE = 7
ZERO_SLOT = 2


def random_actions(core, rng, slot):
    Kc, V, M = core.shape
    a = PhysicalActions(
        w_ul=rng.uniform(0.0, 0.2, (Kc, V, M)),
        w_dl=rng.uniform(0.0, 0.2, (Kc, V, M)),
        p_dl_w=rng.uniform(0.0, 0.5, (Kc, V, M)),
        alpha=rng.uniform(0.0, 1.0, (Kc, V, M)),
        move_m=rng.uniform(-30.0, 30.0, (Kc, V, 2)),
    )
    if slot == ZERO_SLOT:  # some shares and powers exactly 0, and full offloading for some MUs
        a.w_ul[..., ::3] = 0.0
        a.w_dl[..., 1::3] = 0.0
        a.p_dl_w[..., 2::3] = 0.0
        a.p_dl_w[..., ::4] = 0.0
        a.alpha[..., ::2] = 1.0
    return a


def run_episode(out_dir, scenarios=None, seed=123):
    params = load_params("paper", ["scenario.num_slots=5"])
    core = SimCore(params, num_scenarios=K)
    core.reset(seed=seed)
    rng = np.random.default_rng(2024)
    results = []
    with TraceWriter(out_dir, params, scenarios=scenarios) as tw:
        while not core.truncated:
            res = core.step(random_actions(core, rng, core.slot))
            tw.record(res, episode=EPISODE)
            results.append(res)
    return params, results


@pytest.fixture(scope="module")
def trace(tmp_path_factory):
    out = tmp_path_factory.mktemp("trace_all")
    params, results = run_episode(out)
    mu, uav = read_trace(out)
    return out, params, results, mu, uav


def close(actual, expected):
    np.testing.assert_allclose(np.asarray(actual, float), np.asarray(expected, float), rtol=RTOL, atol=0.0)


# --------------------------------------------------------------------------- layout

def test_columns_exactly_as_specified(trace):
    _, _, _, mu, uav = trace
    assert list(mu.columns) == list(MU_COLUMNS) == [
        "episode", "scenario", "slot", "uav", "mu", "uav_x_m", "uav_y_m", "mu_x_m", "mu_y_m", "distance_m",
        "task_bits", "alpha", "w_ul", "w_dl", "p_dl_w", "c_local_hz", "c_mec_hz", "rate_ul_bps", "rate_dl_bps",
        "t_local_s", "t_ul_s", "t_mec_s", "t_dl_s", "delay_s", "e_local_j", "e_ul_j", "e_mec_j", "e_dl_j",
        "arrived", "handover_from"]
    assert list(uav.columns) == list(UAV_COLUMNS) == [
        "episode", "scenario", "slot", "uav", "x_m", "y_m", "speed_mps", "e_fly_j", "energy_j", "delay_sum_s",
        "cost", "excess_w_ul", "excess_w_dl", "excess_power_w", "too_close",
        "served_mus", "arrivals", "departures", "handovers_in", "handovers_out", "blocked", "unserved", "unserved_cost"]


def test_row_counts_and_keys(trace):
    _, params, results, mu, uav = trace
    n_slots = params.scenario.num_slots
    assert len(results) == n_slots
    present = int(results[0].mu_mask.sum())
    assert present == K * params.scenario.num_mus  # every MU is served by some UAV
    assert len(mu) == n_slots * present
    assert len(uav) == n_slots * K * params.scenario.num_uavs
    assert (mu["episode"] == EPISODE).all() and (uav["episode"] == EPISODE).all()
    assert sorted(mu["scenario"].unique()) == list(range(K))
    assert sorted(mu["slot"].unique()) == list(range(n_slots))
    # each MU appears once per (scenario, slot), with its global index
    assert not mu.duplicated(["scenario", "slot", "mu"]).any()
    assert set(mu["mu"]) == set(range(params.scenario.num_mus))
    assert set(uav["too_close"].unique()) <= {0, 1}


def test_values_round_trip_exactly(trace):
    """The CSV holds the very doubles of the SlotResults (repr formatting, round-trip parsing)."""
    _, _, results, mu, uav = trace
    for res in results:
        rows = mu[mu["slot"] == res.slot]
        k, v, m = np.nonzero(res.mu_mask)
        assert (rows["scenario"].to_numpy() == k).all() and (rows["uav"].to_numpy() == v).all()
        assert (rows["mu"].to_numpy() == res.mu_index[k, v, m]).all()
        for col in MU_COLUMNS[9:]:
            assert (rows[col].to_numpy() == getattr(res, col)[k, v, m]).all(), col
        assert (rows["mu_x_m"].to_numpy() == res.mu_xy_m[k, v, m, 0]).all()
        assert (rows["uav_y_m"].to_numpy() == res.uav_xy_m[k, v, 1]).all()
        urows = uav[uav["slot"] == res.slot]
        for col in UAV_COLUMNS[6:14]:
            assert (urows[col].to_numpy() == getattr(res, col).ravel()).all(), col
        assert (urows["x_m"].to_numpy() == res.uav_xy_m[..., 0].ravel()).all()
        assert (urows["too_close"].to_numpy() == res.too_close.ravel().astype(int)).all()


def test_zero_slot_has_zero_allocations(trace):
    _, params, _, mu, _ = trace
    z = mu[mu["slot"] == ZERO_SLOT]
    assert (z["w_ul"] == 0).any() and (z["w_dl"] == 0).any() and (z["p_dl_w"] == 0).any()
    starved = z[(z["w_ul"] == 0) & (z["alpha"] > 0)]
    assert len(starved) and (starved["rate_ul_bps"] == 0).all()
    close(starved["t_ul_s"], starved["alpha"] * starved["task_bits"] / params.channel.rate_floor_bps)


def test_config_round_trips(trace):
    out, params, _, _, _ = trace
    with open(out / "config.yaml", encoding="utf-8") as fh:
        data = yaml.safe_load(fh)
    assert list(data) == ["scenario", "channel", "compute", "uav", "objective", "reward", "actions",
                          "observation", "network", "checks"]  # sort_keys=False
    assert from_dict(Params, data) == params
    assert read_params(out) == params


# --------------------------------------------------------------------------- physics from the CSV alone

def test_trace_consistency_mu(trace):
    _, p, _, mu, _ = trace
    s, ch, c = p.scenario, p.channel, p.compute
    d = channel.distance_m(mu[["uav_x_m", "uav_y_m"]].to_numpy(), mu[["mu_x_m", "mu_y_m"]].to_numpy(), s.altitude_m)
    close(d, mu["distance_m"])
    link = dict(distance_m_=d, gain_ref_lin=ch.gain_ref_lin, absorption_per_m=ch.absorption_per_m,
                noise_w_per_hz=ch.noise_w_per_hz)
    r_ul = channel.thz_rate_bps(mu["w_ul"].to_numpy(), ch.bandwidth_ul_hz, ch.power_ul_w, **link)
    r_dl = channel.thz_rate_bps(mu["w_dl"].to_numpy(), ch.bandwidth_dl_hz, mu["p_dl_w"].to_numpy(), **link)
    close(r_ul, mu["rate_ul_bps"])
    close(r_dl, mu["rate_dl_bps"])

    bits, alpha = mu["task_bits"].to_numpy(), mu["alpha"].to_numpy()
    b_loc, b_mec = computation.local_bits(bits, alpha), computation.offloaded_bits(bits, alpha)
    c_loc, c_mec = mu["c_local_hz"].to_numpy(), mu["c_mec_hz"].to_numpy()
    t_loc = computation.compute_delay_s(b_loc, c.cycles_per_bit_mu, c_loc)
    t_ul = computation.transmit_delay_s(b_mec, r_ul, ch.rate_floor_bps)
    t_mec = computation.compute_delay_s(b_mec, c.cycles_per_bit_uav, c_mec)
    t_dl = computation.transmit_delay_s(computation.result_bits(b_mec, c.result_ratio), r_dl, ch.rate_floor_bps)
    assert c.delay_model == "sequential"
    delay = computation.task_delay_s(t_loc, t_ul, t_mec, t_dl, "sequential")
    for name, val in [("t_local_s", t_loc), ("t_ul_s", t_ul), ("t_mec_s", t_mec), ("t_dl_s", t_dl)]:
        close(val, mu[name])
    close(delay, mu["delay_s"])
    close(t_loc + t_ul + t_mec + t_dl, mu["delay_s"])

    close(computation.compute_energy_j(b_loc, c.cycles_per_bit_mu, c_loc, c.capacitance_mu), mu["e_local_j"])
    close(computation.transmit_energy_j(t_ul, ch.power_ul_w), mu["e_ul_j"])
    close(computation.compute_energy_j(b_mec, c.cycles_per_bit_uav, c_mec, c.capacitance_uav), mu["e_mec_j"])
    close(computation.transmit_energy_j(t_dl, mu["p_dl_w"].to_numpy()), mu["e_dl_j"])

    # budgets (C5, C7, C9) hold after scaling; excess is accounted for in trace_uav
    per_uav = mu.groupby(["scenario", "slot", "uav"])[["w_ul", "w_dl", "p_dl_w"]].sum()
    assert (per_uav["w_ul"] <= 1 + 1e-12).all() and (per_uav["w_dl"] <= 1 + 1e-12).all()
    assert (per_uav["p_dl_w"] <= ch.power_dl_max_w * (1 + 1e-12)).all()


def test_trace_consistency_uav(trace):
    _, p, _, mu, uav = trace
    keys = ["episode", "scenario", "slot", "uav"]
    close(energy.flight_energy_j(uav["speed_mps"].to_numpy(), p.uav, p.scenario.slot_s), uav["e_fly_j"])
    mu_energy = mu[["e_local_j", "e_ul_j", "e_mec_j", "e_dl_j"]].sum(axis=1)
    sums = (mu.assign(mu_energy_j=mu_energy).groupby(keys)[["mu_energy_j", "delay_s"]].sum())
    joined = uav.set_index(keys).join(sums, how="left").fillna({"mu_energy_j": 0.0, "delay_s": 0.0})
    energy_j = joined["e_fly_j"] + joined["mu_energy_j"]
    close(energy_j, joined["energy_j"])
    close(joined["delay_s"], joined["delay_sum_s"])
    eta = p.objective.eta
    close(eta * energy_j + (1 - eta) * joined["delay_s"], joined["cost"])
    # positions agree between the two files and speeds respect C15
    pos = mu.groupby(keys)[["uav_x_m", "uav_y_m"]].first()
    both = joined.join(pos, how="inner")
    assert (both["uav_x_m"] == both["x_m"]).all() and (both["uav_y_m"] == both["y_m"]).all()
    assert (uav["speed_mps"] <= p.uav.speed_max_mps * (1 + 1e-12)).all()
    assert (uav[["excess_w_ul", "excess_w_dl", "excess_power_w"]] >= 0).all().all()


# --------------------------------------------------------------------------- scenario selection

def test_recording_only_scenario_1(tmp_path, trace):
    _, _, _, mu_all, uav_all = trace
    params, results = run_episode(tmp_path, scenarios=[1])
    mu, uav = read_trace(tmp_path)
    assert set(mu["scenario"]) == {1} and set(uav["scenario"]) == {1}
    assert len(mu) == params.scenario.num_slots * int(results[0].mu_mask[1].sum())
    assert len(uav) == params.scenario.num_slots * params.scenario.num_uavs
    # same seed and actions: identical to scenario 1's rows of the full trace
    pd.testing.assert_frame_equal(mu, mu_all[mu_all["scenario"] == 1].reset_index(drop=True))
    pd.testing.assert_frame_equal(uav, uav_all[uav_all["scenario"] == 1].reset_index(drop=True))


def test_scenarios_int_and_bad_index(tmp_path):
    params = load_params("paper", ["scenario.num_slots=5"])
    core = SimCore(params, num_scenarios=K)
    core.reset(seed=0)
    res = core.step(random_actions(core, np.random.default_rng(0), 0))
    with TraceWriter(tmp_path / "one", params, scenarios=0) as tw:
        tw.record(res, episode=0)
    mu, _ = read_trace(tmp_path / "one")
    assert set(mu["scenario"]) == {0}
    tw = TraceWriter(tmp_path / "bad", params, scenarios=[5])
    with pytest.raises(ValueError):
        tw.record(res, episode=0)
    tw.close()
    with pytest.raises(ValueError):
        TraceWriter(tmp_path / "neg", params, scenarios=[-1])
