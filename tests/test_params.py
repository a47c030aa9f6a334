"""Parameters: the `paper` preset against SPEC's table, overrides with coercion, and every validation error."""


import dataclasses

import pytest

from thz_uav.params import (CONFIG_DIR, RUN_SECTIONS, ConfigError, Params, dotted_keys, load_params, max_mus_any_uav,
                            parse_overrides, validate)


# --------------------------------------------------------------------------- preset vs SPEC

def test_paper_preset_equals_defaults():
    assert load_params("paper") == Params()
    assert load_params(CONFIG_DIR / "paper.yaml") == Params()
    assert validate(Params()) == Params()


def test_preset_covers_every_field():
    import yaml
    data = yaml.safe_load((CONFIG_DIR / "paper.yaml").read_text())
    in_file = [f"{sec}.{k}" for sec, body in data.items() if isinstance(body, dict) and sec not in RUN_SECTIONS
               for k in body]
    assert sorted(in_file) == sorted(dotted_keys(Params))


def test_preset_covers_every_run_field():
    import yaml

    from agents.config import RunConfig
    data = yaml.safe_load((CONFIG_DIR / "paper.yaml").read_text())
    in_file = [f"{sec}.{k}" for sec, body in data.items() if isinstance(body, dict) for k in body]
    in_file += [k for k, v in data.items() if not isinstance(v, dict)]
    assert sorted(in_file) == sorted(dotted_keys(RunConfig))


@pytest.mark.parametrize("key, value", [
    ("scenario.num_uavs", 3), ("scenario.num_mus", 50), ("scenario.area_side_m", 500.0),
    ("scenario.altitude_m", 50.0), ("scenario.num_slots", 100), ("scenario.slot_s", 1.0),
    ("scenario.cluster_std_m", 60.0), ("scenario.task_bits_min", 1e9), ("scenario.task_bits_max", 3e9),
    ("channel.bandwidth_ul_hz", 0.2e12), ("channel.bandwidth_dl_hz", 0.2e12),
    ("channel.noise_dbm_per_hz", -175.0), ("channel.gain_ref_db", -40.0), ("channel.absorption_per_m", 0.005),
    ("channel.power_ul_w", 0.5), ("channel.power_dl_max_w", 5.0), ("channel.rate_min_bps", 0.05e12),
    ("compute.cycles_per_bit_mu", 0.2), ("compute.cycles_per_bit_uav", 0.2), ("compute.cpu_min_hz", 0.1e9),
    ("compute.cpu_mu_max_hz", 1e9), ("compute.cpu_uav_max_hz", 20e9), ("compute.capacitance_mu", 1e-28),
    ("compute.capacitance_uav", 1e-28), ("compute.result_ratio", 0.2), ("compute.delay_model", "sequential"),
    ("uav.speed_max_mps", 20.0), ("uav.separation_min_m", 20.0), ("uav.flight_model", "rotary"),
    ("uav.blade_power_w", 79.86), ("uav.induced_power_w", 88.63), ("uav.tip_speed_mps", 120.0),
    ("uav.induced_velocity_mps", 4.03), ("uav.fuselage_drag_ratio", 0.6), ("uav.air_density_kg_per_m3", 1.225),
    ("uav.rotor_solidity", 0.05), ("uav.rotor_area_m2", 0.503),
    ("uav.fixed_wing_c1", 9.26e-4), ("uav.fixed_wing_c2", 2250.0),
    ("objective.eta", 0.05), ("scenario.placement", "clusters"), ("scenario.association", "cluster"),
    ("reward.basis", "utility"),
])
def test_paper_preset_matches_spec_table(key, value):
    section, name = key.split(".")
    got = getattr(getattr(load_params("paper"), section), name)
    assert got == value and type(got) is type(value)


