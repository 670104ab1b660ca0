"""The rules the benchmark's numbers rest on, checked against references the code does not produce:
physics replayed open loop, the TE formula written out by hand, FLARE's window by hand."""

import math

import gymnasium as gym
import numpy as np
import pytest

from pvr_gym.baselines import evaluate
from pvr_gym.data import collect_demos

from conftest import FAST, smoke_submission

pytestmark = pytest.mark.usefixtures("test_pvrs_registered")

pytest.importorskip("imitation", reason="install with scripts/setup.sh")

DEMO = dict(task="DrawerOpen", render_profile="fast", image_size=64)


class _OpenLoop:
    """Replays a fixed action sequence per episode, ignoring observations (a stateful 'policy')."""

    def __init__(self, actions: np.ndarray):
        self.actions = np.asarray(actions, np.float32)
        self.t = 0

    def reset(self, mask) -> None:
        self.t = 0

    def predict(self, obs, deterministic=True):
        n = len(next(iter(obs.values())))
        a = self.actions[min(self.t, len(self.actions) - 1)] if len(self.actions) else np.zeros(4, np.float32)
        self.t += 1
        return np.repeat(a[None], n, axis=0), None


def test_success_is_the_success_flag_at_the_demos_own_step_and_a_still_arm_fails(tmp_path):
    """A demo's actions replayed from its seed succeed at the demo's recorded success step (MuJoCo is
    deterministic); an arm that never moves fails and is counted at the horizon."""
    demos = collect_demos(n=1, root=tmp_path, **DEMO)
    entry = demos.manifest["episodes"][0]
    actions = demos.episode(0, ("actions",))["actions"]
    env = dict(**DEMO, pvr="efficientnet-lite2")
    (replayed,), _ = evaluate(_OpenLoop(actions), env, seeds=[entry["seed"]], num_envs=1)
    assert replayed.success and replayed.steps == entry["success_step"]
    (still,), _ = evaluate(_OpenLoop(np.zeros((0, 4))), {**env, "horizon": 15}, seeds=[entry["seed"]], num_envs=1)
    assert not still.success and still.steps == 15


def _te_by_hand(t: int, frequencies: int = 4, scale: float = 175.0) -> list[float]:
    """The default TE (normalized mode): sin / cos of 2^k * pi * t / s, interleaved."""
    out = []
    for k in range(frequencies):
        angle = (2**k) * math.pi * t / scale
        out += [math.sin(angle), math.cos(angle)]
    return out


# Sub-env i restarts at the steps listed; rows that are not reset must keep their own clock and history.
RESTARTS = {2: [True, False, False], 4: [False, True, False], 5: [True, False, True]}


def _staggered(env_id: str, steps: int = 7):
    """Yields (obs, clock) after each step of a 3-env vector env whose sub-envs restart at staggered
    steps (``RESTARTS``); ``clock`` is each row's own step since its reset, counted here."""
    n = 3
    vec = gym.make_vec(env_id, num_envs=n, **FAST, horizon=50)
    actions = np.random.default_rng(3).uniform(-1, 1, (steps, n, 4)).astype(np.float32)
    try:
        obs, _ = vec.reset(seed=20)
        clock = np.zeros(n, int)
        yield obs, clock.copy()
        for step in range(steps):
            obs, *_ = vec.step(actions[step])
            clock += 1
            yield obs, clock.copy()
            if step in RESTARTS:
                mask = np.array(RESTARTS[step])
                obs, _ = vec.reset(seed=[100 + step if m else None for m in mask], options={"reset_mask": mask})
                clock[mask] = 0
                yield obs, clock.copy()
    finally:
        vec.close()


def test_te_after_staggered_partial_resets_is_the_formula_of_each_rows_own_step():
    for obs, clock in _staggered("PVR-BinPicking-TE-v0"):
        expected = np.array([_te_by_hand(int(t)) for t in clock], np.float32)
        np.testing.assert_allclose(obs["te"], expected, atol=1e-6, err_msg=f"clocks {clock}")


