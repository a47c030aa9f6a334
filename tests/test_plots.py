"""The figure scripts of plots/: each draws a non-empty PNG and PDF from tiny run and evaluation folders."""
import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

TINY = ["--total-steps", "480", "--set", "scenario.num_slots=10", "--set", "train.rollout_transitions=240",
        "--set", "train.batch_size=48", "--set", "eval.episodes=2", "--no-progress"]


@pytest.fixture(scope="session")
def folders(tmp_path_factory):
    """Tiny rmappo (two seeds), gmappo and fixed-α runs, and an evaluation of them with the baselines."""
    import evaluate
    import train

    root = tmp_path_factory.mktemp("plots")
    runs = {
        "rmappo": root / "rmappo_s0",
        "rmappo_s1": root / "rmappo_s1",
        "gmappo": root / "gmappo",
        "fixed_alpha_0.3": root / "alpha03",
    }
    extra = {"rmappo": [], "rmappo_s1": ["--seed", "1"], "gmappo": ["--algo", "gmappo"],
             "fixed_alpha_0.3": ["--algo", "fixed_alpha", "--alpha", "0.3"]}
    for key, run_dir in runs.items():
        assert train.main(["--run-dir", str(run_dir), *extra[key], *TINY]) == 0
    eval_dir = root / "eval"
    assert evaluate.main([*map(str, runs.values()), "--episodes", "2", "--trace-episodes", "2",
                          "--out", str(eval_dir)]) == 0
    return {"runs": runs, "eval": eval_dir, "out": root / "out", "root": root}


def check(paths):
    assert [p.suffix for p in paths] == [".png", ".pdf"]
    for p in paths:
        assert p.exists() and p.stat().st_size > 1000, p


def test_fig06_rewards(folders):
    from plots.fig06_rewards import load_rewards, plot_rewards

    runs = folders["runs"]
    dirs = [runs["rmappo"], runs["rmappo_s1"], runs["gmappo"]]
    check(plot_rewards(dirs, folders["out"], smooth=2))
    check(plot_rewards(dirs, folders["out"], cumulative=True))
    curves = load_rewards(dirs, cumulative=True)
    assert {a for m, a in curves if m == "rmappo"} == {"w_ul", "w_dl", "power", "alpha", "move"}
    assert ("gmappo", "gmappo") in curves
    episodes, values = curves[("rmappo", "move")]
    history = pd.read_csv(runs["rmappo"] / "history.csv")
    assert values.shape == (2, len(episodes))
    np.testing.assert_allclose(values[0], np.cumsum(history["move/reward"].to_numpy()[: len(episodes)]))


def test_fig07_violins(folders):
    from plots.fig07_violins import plot_violins

    check(plot_violins(folders["eval"], folders["out"]))
    check(plot_violins(folders["runs"]["rmappo"], folders["out"], name="fig07_from_run"))


def test_fig08_utility(folders):
    from plots.data import per_slot_curves, read_per_slot
    from plots.fig08_utility import plot_utility

    check(plot_utility(folders["eval"], folders["out"]))
    per_slot = read_per_slot(folders["eval"])
    slots, mean, half, n = per_slot_curves(per_slot, "utility", ["rmappo"])["rmappo"]
    assert n == 4  # two runs × two episodes
    rows = per_slot[per_slot["method"] == "rmappo"]
    np.testing.assert_allclose(mean, rows.groupby("slot")["utility"].mean().to_numpy())
    assert np.all(half > 0)


def test_fig09_allocation(folders):
    from plots.fig09_allocation import allocation_rows, plot_allocation

    check(plot_allocation(folders["eval"], folders["out"], uav=1, slot=3, episode=0))
    rows, slot, p_max = allocation_rows(folders["eval"], uav=1, slot=None, episode=1)
    assert slot == 9 and p_max == 5.0
    assert rows["distance_m"].is_monotonic_increasing and (rows["uav"] == 1).all()
    with pytest.raises(ValueError):
        allocation_rows(folders["eval"], episode=7)


