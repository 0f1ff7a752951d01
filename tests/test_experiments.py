"""The experiment runner on a local Ray instance, its resume logic, and the plot script."""

from __future__ import annotations

import argparse
import csv
import importlib.util
import json
import shutil
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from scipy import stats

from sb3_ma3po import MA3PO
from sb3_ma3po.experiments.plots import INTRINSIC_PANELS, format_p
from sb3_ma3po.ma3po.meta_gradient import META_GRADIENTS

ROOT = Path(__file__).resolve().parents[1]


def script(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def rows(path: Path) -> list[dict]:
    with open(path) as file:
        return list(csv.DictReader(file))


SMALL = ["-params", "n_envs:2", "n_steps:50", "batch_size:50", "n_epochs:1"]


@pytest.mark.timeout(600)  # a hang guard: the test takes 20-45 s on 2 cores
def test_runner_writes_results_skips_finished_runs_resumes_interrupted_ones_and_plots(tmp_path):
    run_experiments, plot_results = script("run_experiments"), script("plot_results")
    results = tmp_path / "results"

    def grid(n_timesteps: int) -> list[str]:
        return ["--algos", "ma3po", "mappo", "--envs", "PredatorPrey-3a", "--seeds", "0", "--n-timesteps", str(n_timesteps),
                "--checkpoint-freq", "100", "--eval-freq", "100", "--results", str(results), "--num-cpus", "2",
                *SMALL]  # fmt: skip

    outcomes = run_experiments.main(grid(200))  # two runs as Ray tasks
    assert {o["status"] for o in outcomes.values()} == {"trained"}
    ma3po, mappo = results / "ma3po__PredatorPrey-3a__seed0", results / "mappo__PredatorPrey-3a__seed0"
    for folder in (ma3po, mappo):
        for name in ("config.json", "episodes.csv", "iterations.csv", "checkpoint.json", "done.json"):
            assert (folder / name).is_file(), (folder, name)
        checkpoint = json.loads((folder / "checkpoint.json").read_text())
        assert (folder / checkpoint["files"] / "checkpoint.zip").is_file() and checkpoint["joint_steps"] == 200
        assert [p.name for p in folder.glob("checkpoint-*")] == [checkpoint["files"]]  # the one of 100 steps is gone
        host = json.loads((folder / "done.json").read_text())["host"]
        assert host["pid"] > 0 and host["ray_node_id"]  # trained in a Ray task
        episodes = rows(folder / "episodes.csv")
        assert len(episodes) == 200 // 25 and {e["length"] for e in episodes} == {"25"}  # 2 copies x 100 steps
        assert json.loads((folder / "done.json").read_text())["joint_steps"] == 200
        evaluations = rows(folder / "evaluations.csv")  # every 100 joint steps, the last at the end of training
        assert [int(e["joint_steps"]) for e in evaluations] == [100, 200] and {e["episodes"] for e in evaluations} == {"10"}
        assert all(np.isfinite(float(e["return_mean"])) and float(e["return_std"]) >= 0 for e in evaluations)
        done = json.loads((folder / "done.json").read_text())
        assert float(evaluations[-1]["return_mean"]) == pytest.approx(done["eval_return_mean"], rel=1e-5)  # same model, envs
    assert all(np.isfinite(float(r["intrinsic_reward_mean"])) for r in rows(ma3po / "iterations.csv"))
    assert all(np.isnan(float(r["intrinsic_reward_mean"])) for r in rows(mappo / "iterations.csv"))

    # Rerunning skips the finished runs without touching them.
    stamps = {p: p.stat().st_mtime_ns for p in results.rglob("*") if p.is_file()}
    assert {o["status"] for o in run_experiments.main(grid(200)).values()} == {"skipped"}
    assert stamps == {p: p.stat().st_mtime_ns for p in results.rglob("*") if p.is_file()}

    # An interrupted run: it died after its checkpoint at 200 steps, having logged two more episodes.
    (ma3po / "done.json").unlink()
    with open(ma3po / "episodes.csv", "a") as file:
        file.write("250,9.0,999,25\n250,9.0,999,25\n")
    with open(ma3po / "evaluations.csv", "a") as file:  # and an evaluation after the checkpoint
        file.write("250,9.0,999,0,10\n")
    outcomes = run_experiments.main(grid(300))
    assert outcomes[ma3po.name]["status"] == "resumed" and outcomes[mappo.name]["status"] == "resumed"
    done = json.loads((ma3po / "done.json").read_text())
    assert done["resumed_from"] == 200 and done["joint_steps"] == 300
    episodes = rows(ma3po / "episodes.csv")
    steps = [int(e["joint_steps"]) for e in episodes]
    assert len(episodes) == 300 // 25 and "999" not in {e["return"] for e in episodes} and steps == sorted(steps)
    assert steps[-1] == 300 and float(episodes[-1]["wall_time"]) > float(episodes[7]["wall_time"])
    evaluations = rows(ma3po / "evaluations.csv")
    assert [int(e["joint_steps"]) for e in evaluations] == [100, 200, 300] and "999" not in {
        e["return_mean"] for e in evaluations
    }

    report = plot_results.main(["--results", str(results), "--out", str(tmp_path / "out"), "--keep-data"])
    kept = tmp_path / "out" / "data" / ma3po.name  # the small files only: the figures can be made again from them
    assert sorted(p.name for p in kept.iterdir()) == sorted(
        ["config.json", "done.json", "episodes.csv", "iterations.csv", "evaluations.csv", "intrinsic_samples.npz"]
    )
    again = plot_results.main(["--results", str(tmp_path / "out" / "data"), "--out", str(tmp_path / "again")])
    assert [r["final_return_mean"] for r in again["rows"]] == [r["final_return_mean"] for r in report["rows"]]
    names = {Path(f).name for f in report["figures"]}
    assert names == {
        "PredatorPrey-3a_curves.png",
        "PredatorPrey-3a_ma3po_vs_mappo.png",
        "PredatorPrey-3a_intrinsic_reward.png",
        "PredatorPrey-3a_eta.png",
        "PredatorPrey-3a_eval_curves.png",
    }
    assert all(Path(f).stat().st_size > 10_000 for f in report["figures"])
    iterations = rows(ma3po / "iterations.csv")  # MA3PO's diagnostics per iteration, NaN for MAPPO
    shares = [float(r["intrinsic_reward_share"]) for r in iterations]  # NaN for a rollout without team reward
    assert all(np.isnan(share) or 0 <= share < 10 for share in shares)
    assert all(abs(float(r["proxy_extrinsic_adv_corr"])) <= 1 for r in iterations)
    assert all(np.isnan(float(r["intrinsic_reward_share"])) for r in rows(mappo / "iterations.csv"))
    assert all(np.isfinite(float(r["meta_coef_mean"])) for r in iterations)  # ∂J/∂c, one per meta step
    assert all(np.isnan(float(r["meta_coef_mean"])) for r in rows(mappo / "iterations.csv"))
    assert all(np.isnan(float(r["intrinsic_offset"])) for r in iterations)  # a fixed offset: no column of values
    panels = plt.imread(tmp_path / "out" / "PredatorPrey-3a_intrinsic_reward.png").shape[1] / (5 * 110)
    logged = [key for key, _ in INTRINSIC_PANELS if any(np.isfinite(float(r[key])) for r in iterations)]
    assert "meta_coef_mean" in logged and "intrinsic_offset" not in logged  # ∂J/∂c, a fixed offset
    assert panels == pytest.approx(len(logged))  # one panel per quantity the run logged, none of NaN only
    for folder in (ma3po, mappo):  # the PPO family's train/ values of every iteration
        alpha = float(json.loads((folder / "config.json").read_text())["hyperparams"]["learning_rate"])
        for r in rows(folder / "iterations.csv"):
            assert float(r["learning_rate"]) == pytest.approx(alpha), r  # the YAML's constant α (no lr_target_kl)
            assert float(r["approx_kl"]) >= 0 and 0 <= float(r["clip_fraction"]) <= 1 and float(r["std"]) > 0, r
            assert np.isfinite([float(r[k]) for k in ("entropy_loss", "value_loss", "explained_variance")]).all(), r
            assert float(r["policy_steps"]) == 2, r  # 1 epoch of 2 minibatches of 50 joint transitions
    done = json.loads((ma3po / "done.json").read_text())  # the final evaluations (10 team episodes each)
    assert done["eval_episodes"] == 10 and np.isfinite(done["eval_return_mean"]) and done["eval_return_std"] >= 0
    assert np.isfinite(done["eval_stochastic_return_mean"]) and done["eval_stochastic_return_std"] >= 0
    samples = np.load(ma3po / "intrinsic_samples.npz")  # what eta learned: the last rollout and the final r_in
    assert samples["intrinsic_rewards"].shape == (50 * 2, 3) and samples["states"].shape == (50 * 2, 48)
    assert report["comparisons"] == [] and not (tmp_path / "out" / "comparisons.csv").exists()  # one seed each
    summary = rows(tmp_path / "out" / "summary.csv")
    assert [(r["algo"], r["seeds"], r["joint_steps"]) for r in summary] == [("ma3po", "1", "300"), ("mappo", "1", "300")]
    expected = np.mean([float(e["return"]) for e in episodes][-100:])
    assert float(summary[0]["final_return_mean"]) == pytest.approx(expected, rel=1e-3)
    for prefix in ("eval", "eval_stochastic"):
        assert float(summary[0][f"{prefix}_return_mean"]) == pytest.approx(done[f"{prefix}_return_mean"], rel=1e-3)


def test_mean_and_ci_and_iqm():
    from sb3_ma3po.experiments.plots import iqm_with_ci, mean_and_ci

    values = np.array([1.0, 2.0, 3.0, 4.0])
    mean, half = mean_and_ci(values)
    assert mean == 2.5 and half == pytest.approx(3.182446 * np.std(values, ddof=1) / 2, rel=1e-5)  # t(0.975, 3)
    iqm, low, high = iqm_with_ci(np.array([0.0, 1.0, 2.0, 3.0, 100.0]))
    assert iqm == pytest.approx(2.0) and low <= iqm <= high  # the outlier does not move the IQM


def test_compare_agrees_with_scipys_welch_test_and_mann_whitney_u():
    from scipy import stats

    from sb3_ma3po.experiments.plots import compare

    a, b = np.array([1057.0, 608.0, 1905.0, 349.0, 1348.0]), np.array([868.0, 368.0, 1436.0, 774.0])
    result = compare(a, b)
    welch = stats.ttest_ind(a, b, equal_var=False)
    assert result["welch_p"] == pytest.approx(welch.pvalue, rel=1e-9)
    assert result["difference"] == pytest.approx(a.mean() - b.mean())
    interval = welch.confidence_interval(0.95)
    assert result["difference_ci95"] == pytest.approx((interval.high - interval.low) / 2, rel=1e-9)
    u = stats.mannwhitneyu(a, b).statistic  # the pairs (a_i, b_j) with a_i > b_j, ties a half
    assert result["prob_improvement"] == pytest.approx(u / (len(a) * len(b)))
    assert result["prob_improvement_low"] <= result["prob_improvement"] <= result["prob_improvement_high"]
    ties = compare(np.array([1.0, 2.0]), np.array([2.0, 1.0]))
    assert ties["prob_improvement"] == 0.5 and ties["difference"] == 0 and ties["welch_p"] == pytest.approx(1.0)
    separated = compare(np.array([10.0, 11.0, 12.0]), np.array([1.0, 2.0, 3.0]))
    assert separated["prob_improvement"] == 1.0 and separated["difference_ci95"] < separated["difference"]
    with pytest.raises(ValueError, match="at least 2 seeds of each algorithm, got 1 and 2"):
        compare(np.array([1.0]), np.array([1.0, 2.0]))


def test_undefined_statistics_are_nan_not_results():
    """A NaN evaluation gave p = 0.00 and a ±0 interval; two groups without variance p = 0 (Welch is undefined);
    one seed a zero-width interval in summary.csv."""
    from sb3_ma3po.experiments.plots import compare, iqm_with_ci, mean_and_ci

    assert all(np.isnan(v) for v in compare(np.array([1.0, np.nan, 2.0]), np.array([1.5, 2.5, 3.0])).values())
    flat = compare(np.array([1.0, 1.0]), np.array([2.0, 2.0]))
    assert flat["difference"] == -1.0 and np.isnan(flat["welch_p"]) and np.isnan(flat["difference_ci95"])
    assert flat["prob_improvement"] == 0.0  # still defined
    assert np.isnan(mean_and_ci(np.array([3.0]))[1]) and np.isnan(iqm_with_ci(np.array([3.0]))[1])


def test_bootstrap_bounds_are_those_of_the_exact_enumeration():
    """With 2,000 draws the bound of P(A > B) on the delayed Walker2d study read 0.12 where enumerating every
    resample (5^5 x 5^5) gives 0.08. Here 4 + 4 seeds, every one of the 256 x 256 resamples enumerated: exact
    bounds [0.0, 0.5]; 2,000 draws gave an upper bound 0.125 away."""
    import itertools

    from sb3_ma3po.experiments.plots import compare

    a, b = np.array([-2.71, -1.89, -0.17, -0.42]), np.array([0.71, 0.72, 2.62, -0.61])
    index = np.array(list(itertools.product(range(4), repeat=4)))
    resampled_a, resampled_b = a[index][:, None, :, None], b[index][None, :, None, :]
    exact = ((resampled_a > resampled_b) + 0.5 * (resampled_a == resampled_b)).mean(axis=(-2, -1)).ravel()
    low, high = np.percentile(exact, [2.5, 97.5])
    result = compare(a, b)
    assert (low, high) == (0.0, 0.5)
    assert result["prob_improvement_low"] == pytest.approx(low, abs=0.01)
    assert result["prob_improvement_high"] == pytest.approx(high, abs=0.01)


def test_a_half_written_last_line_and_unfinished_runs(tmp_path):
    """Plotting a grid while it runs: the runner's half-written last CSV line crashed the read; an unfinished seed
    entered the tables unflagged (its 'final' return is wherever it stopped)."""
    from sb3_ma3po.experiments.plots import _read_csv, make_report, markdown_comparisons, markdown_table

    for algo, seed, finished in [("mappo", 0, True), ("mappo", 1, True), ("ma3po", 0, True), ("ma3po", 1, False)]:
        folder = tmp_path / f"{algo}__PredatorPrey-3a__seed{seed}"
        folder.mkdir()
        (folder / "config.json").write_text(json.dumps({"env_id": "PredatorPrey-3a", "algo": algo, "seed": seed}))
        lines = ["joint_steps,wall_time,return,length"] + [f"{25 * i},{i},{i % 7 + seed},25" for i in range(1, 130)]
        (folder / "episodes.csv").write_text("\n".join(lines) + ("\n" if finished else "\n3250,130,"))  # cut mid-row
        if finished:
            (folder / "done.json").write_text(json.dumps({"eval_return_mean": 1.0}))
    unfinished = tmp_path / "ma3po__PredatorPrey-3a__seed1" / "episodes.csv"
    assert len(_read_csv(unfinished)["return"]) == 129
    report = make_report(str(tmp_path), str(tmp_path / "out"))
    assert "| MA3PO | 2 (1 unfinished) |" in markdown_table(report["rows"])
    assert "| 2 / 2 (1 unfinished) |" in markdown_comparisons(report["comparisons"])


def test_comparison_rows_of_a_committed_grid():
    """The delayed-Hopper study's data (docs/results/): one MA3PO-vs-MAPPO row over its 5 + 5 seeds."""
    from sb3_ma3po.experiments.plots import comparison_rows, final_returns, load_results

    runs = load_results(str(ROOT / "docs" / "results" / "hopper-delayed-1m" / "data"))
    (row,) = comparison_rows(runs)
    env = "MaMuJoCo-Hopper-3x1:reward_delay=20"
    assert (row["env_id"], row["a"], row["b"], row["seeds_a"], row["seeds_b"]) == (env, "ma3po", "mappo", 5, 5)
    expected = final_returns(runs[(env, "ma3po")]).mean() - final_returns(runs[(env, "mappo")]).mean()
    assert row["difference"] == pytest.approx(expected)


def test_unknown_algorithm_and_bad_env_spec():
    from sb3_ma3po.experiments.runner import grid

    with pytest.raises(ValueError, match="Unknown algorithm"):
        grid(["maddpg-v9"], ["PredatorPrey-3a"], [0])
    with pytest.raises(ValueError, match="options are key=value"):
        grid(["mappo"], ["PredatorPrey-3a:reward_delay"], [0])
    with pytest.raises(ValueError, match=r"Unknown env id 'PredatorPrey-9a'\. Known ids: .*PredatorPrey-3a"):
        grid(["mappo"], ["PredatorPrey-9a:reward_delay=5"], [0])  # before Ray starts, not inside a task
    with pytest.raises(ValueError, match=r"Env spec 'PredatorPrey-3a:foo=1': .*unexpected keyword argument 'foo'"):
        grid(["mappo"], ["PredatorPrey-3a:foo=1"], [0])  # it failed in the task, leaving the run's folder behind
    with pytest.raises(ValueError, match=r"reward_delay must be"):
        grid(["mappo"], ["PredatorPrey-3a:reward_delay=0"], [0])
    names = [spec.name for spec in grid(["mappo", "mappo"], ["PredatorPrey-3a"], [5, 5, 1])]
    assert names == ["mappo__PredatorPrey-3a__seed5", "mappo__PredatorPrey-3a__seed1"]  # one run per folder


def test_the_script_names_an_unknown_env_or_hyperparameter_before_starting_ray(capsys):
    with pytest.raises(SystemExit):
        script("run_experiments").main(["--algos", "mappo", "--envs", "PredatorPrey-9a", "--seeds", "0"])
    assert "--envs: Unknown env id 'PredatorPrey-9a'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        script("run_experiments").main(["--algos", "mappo", "ma3po", "--seeds", "0", "-params", "learning_rte:0.1"])
    assert "-params: unknown hyperparameter(s) ['learning_rte'] for mappo; valid: [" in capsys.readouterr().err
    grid = script("run_experiments").main  # MA3PO's own keys are valid for MA3PO only
    with pytest.raises(SystemExit):
        grid(["--algos", "ma3po", "mappo", "--seeds", "0", "-params", "intrinsic_coef:0.5", "--status"])
    assert "unknown hyperparameter(s) ['intrinsic_coef'] for mappo" in capsys.readouterr().err


def test_env_specs_give_env_variants_their_own_runs(tmp_path):
    """``ID:key=value``: the same env with keyword arguments (here LIRPG's delayed rewards) is a run of its own, and the
    YAML's env kwargs stay (view_radius); the first rollout's episodes have the same returns as the dense env's."""
    from sb3_ma3po.experiments.runner import RunSpec, parse_env_spec, train_run

    assert parse_env_spec("MaMuJoCo-Hopper-3x1:reward_delay=20,observe_state=True") == (
        "MaMuJoCo-Hopper-3x1", {"reward_delay": 20, "observe_state": True}
    )  # fmt: skip
    # a command line's lowercase false was kept as the string "false", which trained with the state observed
    assert parse_env_spec("PredatorPrey-3a:observe_state=false,a=TRUE,b=text") == (
        "PredatorPrey-3a", {"observe_state": False, "a": True, "b": "text"}
    )  # fmt: skip
    small = {"n_envs": 2, "n_steps": 50, "batch_size": 50, "n_epochs": 1}
    for env in ("PredatorPrey-3a", "PredatorPrey-3a:reward_delay=5"):
        train_run(RunSpec("mappo", env, 0, n_timesteps=100, overrides=small), str(tmp_path))
    dense = rows(tmp_path / "mappo__PredatorPrey-3a__seed0" / "episodes.csv")
    delayed = rows(tmp_path / "mappo__PredatorPrey-3a:reward_delay=5__seed0" / "episodes.csv")
    assert len(dense) == len(delayed) == 4 and [e["return"] for e in dense] == [e["return"] for e in delayed]
    assert not (tmp_path / "mappo__PredatorPrey-3a__seed0" / "evaluations.csv").exists()  # no eval_freq: no file
    config = json.loads((tmp_path / "mappo__PredatorPrey-3a:reward_delay=5__seed0" / "config.json").read_text())
    assert config["env_id"] == "PredatorPrey-3a:reward_delay=5"
    assert config["env_kwargs"] == {"view_radius": 1.5, "reward_delay": 5}


def test_a_run_folder_of_other_hyperparameters_is_refused_not_resumed_or_skipped(tmp_path, capsys):
    """Rerunning a grid with other ``-params`` into the same results folder would resume (or skip as finished) the
    old runs under the new configuration's name: refused before anything runs, naming the folder and both
    settings. The same settings resume and a longer budget extends, as before."""
    from sb3_ma3po.experiments.runner import OtherRunError, RunSpec, check_same_run, train_run

    small = {"n_envs": 2, "n_steps": 50, "batch_size": 50, "n_epochs": 1}
    train_run(RunSpec("mappo", "PredatorPrey-3a", 0, n_timesteps=100, overrides=small), str(tmp_path))
    folder = tmp_path / "mappo__PredatorPrey-3a__seed0"
    other = RunSpec("mappo", "PredatorPrey-3a", 0, n_timesteps=100, overrides={**small, "learning_rate": 0.5})
    with pytest.raises(OtherRunError, match=r"'learning_rate': 0\.5") as refused:
        train_run(other, str(tmp_path))  # finished: it would have been skipped as done
    assert str(folder) in str(refused.value) and "'n_epochs': 1" in str(refused.value)
    (folder / "done.json").unlink()  # as if interrupted: it would have been resumed
    with pytest.raises(OtherRunError):
        train_run(other, str(tmp_path))
    check_same_run(folder, RunSpec("mappo", "PredatorPrey-3a", 0, n_timesteps=300, overrides=dict(small)))
    assert train_run(RunSpec("mappo", "PredatorPrey-3a", 0, n_timesteps=200, overrides=small), str(tmp_path))["resumed_from"]
    config = json.loads((folder / "config.json").read_text())  # it said 100 after the extension to 200
    assert config["n_timesteps"] == 200 and config["budgets"] == [100, 200]

    command = ["--algos", "mappo", "--envs", "PredatorPrey-3a", "--seeds", "0", "--n-timesteps", "100", "--results",
               str(tmp_path), "-params", "n_envs:2", "n_steps:50", "batch_size:50", "n_epochs:2"]  # fmt: skip
    with pytest.raises(SystemExit):
        script("run_experiments").main(command)
    err = capsys.readouterr().err
    assert f"--results {tmp_path}: {folder} holds a run with the overrides" in err and "'n_epochs': 2" in err


def test_conf_reads_another_folder_of_yamls_records_it_and_refuses_a_run_of_another(tmp_path, capsys):
    """``--conf``: a run reads its hyperparameters from the folder's ``<algo>.yml`` (the thesis' α of 1e-2 on
    predator-prey, against the tuned 1e-3; HARL's setting's env kwargs and budget); ``config.json`` names a folder of
    ``zoo_hyperparams/`` relative to it; a run folder of another ``--conf`` is refused, as one of other ``-params``."""
    from sb3_ma3po.experiments.runner import (
        OtherRunError,
        RunSpec,
        _manager,
        conf_name,
        load_finished_run,
        run_status,
        train_run,
    )
    from sb3_ma3po.zoo import hyperparams_folder

    assert conf_name(None) is None and conf_name(hyperparams_folder()) is None
    assert conf_name(hyperparams_folder() / "thesis") == "thesis" and conf_name(tmp_path) == str(tmp_path.resolve())
    lr = {conf: _manager(RunSpec("mappo", "PredatorPrey-3a", 0, conf=conf), tmp_path / str(conf))[1]["learning_rate"](1)
          for conf in (None, "thesis")}  # fmt: skip
    assert lr == {None: 1e-3, "thesis": 1e-2}
    harl = _manager(RunSpec("mappo", "MaMuJoCo-Hopper-3x1", 0, conf="harl"), tmp_path / "harl")
    dense = _manager(RunSpec("mappo", "MaMuJoCo-Hopper-3x1", 0), tmp_path / "dense")
    assert harl[0].env_kwargs["observe_state"] and "observe_state" not in dense[0].env_kwargs
    assert (harl[0].n_timesteps, dense[0].n_timesteps) == (2_000_000, 1_000_000)  # the YAMLs' budgets

    small = {"n_envs": 2, "n_steps": 50, "batch_size": 50, "n_epochs": 1}
    train_run(RunSpec("mappo", "PredatorPrey-3a", 0, n_timesteps=100, overrides=small, conf="thesis"), str(tmp_path))
    folder = tmp_path / "mappo__PredatorPrey-3a__seed0"
    assert json.loads((folder / "config.json").read_text())["conf"] == "thesis"
    model, env, manager, _ = load_finished_run(folder)  # evaluate_runs.py's: the run's own YAML again
    assert manager.config == str(hyperparams_folder() / "thesis" / "mappo.yml") and model.lr_schedule(1.0) == 1e-2
    env.close()
    with pytest.raises(OtherRunError, match=r"zoo_hyperparams/thesis, but this grid asks for those of .*zoo_hyperparams "):
        train_run(RunSpec("mappo", "PredatorPrey-3a", 0, n_timesteps=100, overrides=small), str(tmp_path))
    assert run_status(RunSpec("mappo", "PredatorPrey-3a", 0, overrides=small), tmp_path)["status"] == "other --conf"
    assert run_status(RunSpec("mappo", "PredatorPrey-3a", 0, overrides=small, conf="thesis"), tmp_path)["status"] == "finished"
    command = ["--algos", "mappo", "--envs", "PredatorPrey-3a", "--seeds", "0", "--n-timesteps", "100", "--results",
               str(tmp_path), "-params", "n_envs:2", "n_steps:50", "batch_size:50", "n_epochs:1"]  # fmt: skip
    outcomes = script("run_experiments").main([*command, "--conf", str(hyperparams_folder() / "thesis")])
    assert outcomes["mappo__PredatorPrey-3a__seed0"]["status"] == "skipped"  # the same run: finished
    with pytest.raises(SystemExit):
        script("run_experiments").main(command)
    assert f"--results {tmp_path}: {folder} holds a run with the hyperparameters of" in capsys.readouterr().err


def test_conf_without_the_algorithms_yaml_or_the_envs_entry_fails_before_ray_starts(tmp_path, capsys):
    from sb3_ma3po.experiments.runner import HyperparameterFileError, grid

    with pytest.raises(HyperparameterFileError, match=r"missing is not a folder \(of <algo>\.yml files\)\.$"):
        grid(["mappo"], ["PredatorPrey-3a"], [0], conf=str(tmp_path / "missing"))
    with pytest.raises(HyperparameterFileError, match=r"thesis/mappo\.yml is not a folder .*: pass its folder, .*thesis\."):
        grid(["mappo"], ["PredatorPrey-3a"], [0], conf="thesis/mappo.yml")  # rl_zoo3's -conf takes a file
    with pytest.raises(HyperparameterFileError, match=rf"{tmp_path} has no mappo\.yml \(the hyperparameters of mappo\)"):
        grid(["mappo"], ["PredatorPrey-3a"], [0], conf=str(tmp_path))
    with pytest.raises(HyperparameterFileError, match=r"has no ma3po\.yml \(the hyperparameters of ma3po-unshared\)"):
        grid(["ma3po-unshared"], ["PredatorPrey-3a"], [0], conf=str(tmp_path))  # a variant reads its family's YAML
    with pytest.raises(HyperparameterFileError, match=r"harl/mappo\.yml has no entry 'PredatorPrey-3a' \(for mappo\); its "
                       r"entries: MaMuJoCo-Hopper-3x1\."):  # fmt: skip
        grid(["mappo"], ["PredatorPrey-3a"], [0], conf="harl")
    assert [spec.conf for spec in grid(["ppo"], ["MaMuJoCo-Hopper-3x1:observe_state=True"], [0], conf="harl")] == ["harl"]
    with pytest.raises(SystemExit):
        script("run_experiments").main(["--algos", "mappo", "--seeds", "0", "--conf", str(tmp_path), "--status"])
    assert f"--conf: {tmp_path} has no mappo.yml" in capsys.readouterr().err


def test_status_says_where_each_run_stands_without_running_anything(tmp_path, capsys):
    """``--status``: finished, in progress (begun, not finished: running or interrupted), not started, or of other
    ``-params``, with the joint steps, the last checkpoint, the last 100 episodes' mean return and the final
    evaluation, read from the run folders; nothing is trained."""
    from sb3_ma3po.experiments.runner import RunSpec, run_status, train_run

    small = {"n_envs": 2, "n_steps": 50, "batch_size": 50, "n_epochs": 1}
    specs = [RunSpec("mappo", "MaMuJoCo-Hopper-3x1", seed, n_timesteps=200, overrides=small) for seed in (0, 1, 2)]
    for spec in specs[:2]:
        train_run(spec, str(tmp_path))
    interrupted = tmp_path / specs[1].name
    (interrupted / "done.json").unlink()
    finished = json.loads((tmp_path / specs[0].name / "done.json").read_text())
    returns = [float(e["return"]) for e in rows(tmp_path / specs[0].name / "episodes.csv")]
    assert len(returns) >= 2 and len(set(returns)) > 1  # a random hopper falls within 200 joint steps, unevenly

    status = [run_status(spec, tmp_path) for spec in specs]
    assert [row["status"] for row in status] == ["finished", "in progress", "not started"]
    assert status[0]["joint_steps"] == finished["joint_steps"] == 200
    assert status[0]["return_mean_100"] == pytest.approx(np.mean(returns))
    assert status[0]["eval_return_mean"] == finished["eval_return_mean"]
    assert status[1]["checkpoint"] == json.loads((interrupted / "checkpoint.json").read_text())["joint_steps"]
    assert status[1]["joint_steps"] >= status[1]["checkpoint"]  # the later of the last episode and checkpoint
    assert status[1]["eval_return_mean"] is None and status[2]["joint_steps"] == 0
    other = RunSpec("mappo", "MaMuJoCo-Hopper-3x1", 0, n_timesteps=200, overrides={**small, "n_epochs": 3})
    assert run_status(other, tmp_path)["status"] == "other -params"

    command = ["--algos", "mappo", "--envs", "MaMuJoCo-Hopper-3x1", "--seeds", "0", "1", "2", "--n-timesteps", "200",
               "--results", str(tmp_path), "--status",
               "-params", "n_envs:2", "n_steps:50", "batch_size:50", "n_epochs:1"]  # fmt: skip
    assert script("run_experiments").main(command) == {}
    out = capsys.readouterr().out
    assert "3 runs: 1 finished, 1 in progress, 1 not started" in out
    assert f"| {specs[0].name} | finished | 200 | 200 | 200 | {np.mean(returns):.2f} |" in out
    assert not (tmp_path / specs[2].name).exists() and not (interrupted / "done.json").exists()  # nothing ran


@pytest.mark.parametrize(
    "flag, value, message",
    [
        ("--n-timesteps", "0", "must be >= 1, got 0"),
        ("--checkpoint-freq", "0", "must be >= 1, got 0"),
        ("--num-cpus", "0", "must be >= 1, got 0"),
        ("--eval-episodes", "-1", "must be >= 0, got -1"),
        ("--eval-freq", "-1", "must be >= 0, got -1"),
    ],
)
def test_runner_flags_out_of_range_fail_naming_the_flag(flag, value, message, capsys):
    with pytest.raises(SystemExit):
        script("run_experiments").main([flag, value])
    assert f"argument {flag}: {message}" in capsys.readouterr().err


def test_evaluations_during_training_need_episodes(capsys):
    from sb3_ma3po.experiments.runner import RunSpec

    with pytest.raises(SystemExit):
        script("run_experiments").main(["--eval-freq", "100", "--eval-episodes", "0"])
    assert "--eval-freq needs --eval-episodes >= 1" in capsys.readouterr().err
    with pytest.raises(ValueError, match="eval_freq=100, eval_episodes=0"):
        RunSpec("mappo", "PredatorPrey-3a", 0, eval_freq=100, eval_episodes=0)


@pytest.mark.timeout(600)  # a hang guard: the test takes ~10 s
def test_advantage_share_measures_a_finished_run_without_training_it(tmp_path, capsys):
    """``scripts/advantage_share.py``: the final MA3PO model's reward and advantage shares over frozen rollouts,
    with no parameter moved; other algorithms' runs are not measured."""
    from sb3_ma3po.experiments.runner import RunSpec, train_run

    small = {"n_envs": 2, "n_steps": 50, "batch_size": 50, "n_epochs": 1}
    for algo in ("ma3po", "mappo"):
        train_run(RunSpec(algo, "MaMuJoCo-Hopper-3x1", 0, n_timesteps=200, overrides=small), str(tmp_path))
    found = script("advantage_share").main(["--results", str(tmp_path), "--rollouts", "3"])
    ((name, row),) = found.items()
    assert name == f"{tmp_path.name}/ma3po__MaMuJoCo-Hopper-3x1__seed0" and row["rollouts"] == 3
    assert row["parameters_moved"] == 0.0 and 0 < row["intrinsic_advantage_share"] < np.inf
    assert row["intrinsic_reward_share"] > 0 and -1 <= row["proxy_extrinsic_adv_corr"] <= 1
    with pytest.raises(SystemExit):
        script("advantage_share").main(["--results", str(tmp_path), "--runs", "mappo*"])
    assert "no finished MA3PO run" in capsys.readouterr().err


@pytest.mark.timeout(600)  # a hang guard: the test takes ~10 s
def test_start_survival_follows_each_kept_checkpoint_from_fresh_starts(tmp_path, capsys):
    """``scripts/start_survival.py`` on a run's kept checkpoints: predator-prey episodes last 25 steps, so every
    start ends within 30 steps (at 25) and none within 20; one row per kept checkpoint, in order; a run without
    kept checkpoints is a usage error naming the flag."""
    from sb3_ma3po.experiments.runner import RunSpec, train_run

    small = {"n_envs": 2, "n_steps": 50, "batch_size": 50, "n_epochs": 1, "normalize": True}
    spec = RunSpec("mappo", "PredatorPrey-3a", 0, n_timesteps=300, checkpoint_freq=100, keep_checkpoints=True, overrides=small)
    train_run(spec, str(tmp_path))
    run = str(tmp_path / spec.name)
    rows_30 = script("start_survival").main(["--run", run, "--episodes", "4", "--max-steps", "30"])
    assert [row["joint_steps"] for row in rows_30] == [100, 200, 300]
    assert all(row["ended"] == 1.0 and row["median_length"] == 25 for row in rows_30)
    assert [row["next_kl"] > 0 for row in rows_30] == [True, True, False]  # the last has no phase after it (NaN)
    rows_20 = script("start_survival").main(["--run", run, "--from", "200", "--episodes", "4", "--max-steps", "20"])
    assert [row["joint_steps"] for row in rows_20] == [200, 300] and all(row["ended"] == 0.0 for row in rows_20)
    same = ["--run", run, "--from", "200", "--to", "200", "--max-steps", "30"]
    assert script("start_survival").main([*same, "--stats-of", "200"]) == script("start_survival").main(same)
    older = script("start_survival").main(["--run", run, "--from", "300", "--max-steps", "30", "--stats-of", "100"])
    assert older[0]["return"] != rows_30[2]["return"]  # the policy of 300 on the inputs of 100's statistics
    with pytest.raises(SystemExit):
        script("start_survival").main(["--run", run, "--stats-of", "150"])
    assert "--stats-of 150: no kept checkpoint" in capsys.readouterr().err
    other = RunSpec("mappo", "PredatorPrey-3a", 1, n_timesteps=100, checkpoint_freq=100, overrides=small)
    train_run(other, str(tmp_path))
    capsys.readouterr()
    with pytest.raises(SystemExit):
        script("start_survival").main(["--run", str(tmp_path / other.name)])
    error = capsys.readouterr().err
    assert "--run" in error and "no kept checkpoint" in error and "--keep-checkpoints" in error
    with pytest.raises(SystemExit):  # a folder that is no run at all (a typo) said "run with --keep-checkpoints"
        script("start_survival").main(["--run", str(tmp_path / "nope")])
    assert "not a run folder of the experiment runner (no config.json there)" in capsys.readouterr().err


@pytest.mark.timeout(600)  # a hang guard: the test takes ~10 s
def test_resume_variants_trains_on_from_a_kept_checkpoint_with_the_variant_set(tmp_path, capsys):
    """``scripts/resume_variants.py``: a resume is reproducible from its seed, another seed resumes otherwise, a
    variant is set on the loaded model (α = 0 leaves the policy as it was: every phase's KL is 0) and an unknown
    hyperparameter or checkpoint step is a usage error naming it."""
    from sb3_ma3po.experiments.replay import resume_variant
    from sb3_ma3po.experiments.runner import RunSpec, train_run

    small = {"n_envs": 2, "n_steps": 50, "batch_size": 50, "n_epochs": 2, "normalize": True}
    spec = RunSpec("mappo", "PredatorPrey-3a", 0, n_timesteps=200, checkpoint_freq=100, keep_checkpoints=True, overrides=small)
    train_run(spec, str(tmp_path))
    run = tmp_path / spec.name
    first = resume_variant(run, 100, {}, seed=1, iterations=2, episodes=4, max_steps=30)
    assert first == resume_variant(run, 100, {}, seed=1, iterations=2, episodes=4, max_steps=30)
    assert first != resume_variant(run, 100, {}, seed=2, iterations=2, episodes=4, max_steps=30)
    assert all(row["approx_kl"] > 0 and row["falls"] == 1.0 for row in first)  # predator-prey: 25 steps, always
    frozen = resume_variant(run, 100, {"learning_rate": 0.0}, seed=1, iterations=2, episodes=4, max_steps=30)
    assert [row["approx_kl"] for row in frozen] == [0.0, 0.0]
    ippo = RunSpec("ppo", "PredatorPrey-3a", 0, n_timesteps=100, checkpoint_freq=100, keep_checkpoints=True, overrides=small)
    train_run(ippo, str(tmp_path))  # SB3's PPO counts agent rows: a resumed iteration is one rollout of them
    (resumed,) = resume_variant(tmp_path / ippo.name, 100, {}, seed=1, iterations=1, episodes=4, max_steps=30)
    assert resumed["approx_kl"] > 0 and resumed["falls"] == 1.0
    summary = script("resume_variants").main(
        ["--run", str(run), "--steps", "200", "--seeds", "2", "--iterations", "1", "--episodes", "4", "--max-steps", "20",
         "--variants", "base", "clip:clip_range=0.1"]
    )  # fmt: skip
    assert set(summary) == {"base", "clip"} and all(
        row["final_falls"] == 0.0 and row["resumes"] == 2 for row in summary.values()
    )
    for argv, message in [
        (["--variants", "bad:no_such_thing=1"], "no hyperparameter 'no_such_thing'"),
        (["--variants", "bad:target_kl"], "expected NAME or NAME:key=value"),
        (["--steps", "150"], "steps=150: no kept checkpoint"),
    ]:
        with pytest.raises(SystemExit):
            script("resume_variants").main(["--run", str(run), "--steps", "100", "--seeds", "1", *argv])
        assert message in capsys.readouterr().err


@pytest.mark.timeout(600)  # a hang guard: the test takes ~10 s
def test_evaluate_run_reproduces_the_final_evaluation_from_the_checkpoint(tmp_path):
    """``evaluate_run`` (and ``scripts/evaluate_runs.py``) rebuild a finished run's model, its VecNormalize
    statistics and its eval envs from the run folder: the deterministic evaluation comes out as the one the
    runner made when training ended, to the bit (it would not with other statistics, envs or seeds), and so does the
    stochastic one."""
    from sb3_ma3po.experiments.runner import RunSpec, evaluate_run, train_run

    small = {"n_envs": 2, "n_steps": 50, "batch_size": 50, "n_epochs": 1}  # the YAML has normalize: true
    done = train_run(RunSpec("mappo", "MaMuJoCo-Hopper-3x1", 0, n_timesteps=200, overrides=small), str(tmp_path))
    folder = tmp_path / "mappo__MaMuJoCo-Hopper-3x1__seed0"
    assert done["status"] == "trained" and np.isfinite(done["eval_stochastic_return_mean"])
    recorded = json.loads((folder / "done.json").read_text())
    older = {k: v for k, v in recorded.items() if not k.startswith("eval_stochastic")}  # as an older version wrote it
    (folder / "done.json").write_text(json.dumps(older))

    evaluated = script("evaluate_runs").main(["--results", str(tmp_path), "--eval-episodes", "10"])
    again = json.loads((folder / "done.json").read_text())
    assert list(evaluated) == [folder.name] and again == evaluated[folder.name]
    assert again["eval_return_mean"] == recorded["eval_return_mean"]
    assert again["eval_return_std"] == recorded["eval_return_std"]
    assert again["joint_steps"] == 200  # the rest kept
    # the sampled actions are seeded too: the stochastic evaluation comes out as the runner's, not a new sample
    assert (again["eval_stochastic_return_mean"], again["eval_stochastic_return_std"]) == (
        recorded["eval_stochastic_return_mean"], recorded["eval_stochastic_return_std"]
    )  # fmt: skip
    assert script("evaluate_runs").main(["--results", str(tmp_path)]) == {}  # evaluated already: skipped
    assert script("evaluate_runs").main(["--results", str(tmp_path), "--all", "--runs", "ma3po*"]) == {}  # no match
    assert list(script("evaluate_runs").main(["--results", str(tmp_path), "--all", "--runs", "*Hopper*"])) == [folder.name]
    checkpoint = json.loads((folder / "checkpoint.json").read_text())  # as if extended past done.json, then stopped
    (folder / "checkpoint.json").write_text(json.dumps({**checkpoint, "joint_steps": 300}))
    with pytest.raises(ValueError, match="no checkpoint of the final model"):
        evaluate_run(folder)
    assert script("evaluate_runs").main(["--results", str(tmp_path), "--all"]) == {}  # said, and skipped

    with pytest.raises(ValueError, match="n_episodes must be >= 1, got 0"):
        evaluate_run(folder, 0)
    (folder / "done.json").unlink()
    with pytest.raises(ValueError, match="expected a finished run's folder"):
        evaluate_run(folder)


def test_a_run_begun_by_an_older_version_resumes_with_its_iteration_columns(tmp_path):
    """iterations.csv of a run an older version began has fewer columns: resumed, its new lines keep that header's."""
    from sb3_ma3po.experiments.runner import ITERATION_FIELDS, RunSpec, train_run

    small = {"n_envs": 2, "n_steps": 50, "batch_size": 50, "n_epochs": 1}
    spec = RunSpec("mappo", "PredatorPrey-3a", 0, n_timesteps=200, checkpoint_freq=100, overrides=small)
    train_run(spec, str(tmp_path))
    folder = tmp_path / spec.name
    old_fields = ITERATION_FIELDS[:7]  # the columns before the PPO family's train/ values were added
    old_rows = [{k: r[k] for k in old_fields} for r in rows(folder / "iterations.csv")]
    with open(folder / "iterations.csv", "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=old_fields)
        writer.writeheader()
        writer.writerows(old_rows)
    (folder / "done.json").unlink()
    done = train_run(RunSpec(**{**spec.__dict__, "n_timesteps": 400}), str(tmp_path))
    assert done["status"] == "resumed" and done["joint_steps"] == 400
    with open(folder / "iterations.csv", newline="") as file:
        lines = list(csv.reader(file))
    assert lines[0] == list(old_fields) and all(len(line) == len(old_fields) for line in lines)
    assert lines[1 : 1 + len(old_rows)] == [[r[k] for k in old_fields] for r in old_rows]
    assert [int(line[0]) for line in lines[1:]][-1] >= 300  # lines written after the resume


@pytest.mark.parametrize(("folder", "message"), [("missing", "is not a folder"), ("empty", "No runs with episodes")])
def test_plot_results_on_a_folder_without_runs_is_a_usage_error_naming_the_flag(folder, message, tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit):  # was a FileNotFoundError / ValueError traceback
        script("plot_results").main(["--results", str(tmp_path / folder), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert f"--results {tmp_path / folder}: " in err and message in err


def test_plot_results_runs_pattern_keeps_one_cell_of_a_grid(tmp_path):
    """``--runs``: a grid whose other runs are still going (the dense predator-prey runs next to the finished
    delayed ones) is reported without them, figures, table and kept data alike."""
    data = ROOT / "docs" / "results" / "predator-prey-1m-delayed" / "data"
    for run in data.iterdir():
        shutil.copytree(run, tmp_path / "grid" / run.name)
    shutil.copytree(
        data / "mappo__PredatorPrey-3a:reward_delay=20__seed0", tmp_path / "grid" / "mappo__PredatorPrey-3a__seed0"
    )
    dense = tmp_path / "grid" / "mappo__PredatorPrey-3a__seed0" / "config.json"
    dense.write_text(json.dumps({**json.loads(dense.read_text()), "env_id": "PredatorPrey-3a"}))
    everything = script("plot_results").main(["--results", str(tmp_path / "grid"), "--out", str(tmp_path / "all")])
    assert {row["env_id"] for row in everything["rows"]} == {"PredatorPrey-3a", "PredatorPrey-3a:reward_delay=20"}
    out = tmp_path / "delayed"
    report = script("plot_results").main(
        ["--results", str(tmp_path / "grid"), "--out", str(out), "--runs", "*reward_delay=20*", "--keep-data"]
    )
    assert {row["env_id"] for row in report["rows"]} == {"PredatorPrey-3a:reward_delay=20"}
    assert sorted(p.name for p in (out / "data").iterdir()) == sorted(p.name for p in data.iterdir())


def _summary_rows(report: dict) -> list[tuple]:
    return sorted((r["env_id"], r["algo"], r["seeds"], r["final_return_mean"]) for r in report["rows"])


def test_plot_results_draws_several_folders_and_keeps_only_what_is_not_kept_already(tmp_path, capsys):
    """A new arm is drawn next to the baseline another figure keeps (``FOLDER:ALGO`` as in compare_results.py):
    the figures are those of one merged folder, and ``--keep-data`` copies the new runs only (the kept data held
    byte-identical MAPPO copies in four figures' folders, 78 runs)."""
    data = ROOT / "docs" / "results" / "predator-prey-1m-delayed" / "data"
    plot = script("plot_results").main
    merged = plot(["--results", str(data), "--out", str(tmp_path / "merged")])
    baseline = tmp_path / "baseline"  # another figure, with its kept data; it also has MA3PO runs
    shutil.copytree(data, tmp_path / "baseline-grid")
    plot(["--results", str(tmp_path / "baseline-grid"), "--out", str(baseline), "--keep-data"])
    assert len(list((baseline / "data").iterdir())) == 10
    grid = tmp_path / "grid"  # the new arm: MA3PO only
    for run in data.glob("ma3po__*"):
        shutil.copytree(run, grid / run.name)
    capsys.readouterr()
    new = tmp_path / "new"
    report = plot(["--results", str(grid), f"{baseline / 'data'}:mappo", "--out", str(new), "--keep-data"])
    assert _summary_rows(report) == _summary_rows(merged)
    assert sorted(p.name for p in (new / "data").iterdir()) == sorted(p.name for p in grid.iterdir())
    assert f"drawn in place: {baseline / 'data'}:mappo" in capsys.readouterr().out
    again = plot(["--results", str(new / "data"), f"{baseline / 'data'}:mappo", "--out", str(tmp_path / "again")])
    assert _summary_rows(again) == _summary_rows(merged)
    mappo_only = plot(["--results", f"{baseline / 'data'}:mappo", "--out", str(tmp_path / "mappo")])
    assert {r["algo"] for r in mappo_only["rows"]} == {"mappo"}


@pytest.mark.parametrize("pin", ["", ":ma3po"])
def test_plot_results_refuses_a_run_given_twice_naming_both_folders(pin, tmp_path, capsys):
    """The same (env, algorithm, seed) in two folders would count twice in every mean and interval."""
    data = ROOT / "docs" / "results" / "predator-prey-1m-delayed" / "data"
    run = "ma3po__PredatorPrey-3a:reward_delay=20__seed3"
    shutil.copytree(data / run, tmp_path / "grid" / run)
    with pytest.raises(SystemExit):
        script("plot_results").main(["--results", str(tmp_path / "grid"), f"{data}{pin}", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert "seed 3, is in" in err and str(tmp_path / "grid" / run) in err and str(data / run) in err


def test_plot_results_pinned_to_an_algorithm_the_folder_lacks_is_a_usage_error(tmp_path, capsys):
    data = ROOT / "docs" / "results" / "predator-prey-1m-delayed" / "data"
    with pytest.raises(SystemExit):
        script("plot_results").main(["--results", f"{data}:ippo", "--out", str(tmp_path / "o")])
    assert f"no runs of algorithm 'ippo' in {data} (it has ['ma3po', 'mappo'])" in capsys.readouterr().err


def test_a_single_seed_is_tabled_without_a_confidence_interval(tmp_path):
    """One seed has no interval; the table printed a zero-width one (``578.16 ± 0.00``)."""
    from sb3_ma3po.experiments.plots import make_report, markdown_table

    ant = ROOT / "docs" / "results" / "ant-1m" / "data"
    shutil.copytree(ant / "mappo__MaMuJoCo-Ant-4x2__seed0", tmp_path / "one" / "mappo__MaMuJoCo-Ant-4x2__seed0")
    table = markdown_table(make_report(str(tmp_path / "one"), str(tmp_path / "out"))["rows"])
    assert "± 0.00" not in table and table.count("(one seed, no CI)") == 3  # training return and both evaluations
    several = markdown_table(make_report(str(ant), str(tmp_path / "out"))["rows"])
    assert "no CI" not in several and "1297.80 ± 1653.40" in several


def test_the_eta_figure_is_made_for_a_learned_intrinsic_reward_only(tmp_path):
    """Committed delayed Walker2d grids: a learned η gets its figure, a constant ``r_in`` (η untrained) none."""
    from sb3_ma3po.experiments.plots import make_report

    results = ROOT / "docs" / "results"
    learned = make_report(str(results / "walker-delayed-1m-beta1e-2" / "data"), str(tmp_path / "learned"))
    constant = make_report(str(results / "walker-delayed-1m-bonus2" / "data"), str(tmp_path / "constant"))
    eta = "MaMuJoCo-Walker2d-2x3_reward_delay-20_eta.png"
    assert eta in {Path(f).name for f in learned["figures"]}
    names = {Path(f).name for f in constant["figures"]}
    assert eta not in names and "MaMuJoCo-Walker2d-2x3_reward_delay-20_intrinsic_reward.png" in names


def test_intrinsic_diagnostics_splits_the_share_into_its_factors(tmp_path):
    """share = w·std(r_in)/std(r) with w = λ·σ_r: the script recovers σ_r from w and λ and the rollout's stds."""
    run = tmp_path / "data" / "ma3po__X__seed0"
    run.mkdir(parents=True)
    config = {"overrides": {"intrinsic_coef": 0.5}, "hyperparams": {"intrinsic_coef": "0.1"}}
    (run / "config.json").write_text(json.dumps(config))
    rng = np.random.default_rng(0)
    team, intrinsic = rng.normal(0, 2.0, 4000), rng.normal(0, [0.1, 0.3], (4000, 2))
    np.savez(run / "intrinsic_samples.npz", team_rewards=team, intrinsic_rewards=intrinsic, intrinsic_weight=np.float32(1.5))
    (tmp_path / "data" / "mappo__X__seed0").mkdir()  # no samples: not listed
    defaults = tmp_path / "data" / "ma3po__X__seed1"  # neither override nor YAML value: MA3PO's defaults
    defaults.mkdir()
    (defaults / "config.json").write_text(json.dumps({"overrides": {}, "hyperparams": {}}))
    np.savez(
        defaults / "intrinsic_samples.npz", team_rewards=team, intrinsic_rewards=intrinsic, intrinsic_weight=np.float32(0.3)
    )
    found = script("intrinsic_diagnostics").main([str(tmp_path / "data")])
    row, default_row = found.values()
    assert default_row["lambda"] == 0.1 and default_row["running_std"] == pytest.approx(3.0)  # λ 0.1, reward_std
    assert row["lambda"] == 0.5 and row["running_std"] == pytest.approx(3.0)  # the override's λ, not the YAML's
    assert row["rollout_std"] == pytest.approx(team.std()) and row["ratio"] == pytest.approx(3.0 / team.std())
    # over samples and agents together, as MA3PO logs train/intrinsic_reward_share (it averaged per-agent stds,
    # which differ here: 0.1 and 0.3)
    assert row["intrinsic_std"] == pytest.approx(intrinsic.std()) and intrinsic.std() > 1.1 * intrinsic.std(axis=0).mean()
    assert row["share"] == pytest.approx(1.5 * intrinsic.std() / team.std())
    with pytest.raises(SystemExit):
        script("intrinsic_diagnostics").main([str(tmp_path / "data" / "mappo__X__seed0")])  # no MA3PO run there
    # two results folders of one parent: a row each (they were keyed by the parent's name, the second replaced the first)
    for grid in ("grid-a", "grid-b"):
        shutil.copytree(tmp_path / "data", tmp_path / "results" / grid)
    rows = script("intrinsic_diagnostics").main([str(tmp_path / "results" / "grid-a"), str(tmp_path / "results" / "grid-b")])
    assert len(rows) == 4 and {name.rsplit("/", 1)[0] for name in rows} == {
        str(tmp_path / "results" / g) for g in ("grid-a", "grid-b")
    }


def test_compare_results_compares_a_configuration_with_the_first_folders(tmp_path, capsys):
    """Two committed grids of MAPPO on Hopper (constant lr, 3 seeds; annealed lr, 5 seeds): one row, the figure, the
    table, the errors."""
    from sb3_ma3po.experiments.plots import compare, final_returns, load_results

    base, other = (str(ROOT / "docs" / "results" / name / "data") for name in ("hopper-1m-state-critic", "hopper-1m-linlr"))
    compare_results = script("compare_results")
    (row,) = compare_results.main(["--results", base, other, "--labels", "constant", "annealed", "--out", str(tmp_path)])
    key = ("MaMuJoCo-Hopper-3x1", "mappo")
    expected = compare(final_returns(load_results(other)[key]), final_returns(load_results(base)[key]))
    assert (row["env_id"], row["algo"], row["base"], row["other"]) == (*key, "constant", "annealed")
    assert row["return"] == expected and (len(row["eval_other"]), len(row["eval_base"])) == (5, 3)
    figure = (tmp_path / "MaMuJoCo-Hopper-3x1_mappo_compared.png").read_bytes()
    assert len(figure) > 10_000 and int.from_bytes(figure[16:20], "big") == 2 * 6 * 110  # two panels: steps, wall time
    table = rows(tmp_path / "compared.csv")  # one line per measure, the numbers of the row
    assert [(r["algo"], r["measure"], r["base"], r["other"]) for r in table] == [
        ("mappo", "return", "constant", "annealed"),
        ("mappo", "eval", "constant", "annealed"),
    ]
    for line, kind in zip(table, ("return", "eval")):
        assert (line["n_other"], line["n_base"], line["seeds"]) == ("5", "3", "0 1 2 3 4")
        assert float(line["mean_other"]) == pytest.approx(row[f"{kind}_other"].mean(), rel=1e-3)
        for k in ("difference", "welch_p", "prob_improvement_low"):
            assert float(line[k]) == pytest.approx(row[kind][k], rel=1e-3), (kind, k)
    assert f"| {format_p(row['return']['welch_p'])} |" in capsys.readouterr().out
    for argv, message in (
        (["--results", base], "needs at least 2 folders, got 1"),
        (["--results", base, other, "--labels", "one"], "one label per --results folder: 2, got 1"),
        (["--results", base, str(tmp_path / "missing")], "not a folder"),
        (["--results", base, str(ROOT / "docs" / "results" / "walker-1m" / "data")], "is in another of the folders"),
    ):
        with pytest.raises(SystemExit):
            compare_results.main(argv)
        assert message in capsys.readouterr().err


@pytest.mark.parametrize(
    ("p", "text"), [(0.531, "0.53"), (0.1, "0.10"), (0.0534, "0.053"), (0.0021, "0.0021"), (2.04e-5, "2e-05"), (np.nan, "nan")]
)
def test_p_values_are_printed_with_two_significant_digits_below_one_tenth(p, text):
    assert format_p(p) == text


def test_compare_results_on_the_seeds_both_ran():
    """The local proxy critic (seeds 0-2) against the centralised one (seeds 0-4): every seed of each folder by
    default (the committed -654, p = 0.40), only seeds 0-2 of both with --common-seeds (-800, p = 0.39)."""
    base, other = (str(ROOT / "docs" / "results" / name / "data") for name in ("walker-1m", "walker-1m-local-proxy"))
    compare_results = script("compare_results")
    (every,) = [r for r in compare_results.main(["--results", base, other]) if r["algo"] == "ma3po"]
    (common,) = [r for r in compare_results.main(["--results", base, other, "--common-seeds"]) if r["algo"] == "ma3po"]
    assert (len(every["return_base"]), len(every["return_other"])) == (5, 3) and every["seeds"] == [0, 1, 2, 3, 4]
    assert (len(common["return_base"]), len(common["return_other"])) == (3, 3) and common["seeds"] == [0, 1, 2]
    assert every["return"]["difference"] == pytest.approx(-654.0, abs=0.1)
    assert common["return"]["difference"] == pytest.approx(-799.7, abs=0.1)
    assert common["eval"]["welch_p"] == pytest.approx(0.193, abs=0.001)


def test_compare_results_compares_one_algorithm_with_another_across_folders(tmp_path, capsys):
    """``FOLDER:ALGO``: the learned offset's MA3PO (seeds 0-4) against the 10-seed study's MAPPO on the same seeds
    (the committed +106, p = 0.84); an unpinned folder still compares like with like; an algorithm the folder does
    not have is refused by name."""
    from sb3_ma3po.experiments.plots import compare, final_returns, load_results

    mappo, offset = (
        str(ROOT / "docs" / "results" / name / "data")
        for name in ("hopper-delayed-1m-10seeds", "hopper-delayed-1m-learned-offset")
    )
    compare_results = script("compare_results")
    (row,) = compare_results.main(["--results", f"{mappo}:mappo", f"{offset}:ma3po", "--common-seeds", "--out", str(tmp_path)])
    env_id = "MaMuJoCo-Hopper-3x1:reward_delay=20"
    base = [run for run in load_results(mappo)[(env_id, "mappo")] if run["seed"] < 5]
    expected = compare(final_returns(load_results(offset)[(env_id, "ma3po")]), final_returns(base))
    assert (row["algo"], row["algo_other"], row["seeds"]) == ("mappo", "ma3po", [0, 1, 2, 3, 4])
    assert {key: row["return"][key] for key in expected} == expected and expected["difference"] == pytest.approx(106, abs=1)
    # --common-seeds: seed for seed too, the paired t-test of the five differences
    differences = final_returns(load_results(offset)[(env_id, "ma3po")]) - final_returns(base)
    assert row["return"]["paired_difference"] == pytest.approx(differences.mean())
    assert row["return"]["paired_p"] == pytest.approx(stats.ttest_rel(differences, np.zeros(5)).pvalue)
    assert "| MA3PO vs MAPPO |" in capsys.readouterr().out
    assert [(r["algo"], r["algo_other"]) for r in rows(tmp_path / "compared.csv")] == [("mappo", "ma3po")] * 2
    # the figure is named after both algorithms, not after the first folder's alone
    assert [path.name for path in tmp_path.glob("*.png")] == ["MaMuJoCo-Hopper-3x1_reward_delay-20_mappo_ma3po_compared.png"]
    (half,) = compare_results.main(["--results", f"{mappo}:mappo@0-4", f"{mappo}@5-9"])  # unpinned: MAPPO, not MA3PO
    assert half["algo_other"] == "mappo" and half["seeds_base"] == [0, 1, 2, 3, 4] and half["seeds_other"] == [5, 6, 7, 8, 9]
    for argv, message in (
        (["--results", f"{mappo}:ippo", offset], "no runs of algorithm 'ippo'"),
        (["--results", f"{mappo}:mappo", offset], "is in another of the folders"),  # the offset folder has no MAPPO
        # one run in both: Welch and P(better) take the two for independent runs (this gave p = 1, 'no difference')
        (["--results", f"{mappo}:mappo", mappo], "run(s) are in both"),
        (["--results", f"{mappo}@0-4", f"{mappo}@3-6"], "2 run(s) are in both"),
        (["--results", f"{mappo}@0-4", f"{mappo}@5-9", "--common-seeds"], "have no seed in common"),
    ):
        with pytest.raises(SystemExit):
            compare_results.main(argv)
        assert message in capsys.readouterr().err


def test_compare_results_joins_folders_into_one_configuration(tmp_path, capsys):
    """``A+B``: the learned η's 10 delayed-Hopper seeds, 0-4 in one folder and 5-9 in another, are one configuration
    (pinned to MA3PO, so matched with the other folder's MA3PO), equal to the runs of both loaded together; parts
    of different algorithms match by algorithm; a run in two parts, or a part that is not a folder, is refused."""
    from sb3_ma3po.experiments.plots import compare, final_returns, load_results

    first, second, bonus = (
        str(ROOT / "docs" / "results" / f"hopper-delayed-1m{name}" / "data") for name in ("-beta1e-2", "-10seeds", "-bonus")
    )
    compare_results = script("compare_results")
    (row,) = compare_results.main(["--results", f"{first}:ma3po+{second}:ma3po", bonus, "--labels", "learned", "0.7"])
    env_id = "MaMuJoCo-Hopper-3x1:reward_delay=20"
    joined = load_results([f"{first}:ma3po", f"{second}:ma3po"])[(env_id, "ma3po")]
    assert sorted(run["seed"] for run in joined) == list(range(10)) and row["seeds"] == list(range(10))
    assert row["return"] == compare(final_returns(load_results(bonus)[(env_id, "ma3po")]), final_returns(joined))
    walker = [str(ROOT / "docs" / "results" / name / "data") for name in ("walker-1m", "walker-1m-lr3e-4", "walker-1m-bonus")]
    both = compare_results.main(["--results", f"{walker[0]}:ma3po+{walker[1]}:mappo", walker[2]])
    assert sorted((r["algo"], r["algo_other"]) for r in both) == [("ma3po", "ma3po"), ("mappo", "mappo")]
    assert {r["other"] for r in both} == {"walker-1m-bonus"}
    for argv, message in (
        (["--results", f"{first}+{first}", bonus], "give each run once"),
        (["--results", f"{first}+{tmp_path / 'missing'}", bonus], "missing is not a folder"),
    ):
        with pytest.raises(SystemExit):
            compare_results.main(argv)
        assert message in capsys.readouterr().err


def test_a_seed_selection_takes_those_seeds_of_a_folder(tmp_path):
    """``FOLDER[:ALGO]@SEEDS``: lists and inclusive ranges; a folder whose own name has an ``@`` is that folder; a
    selected seed the folder lacks, or a range that runs backwards, is refused by name."""
    from sb3_ma3po.experiments.plots import NoRunsError, load_results, parse_results_spec, split_seed_selection

    assert split_seed_selection("a/b:ma3po@0-2,5") == ("a/b:ma3po", {0, 1, 2, 5})
    assert split_seed_selection("a/b@3") == ("a/b", {3}) and split_seed_selection("a/b") == ("a/b", None)
    assert split_seed_selection("a/b@x") == ("a/b@x", None)  # not a selection: a name
    assert parse_results_spec("a/b:ma3po@0-4") == ("a/b", "ma3po")
    named = tmp_path / "run@2"
    named.mkdir()
    assert split_seed_selection(named) == (str(named), None)
    with pytest.raises(ValueError, match="the seed range 4-1 runs backwards"):
        split_seed_selection("a/b@0,4-1")
    data = ROOT / "docs" / "results" / "hopper-delayed-1m-bonus2" / "data"  # MA3PO, seeds 0-9
    key = ("MaMuJoCo-Hopper-3x1:reward_delay=20", "ma3po")
    every = load_results(data)[key]
    assert [run["seed"] for run in load_results(f"{data}:ma3po@0-4")[key]] == [0, 1, 2, 3, 4]
    chosen = load_results(f"{data}@1,3,8-9")[key]
    assert [run["seed"] for run in chosen] == [1, 3, 8, 9]
    assert all(np.array_equal(run["episodes"]["return"], every[run["seed"]]["episodes"]["return"]) for run in chosen)
    with pytest.raises(NoRunsError, match=r"no runs of seed\(s\) \[10, 11\] in .* of ma3po"):
        load_results(f"{data}:ma3po@8-11")
    # a selected seed whose run has no episodes (yet) is missing too
    shutil.copytree(data, tmp_path / "emptied")
    (tmp_path / "emptied" / "ma3po__MaMuJoCo-Hopper-3x1:reward_delay=20__seed3" / "episodes.csv").write_text(
        "joint_steps,wall_time,return,length\n"
    )
    with pytest.raises(NoRunsError, match=r"no runs with episodes of seed\(s\) \[3\]"):
        load_results(f"{tmp_path / 'emptied'}@3-4")
    # plot_results.py --keep-data copies the selected runs only (of a grid; another figure's data is drawn in place)
    shutil.copytree(data, tmp_path / "grid")
    copied, in_place = script("plot_results").keep_data([f"{tmp_path / 'grid'}@2-3"], tmp_path / "figure")
    assert (copied, in_place) == (2, []) and sorted(p.name[-5:] for p in (tmp_path / "figure" / "data").iterdir()) == [
        "seed2", "seed3"]  # fmt: skip


def test_compare_results_with_a_seed_selection_matches_a_copy_of_those_seeds(tmp_path, capsys):
    """The constant bonus's first five seeds against the learned offset (the committed comparison, which was made from a
    copy of those five runs): ``@0-4`` gives the same ``compared.csv`` byte for byte; a bad selection is refused."""
    R = ROOT / "docs" / "results"
    compare_results = script("compare_results")
    args = [f"{R / 'hopper-delayed-1m-offset2' / 'data'}", f"{R / 'hopper-delayed-1m-offset2-centred' / 'data'}",
            "--labels", "constant r_in 2.0", "2.0 + learned eta", "2.0 + centred eta"]  # fmt: skip
    first_five = f"{R / 'hopper-delayed-1m-bonus2' / 'data'}:ma3po@0-4"
    compared = compare_results.main(["--results", first_five, *args, "--out", str(tmp_path)])
    assert [row["seeds"] for row in compared] == [[0, 1, 2, 3, 4]] * 2
    committed = rows(R / "hopper-delayed-1m-offset2" / "compared.csv")  # written before the columns added at the end
    now = rows(tmp_path / "compared.csv")
    assert [{key: line[key] for key in committed[0]} for line in now] == committed
    assert {line["seeds_other"] for line in now} == {"0 1 2 3 4"} and {line["unfinished_base"] for line in now} == {"0"}
    for spec, message in (("@4-0", "the seed range 4-0 runs backwards"), (":ma3po@9-10", r"no runs of seed(s) [10]")):
        with pytest.raises(SystemExit):
            compare_results.main(["--results", f"{R / 'hopper-delayed-1m-bonus2' / 'data'}{spec}", *args])
        assert message in capsys.readouterr().err
    # two selections of one folder: labelled apart by default, so that neither replaces the other
    (row,) = compare_results.main(["--results", first_five, f"{R / 'hopper-delayed-1m-bonus2' / 'data'}:ma3po@5-9"])
    assert (row["base"], row["other"]) == ("hopper-delayed-1m-bonus2 ma3po@0-4", "hopper-delayed-1m-bonus2 ma3po@5-9")
    assert row["seeds"] == list(range(10)) and row["return"]["difference"] != 0
    with pytest.raises(SystemExit):
        compare_results.main(["--results", first_five, first_five, "--labels", "same", "same"])
    assert "each configuration needs its own label" in capsys.readouterr().err


def test_bench_algos_times_each_meta_gradient_estimator_against_mappo(capsys):
    """``scripts/bench_algos.py`` with ``ma3po:<estimator>`` variants: one row each, MAPPO's own ratios exactly 1,
    and an iteration-time ratio that is the inverse of the throughput ratio."""
    script("bench_algos").main(
        ["--envs", "PredatorPrey-3a", "--algos", "mappo", "ma3po:linear", "ma3po:unrolled", "--n-envs", "2",
         "--n-steps", "32", "--batch-size", "32", "--n-epochs", "2", "--iterations", "1", "--rounds", "1"]
    )  # fmt: skip
    rows = {line.split(" | ")[1]: line.strip("| \n").split(" | ") for line in capsys.readouterr().out.splitlines()
            if line.startswith("| PredatorPrey-3a")}  # fmt: skip
    assert list(rows) == ["mappo", "ma3po:linear", "ma3po:unrolled"]
    assert rows["mappo"][6] == "1.00" and rows["mappo"][8] == "1.00"
    assert all(row[9:] == ["-", "-"] for row in rows.values())  # no sb3-ppo row here, and one round has no interval
    for name in ("ma3po:linear", "ma3po:unrolled"):  # each printed to 2 decimals: the inverse up to their rounding
        ratio = float(rows[name][6])
        assert float(rows[name][8]) == pytest.approx(1 / ratio, abs=0.005 + 0.005 / ratio**2)
    settings = argparse.Namespace(iterations=1, n_steps=8, n_envs=1, n_epochs=1, batch_size=8)
    for name in META_GRADIENTS:  # the variant is MA3PO with that estimator
        model, _, _ = script("bench_algos").build(f"ma3po:{name}", "PredatorPrey-3a", settings, 0)
        assert type(model) is MA3PO and model.meta_gradient == name
        model.env.close()
    with pytest.raises(SystemExit):
        script("bench_algos").main(["--algos", "ma3po:exact"])
    assert "invalid choice: 'ma3po:exact'" in capsys.readouterr().err


def test_bench_algos_rotates_the_order_and_gives_the_medians_interval(capsys, monkeypatch):
    """Each round starts with the next algorithm; the interval columns are the order statistics whose coverage of
    the median is the smallest one of at least 95% (scipy's binomial), absent below 6 rounds."""
    bench = script("bench_algos")
    from scipy.stats import binom

    for n in range(1, 31):
        values = list(np.random.default_rng(n).normal(size=n))
        coverage = [1 - 2 * binom.cdf(k - 1, n, 0.5) for k in range(1, n // 2 + 1)]
        widest = [k for k, c in zip(range(1, n // 2 + 1), coverage) if c >= 0.95]
        expected = None if not widest else (sorted(values)[widest[-1] - 1], sorted(values)[n - widest[-1]])
        assert bench.median_interval(values) == expected, n
    assert bench.median_interval(list(range(9))) == (1, 7) and bench.median_interval(list(range(5))) is None

    calls = []
    speeds = {"mappo": 100.0, "ma3po": 90.0, "ppo": 80.0}

    def fake_run(algo, env_id, args, seed):  # the timing loop only: the real run is the test above
        calls.append(algo)
        return {"total": speeds[algo] * (1 + 0.01 * len(calls)), "rollout": 0.0, "train": 0.0}

    monkeypatch.setattr(bench, "run", fake_run)
    bench.main(["--envs", "PredatorPrey-3a", "--algos", "mappo", "ma3po", "ppo", "--rounds", "6"])
    assert calls == ["mappo", "ma3po", "ppo", "ma3po", "ppo", "mappo", "ppo", "mappo", "ma3po"] * 2
    rows = {line.split(" | ")[1]: line.strip("| \n").split(" | ") for line in capsys.readouterr().out.splitlines()
            if line.startswith("| PredatorPrey-3a")}  # fmt: skip
    ratios = [90 * (1 + 0.01 * (3 * r + calls[3 * r : 3 * r + 3].index("ma3po") + 1))
              / (100 * (1 + 0.01 * (3 * r + calls[3 * r : 3 * r + 3].index("mappo") + 1))) for r in range(6)]  # fmt: skip
    assert rows["ma3po"][10] == f"{min(ratios):.2f}-{max(ratios):.2f}"  # 6 rounds: the range is the 95% interval
    assert rows["mappo"][10] == "1.00-1.00" and rows["ma3po"][9] == "-"


def test_episode_endings_splits_the_last_episodes_into_full_length_and_cut_short(capsys):
    """``scripts/episode_endings.py`` on committed Ant runs: per run the last 100 episodes' mean, the share that ran
    to the time limit (1000 steps) and each kind's mean, which recombine into that mean; the spec's row is the mean
    over its runs."""
    from sb3_ma3po.experiments.plots import _read_csv

    data = ROOT / "docs" / "results" / "ant-1m-batch128" / "data"
    found = script("episode_endings").main(["--results", f"{data}@2-3"])
    assert len(found) == 2
    for name, row in found.items():
        episodes = _read_csv(Path(name) / "episodes.csv")
        returns, lengths = episodes["return"][-100:], episodes["length"][-100:]
        assert row["episodes"] == 100 and row["ret"] == pytest.approx(returns.mean())
        assert row["full"] == pytest.approx((lengths == 1000).mean()) and 0 < row["full"] < 1
        assert row["ret_full"] == pytest.approx(returns[lengths == 1000].mean())
        assert row["full"] * row["ret_full"] + (1 - row["full"]) * row["ret_short"] == pytest.approx(row["ret"])
        assert row["ret_full"] > row["ret_short"]  # a fall costs the rest of the episode's rewards
    out = capsys.readouterr().out
    mean = np.mean([row["ret"] for row in found.values()])
    assert f"@2-3: mean of 2 | | {mean:.0f} |" in out
    (one,) = script("episode_endings").main(["--results", f"{data}@2", "--last", "10"]).values()
    assert one["episodes"] == 10 and one["ret"] != found[str(data / "mappo__MaMuJoCo-Ant-4x2__seed2")]["ret"]
    with pytest.raises(SystemExit):
        script("episode_endings").main(["--results", str(data), "--last", "0"])
    assert "--last must be >= 1 episode" in capsys.readouterr().err


def test_kl_spikes_finds_the_one_phase_that_broke_a_committed_run(capsys):
    """``scripts/kl_spikes.py`` on a committed grid (HARL's setting at γ = 0.995, MAPPO, 3 seeds): seed 2's collapse
    from ≈ 3500 to ≈ 50 follows one phase of KL ≈ 1.1, a hundred times its median; the largest fall of each run is
    that of its best-so-far return, here seed 2's."""
    data = ROOT / "docs" / "results" / "hopper-harl-2m-gamma0.995" / "data"
    found = script("kl_spikes").main(["--results", f"{data}:mappo"])
    assert len(found) == 3
    row = found[str(data / "mappo__MaMuJoCo-Hopper-3x1:observe_state=True__seed2")]
    (broke,) = [spike for spike in row["spikes"] if spike["kl"] > 1.0]
    assert broke["kl"] > 100 * row["median_kl"] and broke["ret"] > 3000 and broke["ret_after"] < 100
    assert row["fall"]["from_ret"] > 3500 and row["fall"]["to_ret"] < 100
    assert row["fall"]["from_steps"] < broke["joint_steps"] < row["fall"]["to_steps"]
    assert all(spike["kl"] > 10 * r["median_kl"] for r in found.values() for spike in r["spikes"])
    for argv, message in (
        (["--factor", "1"], "--factor must be > 1"),
        (["--after", "-1"], "--after must be >= 0"),
        (["--windows", "-5"], "--windows must be >= 0"),
    ):
        with pytest.raises(SystemExit):
            script("kl_spikes").main(["--results", str(data), *argv])
        assert message in capsys.readouterr().err


def test_kl_spikes_windows_show_a_slow_slide_of_the_sampled_policy(capsys):
    """``--windows``: seed 1's slide in HARL's setting (3312 -> 1268 over 500k joint steps) in windows of 50k, from
    two before its best to one after its lowest. The windows' returns and shares of full-length episodes are those
    of the episodes that ended in them; the slide is in the episodes that run to the time limit (98% at the start,
    22% at the bottom), while the deterministic evaluations in the windows stay above 3300 but one."""
    from sb3_ma3po.experiments.plots import _read_csv

    data = ROOT / "docs" / "results" / "hopper-harl-2m-gamma0.995" / "data"
    (row,) = script("kl_spikes").main(["--results", f"{data}:mappo@1", "--windows", "50000"]).values()
    windows, fall = row["windows"], row["fall"]
    assert windows[0]["start"] == fall["from_steps"] - 100_000
    assert windows[-2]["start"] < fall["to_steps"] <= windows[-2]["start"] + 50_000 == windows[-1]["start"]
    episodes = _read_csv(data / "mappo__MaMuJoCo-Hopper-3x1:observe_state=True__seed1" / "episodes.csv")
    for window in windows:
        ended = (episodes["joint_steps"] > window["start"]) & (episodes["joint_steps"] <= window["start"] + 50_000)
        assert window["episodes"] == ended.sum() and window["ret"] == pytest.approx(episodes["return"][ended].mean())
        assert window["full"] == pytest.approx((episodes["length"][ended] == 1000).mean())
    iterations = _read_csv(data / "mappo__MaMuJoCo-Hopper-3x1:observe_state=True__seed1" / "iterations.csv")
    evaluations = _read_csv(data / "mappo__MaMuJoCo-Hopper-3x1:observe_state=True__seed1" / "evaluations.csv")
    for window in windows:
        phases = (iterations["joint_steps"] > window["start"]) & (iterations["joint_steps"] <= window["start"] + 50_000)
        assert window["max_kl"] == iterations["approx_kl"][phases].max()
        assert window["value_loss"] == pytest.approx(iterations["value_loss"][phases].mean())
        assert window["min_explained_variance"] == iterations["explained_variance"][phases].min()
        assert window["std"] == pytest.approx(iterations["std"][phases].mean())
        evaluated = (evaluations["joint_steps"] > window["start"]) & (evaluations["joint_steps"] <= window["start"] + 50_000)
        if evaluated.any():
            assert window["eval"] == pytest.approx(evaluations["return_mean"][evaluated].mean())
        else:
            assert np.isnan(window["eval"])
    assert windows[0]["full"] > 0.95 and min(w["full"] for w in windows) < 0.25
    evaluated = [w["eval"] for w in windows if not np.isnan(w["eval"])]
    assert len(evaluated) >= 6 and sum(e < 3300 for e in evaluated) == 1
    assert "| full length |" in capsys.readouterr().out


def test_one_spelling_per_env_variant(tmp_path):
    """`observe_state=true` and `=True` (or the options in another order) were two run folders, two curves, two
    rows; now one canonical spelling: sorted keys, values as Python writes them."""
    from sb3_ma3po.experiments import runner
    from sb3_ma3po.experiments.plots import load_results

    canonical = runner.canonical_env_spec
    assert canonical("MaMuJoCo-Hopper-3x1:observe_state=true") == "MaMuJoCo-Hopper-3x1:observe_state=True"
    assert canonical("X:reward_delay=20,observe_state=TRUE") == canonical("X:observe_state=True,reward_delay=20")
    assert canonical("X:observe_state=True,reward_delay=20") == "X:observe_state=True,reward_delay=20"
    assert canonical("PredatorPrey-3a") == "PredatorPrey-3a" and canonical("X:mode=abc") == "X:mode=abc"
    assert runner.parse_env_spec(canonical("X:name='20'")) == ("X", {"name": "20"})  # the string, not the number
    (spec,) = runner.grid(["mappo"], ["MaMuJoCo-Hopper-3x1:observe_state=true"], [0])
    assert spec.name == "mappo__MaMuJoCo-Hopper-3x1:observe_state=True__seed0"  # the committed folders' spelling
    assert len(runner.grid(["mappo"], ["PredatorPrey-3a:view_radius=1", "PredatorPrey-3a:view_radius=1.0"], [0])) == 2
    # runs of an older spelling are grouped with the canonical one
    committed = ROOT / "docs" / "results" / "hopper-harl-2m-lrkl0.01" / "data"
    for seed in (0, 1):
        name = f"mappo__MaMuJoCo-Hopper-3x1:observe_state=True__seed{seed}"
        shutil.copytree(committed / name, tmp_path / name)
    config = json.loads((tmp_path / name / "config.json").read_text())
    (tmp_path / name / "config.json").write_text(json.dumps({**config, "env_id": "MaMuJoCo-Hopper-3x1:observe_state=true"}))
    assert {key: len(runs) for key, runs in load_results(tmp_path).items()} == {
        ("MaMuJoCo-Hopper-3x1:observe_state=True", "mappo"): 2
    }


def test_params_env_kwargs_update_the_yamls_key_by_key(tmp_path):
    """`-params env_kwargs:dict(reward_delay=20)` replaced the YAML's env_kwargs (on predator-prey, view_radius fell
    back to None: full observability); now it updates them, with an env spec's options on top."""
    from sb3_ma3po.experiments import runner

    spec = runner.RunSpec("mappo", "PredatorPrey-3a:max_cycles=10", 0, n_timesteps=100,
                          overrides={"env_kwargs": {"reward_delay": 5, "max_cycles": 20}})  # fmt: skip
    manager, _, saved = runner._manager(spec, tmp_path)
    assert manager.env_kwargs == {"view_radius": 1.5, "reward_delay": 5, "max_cycles": 10} == saved["env_kwargs"]
    assert manager.eval_env_kwargs == manager.env_kwargs
