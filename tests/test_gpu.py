"""What only a GPU machine can check (each test skips without CUDA). ``scripts/device-check.sh`` runs them."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

pytestmark = [
    pytest.mark.gpu,
    pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU"),
]

OPTS = dict(task="BinPicking", render_profile="fast", horizon=6)


def _frames(n: int = 4) -> np.ndarray:
    from pvr_gym.envs.pixel_env import MetaWorldPixelEnv

    env = MetaWorldPixelEnv("BinPicking", render_profile="fast")
    frames = np.stack([env.reset(seed=i)[0]["image"] for i in range(n)])
    env.close()
    return frames


@pytest.mark.parametrize("name", ["efficientnet-lite2", "random-vitb16", "random-rn50"])
@pytest.mark.parametrize("dtype,min_cos", [("fp32", 0.9999), ("bf16", 0.99)])
def test_cuda_features_match_the_cpu_features(name, dtype, min_cos):
    from pvr_gym import encoders

    frames = _frames()
    cpu = encoders.load(name, device="cpu")(frames).global_.numpy()
    gpu = encoders.load(name, device="cuda", dtype=dtype)(frames).global_.cpu().numpy()
    cos = (cpu * gpu).sum(1) / (np.linalg.norm(cpu, axis=1) * np.linalg.norm(gpu, axis=1))
    assert cos.min() > min_cos, (name, dtype, cos)


def test_vector_env_with_a_cuda_encoder_equals_the_single_env():
    import gymnasium as gym

    vec = gym.make_vec("PVR-BinPicking-TE-v0", num_envs=2, device="cuda", render_profile="fast")
    single = gym.make("PVR-BinPicking-TE-v0", device="cuda", render_profile="fast")
    vobs, _ = vec.reset(seed=3)
    sobs, _ = single.reset(seed=4)
    np.testing.assert_allclose(vobs["pvr"][1], sobs["pvr"], atol=1e-3, rtol=1e-3)
    np.testing.assert_array_equal(vobs["te"][1], sobs["te"])
    vec.close()
    single.close()


def test_evaluation_overlaps_on_cuda_and_keeps_the_seed_order():
    from pvr_gym.baselines import evaluate
    from pvr_gym.pvr_env.config import PVREnvConfig
    from pvr_gym.pvr_env.factory import encoder_for
    from pvr_gym.pvr_env.overlap import should_overlap

    cfg = PVREnvConfig.from_kwargs(**OPTS, device="cuda")
    assert should_overlap(encoder_for(cfg), 4)

    class Zero:
        def predict(self, obs, deterministic=True):
            return np.zeros((len(obs["proprio"]), 4), np.float32), None

    records, _ = evaluate(Zero(), cfg, seeds=list(range(6)), num_envs=4)
    assert [r.episode_seed for r in records] == list(range(6)) and all(r.steps == 6 for r in records)


def test_doctor_sees_the_gpu():
    from pvr_gym.perf.doctor import run_checks

    checks = {c.name: c for c in run_checks(render_profiles=("fast",), frames=5, verify_weights=False)}
    assert "cuda:0" in checks and "GiB" in checks["cuda:0"].found