def test_flare_after_staggered_partial_resets_is_each_rows_own_window():
    """FLARE over a window of 3 is [z1 - z0, z2 - z1, z2]; after a row's reset its window is its first
    feature repeated, and the other rows' windows carry on."""
    seen: list[list[np.ndarray]] = [[], [], []]  # each row's features since its reset
    checked = 0
    for obs, clock in _staggered("PVR-BinPicking-FLARE-v0"):
        flare = obs["pvr"]
        d = flare.shape[1] // 3
        for i in range(3):
            newest = flare[i, 2 * d :]
            if clock[i] == 0:
                seen[i] = [newest]
            elif len(seen[i]) == clock[i]:
                seen[i].append(newest)
            else:
                continue  # already recorded this step (the yield after a reset of another row)
            z = ([seen[i][0]] * 3 + seen[i])[-3:]
            np.testing.assert_allclose(flare[i, :d], z[1] - z[0], atol=1e-5, err_msg=f"row {i} clock {clock[i]}")
            np.testing.assert_allclose(flare[i, d : 2 * d], z[2] - z[1], atol=1e-5, err_msg=f"row {i}")
            checked += 1
    assert checked >= 3 * 8


def test_bootstrap_of_one_run_is_the_binomial_and_its_interval_is_95_percent():
    """One task, one seed, n Bernoulli episodes with k successes: resampling episodes with replacement
    makes the replicate mean Binomial(n, k/n) / n exactly, so its distribution and the 95% percentile
    interval are known in closed form (scipy), independently of the code."""
    binom = pytest.importorskip("scipy.stats").binom
    from pvr_gym.bench.stats import ScoreTable

    n, k, reps = 100, 50, 20_000
    episodes = np.array([1.0] * k + [0.0] * (n - k))
    table = ScoreTable(["t"], [0], n, {("m", "clean"): episodes[None, None, :]})
    replicates = table._resampled(table.data[("m", "clean")], reps, seed=0)[:, 0, 0]
    for successes in (40, 45, 50, 55, 60):
        assert (replicates <= successes / n).mean() == pytest.approx(binom.cdf(successes, n, k / n), abs=0.01)
    point, lo, hi = table.aggregate("m", "clean", reps=reps)["mean"]
    assert point == 0.5
    # The 2.5% and 97.5% points fall inside the atoms 40 and 60 (cdf(39) = 0.018, cdf(40) = 0.028; cdf(59) =
    # 0.972, cdf(60) = 0.982), so the percentile interval is exactly [0.40, 0.60]; 3.5% would give 0.41.
    assert lo == pytest.approx(binom.ppf(0.025, n, 0.5) / n, abs=0.005)
    assert hi == pytest.approx(binom.ppf(0.975, n, 0.5) / n, abs=0.005)


def test_bootstrap_intervals_agree_with_rliable_with_several_episodes_per_run():
    """rliable's stratified bootstrap resamples runs only; with every episode of a run identical the
    seeds-then-episodes bootstrap must reduce to it, with tight tolerances on 8 episodes per run."""
    rliable_metrics = pytest.importorskip("rliable.metrics")
    rliable_library = pytest.importorskip("rliable.library")
    from pvr_gym.bench.stats import ScoreTable

    rng = np.random.default_rng(11)
    tasks, seeds, episodes = 3, 10, 8
    runs = (rng.random((tasks, seeds)) < 0.5).astype(float)
    table = ScoreTable(
        [f"t{i}" for i in range(tasks)],
        list(range(seeds)),
        episodes,
        {("a", "clean"): np.repeat(runs[..., None], episodes, axis=-1)},
    )
    _, lo, hi = table.aggregate("a", "clean", reps=20_000)["mean"]
    _, ci = rliable_library.get_interval_estimates(
        {"a": runs.T}, lambda s: np.array([rliable_metrics.aggregate_mean(s)]), reps=20_000
    )
    assert lo == pytest.approx(ci["a"][0][0], abs=0.012) and hi == pytest.approx(ci["a"][1][0], abs=0.012)


# Outcomes fixed by hand: global succeeds on even episode seeds in clean scenes and never under texture;
# global+te always succeeds clean and on even seeds under texture.
HAND_RULE = {
    ("global", "clean"): lambda e: e % 2 == 0,
    ("global", "texture"): lambda e: False,
    ("global+te", "clean"): lambda e: True,
    ("global+te", "texture"): lambda e: e % 2 == 0,
}


def _hand_submission() -> dict:
    return smoke_submission(lambda m, c, e: HAND_RULE[(m, c)](e), pvr="hand")