def test_derived_properties_of_defaults():
    ch = Params().channel
    assert ch.noise_w_per_hz == pytest.approx(10 ** ((-175 - 30) / 10), rel=1e-14)  # 3.1623e-21 W/Hz
    assert ch.gain_ref_lin == pytest.approx(1e-4, rel=1e-14)                        # −40 dB


def test_derived_properties_follow_overrides():
    p = load_params("paper", ["channel.noise_dbm_per_hz=-174", "channel.gain_ref_db=-30"])
    assert p.channel.noise_w_per_hz == pytest.approx(10 ** -20.4, rel=1e-14)
    assert p.channel.gain_ref_lin == pytest.approx(1e-3, rel=1e-14)
    assert Params().replace(**{"channel.gain_ref_db": -20}).channel.gain_ref_lin == pytest.approx(1e-2)


def test_params_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        Params().scenario.num_uavs = 4


# --------------------------------------------------------------------------- overrides

def test_overrides_as_dict_and_strings_agree():
    a = load_params("paper", {"scenario.num_mus": 20, "channel.absorption_per_m": 0.01})
    b = load_params("paper", ["scenario.num_mus=20", "channel.absorption_per_m = 0.01"])
    assert a == b
    assert a.scenario.num_mus == 20 and a.channel.absorption_per_m == 0.01
    assert a.scenario.num_uavs == 3  # untouched


def test_string_coercion():
    p = load_params("paper", ["scenario.num_uavs=4", "scenario.num_mus=60", "compute.cpu_mu_max_hz=2e9",
                              "uav.flight_model=paper", "reward.basis=delta", "scenario.num_slots=10.0"])
    assert p.scenario.num_uavs == 4 and type(p.scenario.num_uavs) is int        # "3"-style → int
    assert p.compute.cpu_mu_max_hz == 2e9 and type(p.compute.cpu_mu_max_hz) is float  # "2e9" → float
    assert p.scenario.num_slots == 10 and type(p.scenario.num_slots) is int     # integral float → int
    assert p.uav.flight_model == "paper" and p.reward.basis == "delta"
    q = load_params("paper", {"channel.rate_floor_bps": "1e9", "objective.eta": "0", "scenario.num_mus": "51"})
    assert q.channel.rate_floor_bps == 1e9 and type(q.channel.rate_floor_bps) is float
    assert q.objective.eta == 0.0 and type(q.objective.eta) is float             # "0" → float for a float field
    assert q.scenario.num_mus == 51 and type(q.scenario.num_mus) is int


def test_parse_overrides():
    assert parse_overrides(["a.b=1", " c = x=y "]) == {"a.b": "1", "c": "x=y"}


def test_replace_returns_validated_copy():
    p = Params()
    q = p.replace(**{"objective.eta": 0.5})
    assert q.objective.eta == 0.5 and p.objective.eta == 0.05
    with pytest.raises(ConfigError, match=r"objective\.eta: η = 2\.0 must lie in \[0, 1\]"):
        p.replace(**{"objective.eta": 2.0})
    with pytest.raises(ConfigError, match=r"did you mean 'scenario\.num_mus'"):
        p.replace(**{"scenario.nummus": 20})


def test_to_dict_round_trips_through_overrides():
    d = Params().to_dict()
    assert d["channel"]["absorption_per_m"] == 0.005
    flat = {f"{s}.{k}": v for s, body in d.items() for k, v in body.items()}
    assert load_params("paper", flat) == Params()


def test_max_mus_any_uav():
    s = Params().scenario
    assert max_mus_any_uav(s) == 17  # ceil(50 / 3)
    assert max_mus_any_uav(dataclasses.replace(s, association="nearest")) == 50


def test_nearest_association_ok_with_large_enough_m():
    p = load_params("paper", {"scenario.association": "nearest", "scenario.max_mus_per_uav": 50})
    assert p.scenario.association == "nearest"
    p = load_params("paper", {"scenario.placement": "uniform", "scenario.association": "nearest",
                              "scenario.max_mus_per_uav": 50})
    assert p.scenario.placement == "uniform"


