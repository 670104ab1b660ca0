"""An episode's actions do not depend on the evaluation schedule (which episodes share its steps).

The verifier reruns a sample of a submission's episodes on fewer sub-envs than the submission used, and
an interrupted benchmark resumes with a shorter queue; both rely on this. CPU matrix kernels round
differently at different batch sizes, so without fixed-size policy calls a start's outcome could
flip with the schedule (it did: a robustness episode went from failure at 175 steps to success at 100).
"""

from __future__ import annotations

import numpy as np
import torch

from pvr_gym.baselines import POLICY_BATCH, evaluate, predict_rows
from pvr_gym.pvr_env.config import PVREnvConfig

from conftest import FAST


def _mlp() -> torch.nn.Module:
    torch.manual_seed(0)  # the widths of the suites' BC policies: features + TE + proprio -> 256 -> 256 -> 4
    return torch.nn.Sequential(
        torch.nn.Linear(1292, 256), torch.nn.Tanh(), torch.nn.Linear(256, 256), torch.nn.Linear(256, 4)
    )


def test_each_rows_output_is_bitwise_independent_of_the_batch_it_came_in():
    mlp = _mlp()
    x = np.random.default_rng(0).standard_normal((7, 1292)).astype(np.float32)

    def f(rows):
        with torch.no_grad():
            return mlp(torch.from_numpy(rows)).numpy()

    full = predict_rows(f, x)
    assert full.shape == (7, 4)
    for n in range(1, 7):
        np.testing.assert_array_equal(predict_rows(f, x[:n]), full[:n])
    d = {"a": x, "b": x[:, :3]}
    out = predict_rows(lambda o: o["a"][:, :2] + o["b"][:, :2], d)
    np.testing.assert_array_equal(out, x[:, :2] * 2)


class _BatchRecorder:
    """A stateless policy that notes the batch size of every call."""

    def __init__(self):
        self.sizes: list[int] = []

    def predict(self, obs, deterministic=True):
        self.sizes.append(len(obs["proprio"]))
        return np.tanh(np.sin(7 * obs["proprio"])), None


def test_the_evaluator_calls_a_stateless_policy_on_fixed_size_batches(encoder):
    cfg = PVREnvConfig.from_kwargs(task="DrawerOpen", temporal="te", horizon=5, image_size=64, **FAST)
    policy = _BatchRecorder()
    few, _ = evaluate(policy, cfg, [4, 9], num_envs=2)
    assert policy.sizes and set(policy.sizes) == {POLICY_BATCH}
    many, _ = evaluate(_BatchRecorder(), cfg, [1, 4, 6, 9, 11], num_envs=4)
    assert [(r.success, r.steps) for r in few] == [(r.success, r.steps) for r in many if r.episode_seed in (4, 9)]