def test_summary_and_board_columns_equal_values_computed_by_hand(tmp_path):
    from pvr_gym.bench import get_suite, summarize
    from pvr_gym.board.rows import board_rows

    suite = get_suite("smoke")
    records = _hand_submission()["records"]
    even = np.mean([e % 2 == 0 for e in suite.episode_seeds(0)])
    summary = summarize(records)
    assert summary["drops"]["global"]["texture"][0] == pytest.approx(even - 0.0)
    assert summary["drops"]["global+te"]["texture"][0] == pytest.approx(1.0 - even)
    (clean_diff,) = [d for d in summary["differences"] if d["condition"] == "clean"]
    assert (clean_diff["a"], clean_diff["b"]) == ("global", "global+te")
    assert clean_diff["mean_diff"][0] == pytest.approx(even - 1.0)
    data = {
        "pvr": {"name": "hand", "weights_sha256": None},
        "suite": {"name": "smoke", "version": suite.version},
        "machine": {"device": "cpu"},
        "records": records,
    }
    (row,) = board_rows([(tmp_path / "hand.json", data)])
    assert row["clean"][0] == pytest.approx(1.0)  # the TE method's
    assert row["perturbed"][0] == pytest.approx(even)
    assert row["drop"][0] == pytest.approx(1.0 - even)
    assert row["te_gain"][0] == pytest.approx(1.0 - even)  # global+te minus global, clean


@pytest.mark.parametrize(
    "tamper, where",
    [
        (lambda d: d["drops"]["global"]["texture"].__setitem__(0, 0.25), r"at \$\.drops\.global\.texture\[0\]"),
        (lambda d: d["differences"][0]["mean_diff"].__setitem__(0, 0.9), r"at \$\.differences\[0\]"),
        (lambda d: d["differences"][0].__setitem__("a", "global+te"), r"at \$\.differences\[0\]\.a"),
        (
            lambda d: d["factors"]["texture"]["methods"]["global+te"]["mean"].__setitem__(0, 0.9),
            r"at \$\.factors\.texture",
        ),
    ],
)
def test_tampered_drops_differences_and_factors_are_refused(tmp_path, tamper, where):
    import json
    import re

    from pvr_gym.board import leaderboard

    data = _hand_submission()
    path = tmp_path / "sub.json"
    path.write_text(json.dumps(data))
    assert leaderboard.validate(path) == []
    tamper(data)
    path.write_text(json.dumps(data))
    problems = leaderboard.validate(path)
    assert any(re.search(where, p) for p in problems), problems


def test_results_folder_reads_each_episode_once_across_its_logs(tmp_path):
    """The same episode in results.jsonl and in a per-job log (a local resume of a distributed run, or a
    job retried) is one record; a torn last line is skipped."""
    import json

    from pvr_gym.bench.jobs import all_records

    rec = {"task": "T", "method": "m", "seed": 0, "condition": "clean", "success": True, "steps": 9}
    (tmp_path / "jobs").mkdir()
    (tmp_path / "results.jsonl").write_text(
        "".join(json.dumps({**rec, "episode_seed": e}) + "\n" for e in (0, 1)) + '{"task": "T", "meth'
    )
    (tmp_path / "jobs" / "T-m-s0.jsonl").write_text(
        "".join(json.dumps({**rec, "episode_seed": e}) + "\n" for e in (1, 2))
    )
    assert sorted(r["episode_seed"] for r in all_records(tmp_path)) == [0, 1, 2]


def test_paired_intervals_resample_each_replicate_not_the_pooled_point():
    """Differences, retained shares and P(A > B) are computed per bootstrap replicate: on data with a real
    spread their intervals have width and hold the point; a statistic taken over all replicates at once
    would collapse the interval onto one value."""
    from pvr_gym.bench.stats import ScoreTable

    rng = np.random.default_rng(5)
    shape = (2, 4, 12)
    a = (rng.random(shape) < 0.6).astype(float)
    b = (rng.random(shape) < 0.3).astype(float)
    table = ScoreTable(["t0", "t1"], [0, 1, 2, 3], 12, {("a", "clean"): a, ("a", "texture"): b, ("b", "clean"): b})
    d = table.difference(("a", "clean"), ("b", "clean"), reps=2000)
    for est, lo, hi in (d["mean_diff"], d["prob_improvement"], table.retained("a", "texture", reps=2000)):
        assert lo < est < hi and hi - lo > 0.05
    assert d["mean_diff"][0] == pytest.approx(a.mean() - b.mean())
    # Paired: both sides share every replicate's draw, so a PVR or method against an exact copy of itself
    # differs by exactly 0 in every replicate (independent or pooled resampling would give a wide interval).
    table.data[("copy", "clean")] = a.copy()
    assert table.difference(("a", "clean"), ("copy", "clean"), reps=2000)["mean_diff"] == (0.0, 0.0, 0.0)