def test_parallel_with_cvxpy_is_accepted():
    p = load_params("paper", {"compute.delay_model": "parallel", "compute.p11_solver": "cvxpy"})
    assert p.compute.delay_model == "parallel"


def test_boundary_values_accepted():
    load_params("paper", {"objective.eta": 0.0})
    load_params("paper", {"objective.eta": 1.0})
    load_params("paper", {"scenario.max_mus_per_uav": 17})                 # exactly ceil(50/3)
    load_params("paper", {"compute.cpu_uav_max_hz": 1.7e9})                # exactly 17 × 0.1 GHz
    load_params("paper", {"scenario.task_bits_min": 3e9})                  # min = max
    load_params("paper", {"channel.absorption_per_m": 0.0})                # free space
    load_params("paper", {"scenario.num_mus": 3})                          # U = V


# --------------------------------------------------------------------------- validation errors

@pytest.mark.parametrize("overrides, message", [
    ({"scenario.num_uavs": 0}, r"scenario\.num_uavs: must be positive and finite, got 0"),
    ({"scenario.area_side_m": -1}, r"scenario\.area_side_m: must be positive and finite, got -1"),
    ({"scenario.num_mus": -5}, r"scenario\.num_mus: must be positive"),
    ({"scenario.max_mus_per_uav": 0}, r"scenario\.max_mus_per_uav: must be positive"),
    ({"scenario.altitude_m": 0.0}, r"scenario\.altitude_m: must be positive"),
    ({"scenario.slot_s": float("inf")}, r"scenario\.slot_s: must be positive and finite, got inf"),
    ({"channel.bandwidth_ul_hz": 0}, r"channel\.bandwidth_ul_hz: must be positive"),
    ({"channel.power_dl_max_w": -5}, r"channel\.power_dl_max_w: must be positive"),
    ({"uav.speed_max_mps": 0}, r"uav\.speed_max_mps: must be positive"),
    ({"channel.absorption_per_m": -0.001}, r"channel\.absorption_per_m: must be ≥ 0 and finite"),
    ({"reward.xi": -1}, r"reward\.xi: must be ≥ 0"),
    ({"channel.noise_dbm_per_hz": float("nan")}, r"channel\.noise_dbm_per_hz: must be finite, got nan"),
    ({"scenario.num_mus": 2}, r"scenario\.num_mus: U = 2 < V = 3: every UAV needs at least one MU"),
    ({"scenario.num_uavs": 60}, r"U = 50 < V = 60"),
    ({"scenario.max_mus_per_uav": 16},
     r"scenario\.max_mus_per_uav: M = 16 is smaller than the 17 MUs one UAV can get "
     r"\(scenario.num_mus U = 50, scenario.num_uavs V = 3, association 'cluster'\); set scenario\.max_mus_per_uav=17 or more"),
    ({"scenario.association": "nearest"},
     r"M = 20 is smaller than the 50 MUs one UAV can get \(scenario.num_mus U = 50, scenario.num_uavs V = 3, association 'nearest'\)"),
    ({"scenario.association": "nearest", "scenario.max_mus_per_uav": 49}, r"M = 49 is smaller than the 50 MUs"),
    ({"compute.cpu_uav_max_hz": 1e9},
     r"compute\.cpu_uav_max_hz: a UAV may serve 17 MUs, which need 17 × C_min = 1\.7e\+09 Hz > C_v\^max = 1e\+09 Hz"),
    ({"compute.cpu_min_hz": 2e9, "compute.cpu_uav_max_hz": 1e12},
     r"compute\.cpu_min_hz: C_min = 2000000000\.0 Hz exceeds compute\.cpu_mu_max_hz"),
    ({"objective.eta": 1.5}, r"objective\.eta: η = 1\.5 must lie in \[0, 1\]"),
    ({"objective.eta": -0.1}, r"objective\.eta: η = -0\.1 must lie in \[0, 1\]"),
    ({"objective.eta": float("nan")}, r"objective\.eta: η = nan must lie in \[0, 1\]"),
    ({"compute.delay_model": "fast"}, r"compute\.delay_model: 'fast' is not one of sequential, parallel"),
    ({"uav.flight_model": "jet"}, r"uav\.flight_model: 'jet' is not one of rotary, paper"),
    ({"scenario.placement": "grid"}, r"scenario\.placement: 'grid' is not one of clusters, uniform"),
    ({"scenario.association": "random"}, r"scenario\.association: 'random' is not one of cluster, nearest"),
    ({"scenario.mobility": "fly"}, r"scenario\.mobility: 'fly' is not one of static, random_walk"),
    ({"compute.p11_solver": "scipy"}, r"compute\.p11_solver: 'scipy' is not one of exact, cvxpy"),
    ({"reward.basis": "foo"}, r"reward\.basis: 'foo' is not one of delta, utility"),
    ({"scenario.placement": "uniform"},
     r"scenario\.association: 'cluster' association needs scenario\.placement=clusters"),
    ({"scenario.task_bits_min": 4e9},
     r"scenario\.task_bits_min: 4000000000\.0 > scenario\.task_bits_max = 3000000000\.0; swap them"),
    ({"compute.result_ratio": 1.5}, r"compute\.result_ratio: δ = 1\.5 must lie in \(0, 1\]"),
    ({"uav.separation_min_m": 300}, r"uav\.separation_min_m: L_min = 300\.0 m does not fit the 500\.0 m area"),
    ({"channel.absorbtion_per_m": 0.01},
     r"unknown configuration key 'channel\.absorbtion_per_m'; did you mean 'channel\.absorption_per_m'\?"),
    ({"scenario.nummus": 3}, r"unknown configuration key 'scenario\.nummus'; did you mean 'scenario\.num_mus'\?"),
    ({"bogus.x": 1}, r"unknown configuration key 'bogus\.x'"),
    ({"bogus": 1}, r"unknown configuration key 'bogus'; valid keys: scenario\.num_uavs, "),
    ({"scenario.num_uavs.x": 1}, r"unknown configuration key 'scenario\.num_uavs\.x'"),
    ({"channel": 3}, r"'channel' is a section; set one of its keys, e\.g\. channel\.bandwidth_ul_hz=\.\.\."),
    ({"scenario.num_uavs": 2.5}, r"scenario\.num_uavs: expected int, got 2\.5"),
    ({"scenario.num_uavs": True}, r"scenario\.num_uavs: expected int, got True"),
    ({"channel.power_ul_w": "loud"}, r"channel\.power_ul_w: expected float, got 'loud'"),
])
def test_validation_errors(overrides, message):
    with pytest.raises(ConfigError, match=message):
        load_params("paper", overrides)
    with pytest.raises(ConfigError, match=message):  # the same through Params.replace
        Params().replace(**overrides)