def test_fig10_rates(folders):
    from plots.fig10_rates import plot_rates, rate_improvements, rate_table

    check(plot_rates(folders["eval"], folders["out"], verbose=False))
    check(plot_rates(folders["eval"], folders["out"], slot=4, uav=0, same_geometry=True, verbose=False))
    table = rate_table(folders["eval"], same_geometry=True)
    assert len(table) == 50 and (table.to_numpy() > 0).all()
    gains = rate_improvements(table)
    assert set(gains) == {"fair_alloc", "random_alloc"}
    ours, fair = table[("rmappo", "ul")].mean(), table[("fair_alloc", "ul")].mean()
    assert gains["fair_alloc"]["ul"] == pytest.approx((ours - fair) / fair)
    assert set(rate_improvements(rate_table(folders["eval"]))) == {"fairness_all", "random"}


def test_fig10_fair_rates_match_fairness_all_trace(folders):
    """The same-geometry fair allocation on Fairness_All's own positions reproduces its traced rates."""
    from plots.fig10_rates import _same_geometry
    from plots.data import read_trace
    from thz_uav.trace import read_params

    mu, _, folder = read_trace(folders["eval"], "fairness_all")
    fair = _same_geometry(mu, read_params(folder), seed=0)["fair_alloc"]
    np.testing.assert_allclose(fair["rate_ul_bps"], mu["rate_ul_bps"], rtol=1e-5)
    np.testing.assert_allclose(fair["rate_dl_bps"], mu["rate_dl_bps"], rtol=1e-5)


def test_fig11_alpha(folders):
    from plots.fig11_alpha import plot_alpha

    check(plot_alpha(folders["eval"], folders["out"]))
    with pytest.raises(ValueError):
        plot_alpha(folders["eval"], folders["out"], mu=10_000)


def test_fig12_alpha_utility(folders):
    from plots.data import read_per_slot
    from plots.fig12_alpha_utility import alpha_improvements, plot_alpha_utility

    check(plot_alpha_utility(folders["eval"], folders["out"], verbose=False))
    per_slot = read_per_slot(folders["eval"])
    gains = alpha_improvements(per_slot)
    assert list(gains) == ["fixed_alpha_0.3"]
    ours = per_slot.loc[per_slot["method"] == "rmappo", "cost"].mean()
    fixed = per_slot.loc[per_slot["method"] == "fixed_alpha_0.3", "cost"].mean()
    assert gains["fixed_alpha_0.3"]["improvement"] == pytest.approx((fixed - ours) / fixed)


def test_fig13_trajectories(folders):
    from plots.fig13_trajectories import plot_trajectories

    check(plot_trajectories(folders["eval"], folders["out"], episode=1))
    check(plot_trajectories(folders["runs"]["gmappo"], folders["out"], name="fig13_gmappo_run"))


def test_fig_gap(folders, tmp_path):
    from plots.fig_gap import cost_gaps, plot_gap

    check(plot_gap(folders["eval"], folders["out"], verbose=False))
    check(plot_gap(folders["eval"], folders["out"], ci="paired", name="fig_gap_paired", verbose=False))
    used, gaps = cost_gaps(folders["eval"])
    assert used == "fairness_all" and "fairness_all" not in gaps and "rmappo" in gaps
    # with an optimisation reference in summary.csv
    summary = pd.read_csv(folders["eval"] / "summary.csv")
    ref = summary[summary["method"] == "fairness_all"].assign(method="optimization")
    ref.loc[ref["metric"] == "cost", "mean"] = 40.0
    (tmp_path / "ev").mkdir()
    pd.concat([summary, ref]).to_csv(tmp_path / "ev" / "summary.csv", index=False)
    used, gaps = cost_gaps(tmp_path / "ev")
    c = summary.query("method == 'rmappo' and metric == 'cost'")["mean"].item()
    assert used == "optimization" and gaps["rmappo"][0] == pytest.approx(c / 40.0 - 1.0)
    check(plot_gap(tmp_path / "ev", tmp_path, verbose=False))


