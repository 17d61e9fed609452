"""Stores read as DataFrames: the report's own tables, the runs and curves, rliable's form,
and stores that are not ours, damaged or newer."""

from __future__ import annotations

import sqlite3
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import indoor

SWEEP = """\
store = "tiny.sqlite"
sweep_seed = 1
seeds = 4
seeds_per_job = 2
agents = ["qlearning-boltzmann", "sarsa-egreedy"]

[protocol]
blocks = 5
train_episodes_per_block = 10
test_episodes = 5
max_steps = 200

[[noise]]
layouts = ["b3"]
sigmas = [0.5]

[[semantic]]
layouts = ["v3"]
target = "teleporting:0.5"
g_train = "random"
"""


@pytest.fixture(scope="module")
def sweep(indoor_bin: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small sweep run by `indoor run` (its report written beside it)."""
    d = tmp_path_factory.mktemp("sweep")
    (d / "tiny.toml").write_text(SWEEP)
    subprocess.run([str(indoor_bin), "run", "tiny.toml", "--workers", "1"], cwd=d, check=True, capture_output=True)
    return d


def test_summary_and_claims_equal_the_reports(sweep: Path) -> None:
    store = indoor.open_store(sweep / "tiny.sqlite")
    pd.testing.assert_frame_equal(store.summary(), pd.read_csv(sweep / "tiny-report" / "summary.csv"))
    pd.testing.assert_frame_equal(store.claims(), pd.read_csv(sweep / "tiny-report" / "claims.csv"))
    assert len(store.summary()) == 4  # 2 comparisons x 2 agents


def test_summary_has_the_rank_statistics(sweep: Path) -> None:
    """Beside the t-test: Mann-Whitney, P(G > L), the IQMs and the win shares, per cell."""
    summary = indoor.open_store(sweep / "tiny.sqlite").summary()
    live = summary[~summary.trivial]
    assert len(live) == 4
    verdicts = {"GBetter", "LBetter", "NoDifference", "Undetermined"}
    assert set(summary.rank_verdict) <= verdicts
    assert (summary.verdicts_differ == (summary.rank_verdict != summary.verdict)).all()
    assert set(summary.mann_whitney_method.dropna()) <= {"exact", "asymptotic"}
    # 4 seeds a side: P(G > L) = U / 16, inside its interval, all within [0, 1].
    pi = live.p_improvement
    assert np.allclose(pi, live.mann_whitney_u / 16)
    assert ((pi >= 0) & (pi <= 1)).all()
    assert ((live.p_improvement_lower >= 0) & (live.p_improvement_upper <= 1)).all()
    assert (live.p_improvement_lower <= live.p_improvement_upper).all()
    tested = live[live.mann_whitney_p.notna()]
    assert (tested.mann_whitney_p_holm >= tested.mann_whitney_p).all()
    for side in "lg":
        assert (live[f"{side}_iqm_lower"] <= live[f"{side}_iqm_upper"]).all()
        assert set(live[f"{side}_win_share"]) <= {0.0, 0.25, 0.5, 0.75, 1.0}
    assert (summary.win_threshold == 0.0).all()


def test_runs_and_curves(sweep: Path) -> None:
    store = indoor.open_store(sweep / "tiny.sqlite")
    runs = store.runs()
    # b3: L on the noisy target, G on the noise-free world; v3: L on teleporting, G on random.
    assert len(runs) == 2 * 2 * 2 * 4
    assert set(runs.agent) == {"qlearning-boltzmann", "sarsa-egreedy"}
    curves = store.curves()
    assert set(curves.block) == {1, 2, 3, 4, 5}
    merged = curves.merge(runs[["run", "train"]], on="run")
    assert ((merged.side == "L") == (merged.train == merged.target)).all()
    assert len(curves) == len(runs) * 5  # one target a run here
    scores = store.scores()
    assert set(scores) == {f"{a}/{s}" for a in runs.agent.unique() for s in "LG"}
    for table in scores.values():
        assert table.shape == (4, 2) and np.isfinite(table).all()  # 4 seeds x 2 targets
    last = curves[curves.block == 5].merge(runs[["run", "agent", "seed"]], on="run")
    one = last[(last.agent == "sarsa-egreedy") & (last.side == "L")]
    for j, target in enumerate(sorted(one.target.unique())):
        by_seed = one[one.target == target].sort_values("seed").score.to_numpy()
        np.testing.assert_array_equal(scores["sarsa-egreedy/L"][:, j], by_seed)


SETS = SWEEP.replace('"tiny.sqlite"', '"sets.sqlite"') + "\n[hyper_grid]\ntemperature = [1.5, 5]\n"


@pytest.fixture(scope="module")
def sets_sweep(indoor_bin: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The small sweep under two temperatures (its report written beside it)."""
    d = tmp_path_factory.mktemp("sets")
    (d / "sets.toml").write_text(SETS)
    subprocess.run([str(indoor_bin), "run", "sets.toml", "--workers", "1"], cwd=d, check=True, capture_output=True)
    return d


def test_a_sweep_of_hyper_parameter_sets(sets_sweep: Path, sweep: Path) -> None:
    store = indoor.open_store(sets_sweep / "sets.sqlite")
    sets = store.hyper_sets()
    assert list(sets.name) == ["temperature=1.5", "temperature=5"]
    assert list(sets.reference) == [True, False]
    assert list(sets.temperature) == [1.5, 5.0] and list(sets.blocks) == [5, 5]
    summary = store.summary()
    pd.testing.assert_frame_equal(summary, pd.read_csv(sets_sweep / "sets-report" / "summary.csv"))
    assert len(summary) == 2 * 4 and set(summary.hyper) == set(sets.name)
    runs = store.runs()
    # The temperature acts on the Boltzmann agent only: the epsilon-greedy runs are stored once.
    assert set(runs[runs.agent == "sarsa-egreedy"].hyper) == {"temperature=1.5"}
    assert set(runs[runs.agent == "qlearning-boltzmann"].hyper) == set(sets.name)
    with pytest.raises(ValueError, match="2 hyper-parameter sets: name one"):
        store.scores()
    with pytest.raises(ValueError, match="no hyper-parameter set 'hot'"):
        store.scores(hyper="hot")
    hot, cool = store.scores(hyper="temperature=5"), store.scores(hyper="temperature=1.5")
    np.testing.assert_array_equal(hot["sarsa-egreedy/L"], cool["sarsa-egreedy/L"])
    assert hot["qlearning-boltzmann/L"].shape == (4, 2)
    assert not np.array_equal(hot["qlearning-boltzmann/L"], cool["qlearning-boltzmann/L"])
    # The reference set's scores are the sweep's without sets (the same runs).
    plain = indoor.open_store(sweep / "tiny.sqlite")
    assert plain.hyper_sets().empty and plain.runs().hyper.isna().all()
    for agent, table in plain.scores().items():
        np.testing.assert_array_equal(cool[agent], table)
    with pytest.raises(ValueError, match="names no hyper-parameter sets"):
        plain.scores(hyper="temperature=5")


def test_a_file_that_is_not_a_store(tmp_path: Path) -> None:
    p = tmp_path / "notes.sqlite"
    p.write_text("hello")
    with pytest.raises(indoor.StoreError, match="not an indoor store"):
        indoor.open_store(p)
    with pytest.raises(indoor.StoreError, match="no such store"):
        indoor.open_store(tmp_path / "missing.sqlite")


def copy_store(sweep: Path, dest: Path) -> Path:
    src = sqlite3.connect(sweep / "tiny.sqlite")
    out = sqlite3.connect(dest)
    src.backup(out)
    src.close()
    out.close()
    return dest


def test_a_damaged_store_names_its_jobs(sweep: Path, tmp_path: Path) -> None:
    p = copy_store(sweep, tmp_path / "damaged.sqlite")
    c = sqlite3.connect(p)
    job = c.execute("SELECT job_id FROM runs ORDER BY job_id LIMIT 1").fetchone()[0]
    c.execute("UPDATE runs SET train_truncated = train_truncated + 1 WHERE job_id = ? AND run_index = 0", (job,))
    c.commit()
    c.close()
    with pytest.raises(indoor.StoreError, match=f"do not match their checksum.*{job}"):
        indoor.open_store(p)


def test_a_newer_store(sweep: Path, tmp_path: Path) -> None:
    p = copy_store(sweep, tmp_path / "newer.sqlite")
    c = sqlite3.connect(p)
    c.execute("PRAGMA user_version = 99")
    c.commit()
    c.close()
    with pytest.raises(indoor.StoreError, match="schema version 99"):
        indoor.open_store(p)