@pytest.mark.parametrize("items, message", [
    (["scenario.num_uavs"], r"override 'scenario\.num_uavs' is not of the form key=value"),
    (["channel=3"], r"'channel' is a section; set one of its keys"),
    (["scenario.num_uavs=abc"], r"scenario\.num_uavs: expected int, got 'abc'"),
    (["scenario.num_uavs=2.5"], r"scenario\.num_uavs: expected int, got 2\.5"),
    (["scenario.num_uavs=0"], r"scenario\.num_uavs: must be positive"),
    (["channel.absorbtion_per_m=0.01"], r"did you mean 'channel\.absorption_per_m'"),
    (["objective.eta=1.01"], r"η = 1\.01 must lie in \[0, 1\]"),
])
def test_string_override_errors(items, message):
    with pytest.raises(ConfigError, match=message):
        load_params("paper", items)


def test_config_error_is_value_error():
    assert issubclass(ConfigError, ValueError)


# --------------------------------------------------------------------------- presets and files

def test_unknown_preset_name():
    with pytest.raises(ConfigError, match=r"no preset named 'nonexistent'; available: .*paper"):
        load_params("nonexistent")


def test_missing_yaml_path(tmp_path):
    with pytest.raises(ConfigError, match=r"config file '.*missing\.yaml' does not exist"):
        load_params(tmp_path / "missing.yaml")


