"""The corruption factor: ImageNet-C's corruptions as the maintained package computes them, seeded per
episode, replayable, on the frame only."""

import sys
import types

import numpy as np
import pytest

from pvr_gym.envs import MetaWorldPixelEnv
from pvr_gym.envs.corruptions import ALPHA_SEVERITY, EVAL_KINDS, KINDS, TRAIN_KINDS, corrupt

FAST = {"render_profile": "fast"}


@pytest.fixture(scope="module")
def imagecorruptions():
    """``imagecorruptions`` 1.1.2 (scripts/setup.sh installs it without its opencv-python pin), made to
    import on numpy 2 / SciPy >= 1.14 and run on scikit-image >= 0.19: the shims touch names only."""
    import scipy.ndimage

    patched = not hasattr(np, "float_")
    if patched:
        np.float_ = np.float64
    sys.modules.setdefault("scipy.ndimage.interpolation", scipy.ndimage)
    stubbed = False
    try:
        import pkg_resources  # noqa: F401
    except ImportError:
        stub = types.ModuleType("pkg_resources")
        stub.resource_filename = lambda *a: ""
        sys.modules["pkg_resources"] = stub
        stubbed = True
    ic = pytest.importorskip("imagecorruptions", reason="installed by scripts/setup.sh (--no-deps)")
    import imagecorruptions.corruptions as icc
    import skimage.filters

    icc.gaussian = lambda img, sigma, multichannel=None: skimage.filters.gaussian(img, sigma=sigma, channel_axis=-1)
    yield ic
    if patched:
        del np.float_
    if stubbed:  # a stub left behind breaks pytest's own `monkeypatch.syspath_prepend` in later tests
        sys.modules.pop("pkg_resources", None)


@pytest.fixture(scope="module")
def frame():
    env = MetaWorldPixelEnv("BinPicking", **FAST)
    image = env.reset(seed=0)[0]["image"]
    env.close()
    return image


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_is_imagecorruptions_bit_for_bit_on_the_same_seed(imagecorruptions, frame, kind):
    for severity in (1, 3, 5):
        np.random.seed(11)
        reference = imagecorruptions.corrupt(frame, severity=severity, corruption_name=kind)
        ours = corrupt(frame, kind, severity, np.random.RandomState(11))
        np.testing.assert_array_equal(ours, reference, err_msg=f"{kind} {severity}")


def test_severity_orders_the_damage(frame):
    # Mean absolute change grows with severity for the kinds whose severities scale one knob.
    for kind in ("gaussian_noise", "shot_noise", "defocus_blur", "jpeg_compression", "brightness", "contrast"):
        change = [
            np.abs(corrupt(frame, kind, s, np.random.RandomState(0)).astype(int) - frame).mean() for s in (1, 3, 5)
        ]
        assert change[0] < change[1] < change[2], (kind, change)


def test_the_factor_is_seeded_per_episode_split_and_replayable():
    env = MetaWorldPixelEnv("BinPicking", perturbation="corruption", level="3", **FAST)
    clean = MetaWorldPixelEnv("BinPicking", **FAST)
    kinds = set()
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        values = info["perturbation"]["values"]["corruption"]
        kinds.add(values["kind"])
        assert values["imagenet_c_severity"] == 5 and values["kind"] in EVAL_KINDS
        assert values["alpha"] == ALPHA_SEVERITY[values["kind"]][2]
        assert not np.array_equal(obs["image"], clean.reset(seed=seed)[0]["image"])
    assert len(kinds) >= 4
    # Same seed, same frames: the reset frame and a stepped one (noise is drawn anew per step, replayably).
    env.reset(seed=3)
    first = [env.step(np.zeros(4, np.float32))[0]["image"] for _ in range(2)]
    env.reset(seed=3)
    again = [env.step(np.zeros(4, np.float32))[0]["image"] for _ in range(2)]
    np.testing.assert_array_equal(first, again)
    noisy = MetaWorldPixelEnv("BinPicking", perturbation="corruption:gaussian_noise", level="2", **FAST)
    noisy.reset(seed=0)
    a, b = (noisy.step(np.zeros(4, np.float32))[0]["image"] for _ in range(2))
    assert not np.array_equal(a, b)  # sensor noise differs frame to frame
    train = MetaWorldPixelEnv("BinPicking", perturbation="corruption", split="train", **FAST)
    assert {train.reset(seed=s)[1]["perturbation"]["values"]["corruption"]["kind"] for s in range(12)} <= set(
        TRAIN_KINDS
    )
    for e in (env, clean, noisy, train):
        e.close()


def test_named_points_are_imagenet_c_and_the_scale_is_calibrated():
    from pvr_gym.envs.perturbations import PerturbationSet

    for level, imagenet_c in (("easy", 1), ("medium", 3), ("hard", 5)):
        v = PerturbationSet("corruption", level=level).sample(0)["corruption"]
        assert (v["imagenet_c_severity"], v["alpha"]) == (imagenet_c, 1.0)
    for kind, alphas in ALPHA_SEVERITY.items():
        assert list(alphas) == sorted(alphas) and 0 < alphas[0] and alphas[-1] <= 1, kind


def test_corruption_env_id_and_bad_kinds():
    import gymnasium as gym

    env = gym.make("PVR-BinPicking-TE-Corruption-v0", level="5", **FAST)
    _, info = env.reset(seed=0)
    assert info["perturbation"]["names"] == ["corruption"] and info["perturbation"]["level"] == "5"
    env.close()
    with pytest.raises(ValueError, match="unknown corruption kind 'rain'; valid: gaussian_noise, shot_noise"):
        MetaWorldPixelEnv("BinPicking", perturbation="corruption:rain")
    with pytest.raises(ValueError, match="'corruption:<kind>' fixes the corruption's kind"):
        MetaWorldPixelEnv("BinPicking", perturbation="texture:wood")
    with pytest.raises(ValueError, match="severity must be 1..5"):
        corrupt(np.zeros((32, 32, 3), np.uint8), "fog", 6, np.random.RandomState(0))