def test_fig_generalisation(tmp_path):
    from plots.fig_generalisation import plot_generalisation

    rows = [{"method": m, "num_mus": u, "utility_mean": -40.0 - u * k, "utility_ci95": 1.5}
            for m, k in (("rmappo", 0.5), ("gmappo", 0.6), ("fairness_all", 0.7)) for u in (20, 35, 50, 65)]
    pd.DataFrame(rows).to_csv(tmp_path / "gen.csv", index=False)
    check(plot_generalisation(tmp_path / "gen.csv", tmp_path, trained_mus=50))
    pd.DataFrame(rows).drop(columns="utility_ci95").to_csv(tmp_path / "bad.csv", index=False)
    with pytest.raises(ValueError, match="utility_ci95"):
        plot_generalisation(tmp_path / "bad.csv", tmp_path)


def test_fig_tradeoff(tmp_path):
    from plots.fig_tradeoff import plot_tradeoff

    rows = [{"method": m, "eta": eta, "energy_j_mean": 500 - 1000 * eta + s, "delay_s_mean": 10 + 40 * eta + s,
             "energy_j_ci95": 5.0, "delay_s_ci95": 0.5}
            for m, s in (("rmappo", 0.0), ("fairness_all", 20.0)) for eta in (0.01, 0.05, 0.1, 0.2)]
    pd.DataFrame(rows).to_csv(tmp_path / "tradeoff.csv", index=False)
    check(plot_tradeoff(tmp_path / "tradeoff.csv", tmp_path))
    pd.DataFrame(rows).drop(columns=["energy_j_ci95", "delay_s_ci95"]).to_csv(tmp_path / "t2.csv", index=False)
    check(plot_tradeoff(tmp_path / "t2.csv", tmp_path, name="tradeoff_no_ci"))


def test_make_all(folders, tmp_path, capsys):
    from plots.all import make_all

    runs = folders["runs"]
    written = make_all([runs["rmappo"], runs["gmappo"]], folders["eval"], tmp_path / "all", verbose=False)
    names = {p.stem for p in written}
    assert {"fig06_rewards", "fig07_violins", "fig08_utility", "fig09_allocation", "fig10_rates", "fig11_alpha",
            "fig12_alpha_utility", "fig13_trajectories", "fig_gap", "fig_alpha_reference"} <= names
    assert all(p.exists() and p.stat().st_size > 0 for p in written)
    out = capsys.readouterr().out
    assert "skipped fig_generalisation" in out and "skipped fig_tradeoff" in out and "skipped fig_churn" in out
    # without an evaluation folder: the run-folder figures only
    written = make_all([runs["rmappo"]], None, tmp_path / "runs_only", verbose=False)
    assert {p.stem for p in written} == {"fig06_rewards", "fig06_rewards_cumulative", "fig07_violins",
                                         "fig09_allocation", "fig11_alpha", "fig13_trajectories", "fig_alpha_reference"}


def test_main_entry_points(folders, tmp_path):
    from plots import fig08_utility, fig13_trajectories

    assert fig08_utility.main([str(folders["eval"]), "--out", str(tmp_path)]) == 0
    assert fig13_trajectories.main([str(folders["eval"]), "--out", str(tmp_path)]) == 0
    assert (tmp_path / "fig08_utility.pdf").exists() and (tmp_path / "fig13_trajectories.png").exists()


def test_fig_alpha_reference(tmp_path):
    import numpy as np

    from plots.fig_alpha_reference import plot_alpha_reference

    rng = np.random.default_rng(0)
    d = rng.uniform(50, 250, 400)
    ref = (d < 140).astype(float)
    learned = np.where(rng.random(400) < 0.9, ref, 1 - ref)
    paths = plot_alpha_reference({"distance_m": d, "alpha": learned, "alpha_ref": ref}, tmp_path)
    assert paths and all(p.exists() and p.stat().st_size > 0 for p in paths)