def test_yaml_file_partial_uses_defaults(tmp_path):
    path = tmp_path / "small.yaml"
    path.write_text("scenario:\n  num_mus: 20\nseed: 3\ntrain:\n  steps: 10\n")  # run sections are ignored
    p = load_params(path)
    assert p.scenario.num_mus == 20 and p.channel == Params().channel


def test_yaml_file_unknown_section(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("scenarios:\n  num_mus: 20\n")
    with pytest.raises(ConfigError, match=r"unknown configuration key 'scenarios'; did you mean 'scenario"):
        load_params(path)


def test_yaml_file_unknown_key_in_section(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("channel:\n  absorbtion_per_m: 0.01\n")
    with pytest.raises(ConfigError, match=r"did you mean 'channel\.absorption_per_m'"):
        load_params(path)


def test_yaml_file_section_given_as_value(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("channel: 3\n")
    with pytest.raises(ConfigError, match=r"channel: expected a section \(mapping\), got 3"):
        load_params(path)


def test_yaml_file_not_a_mapping(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match=r"expected a mapping of sections at the top level"):
        load_params(path)


def test_yaml_file_is_validated(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("objective:\n  eta: 3\n")
    with pytest.raises(ConfigError, match=r"η = 3\.0 must lie in \[0, 1\]"):
        load_params(path)


def test_the_move_centre_cannot_act_without_churn_and_a_run_before_it_flew_its_own_centroid():
    """``actions.move_centre`` changes nothing where no MU arrives, leaves or hands over (:func:`effective` makes two
    such parameter sets equal, so cached static runs stay cached), and a run folder or checkpoint written before the
    key existed is read as ``own``, what it flew."""
    from agents.config import effective_config, load_run_config, run_config_from_dict
    from thz_uav.params import churns, effective

    for preset, extra in (("paper", []), ("paper", ["scenario.mobility=gauss_markov"])):
        own, demand = (load_params(preset, [*extra, f"actions.move_centre={c}"]) for c in ("own", "demand"))
        assert not churns(own) and effective(own) == effective(demand)
    own, demand = (load_params("dynamic", [f"actions.move_centre={c}"]) for c in ("own", "demand"))
    assert churns(own) and effective(own) != effective(demand)
    for preset, same in (("paper", True), ("dynamic", False)):  # a cached job's config.yaml against its arguments
        own, demand = (effective_config(load_run_config(preset, [f"actions.move_centre={c}"]))
                       for c in ("own", "demand"))
        assert (own == demand) is same
    data = run_config_from_dict({}).to_dict()  # stands for a config.yaml without the key
    del data["actions"]["move_centre"]
    assert run_config_from_dict(data).params.actions.move_centre == "own"
    assert load_params("dynamic").actions.move_centre == "demand"


def test_the_observed_centre_cannot_act_where_the_frames_centre_is_the_own_centroid():
    """``observation.centre`` is made inert by :func:`effective` without churn or under ``move_centre=own``."""
    from thz_uav.params import effective

    for preset, extra in (("paper", []), ("dynamic", ["actions.move_centre=own"])):
        own, frame = (load_params(preset, [*extra, f"observation.centre={c}"]) for c in ("own", "frame"))
        assert effective(own) == effective(frame)
    own, frame = (load_params("dynamic", [f"observation.centre={c}"]) for c in ("own", "frame"))
    assert effective(own) != effective(frame)
