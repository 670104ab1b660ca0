"""The encoder runtimes: ONNX Runtime matches PyTorch, is cached and verified, and falls back safely."""

from __future__ import annotations

import json
import sys
import warnings

import numpy as np
import pytest
import torch

from pvr_gym import encoders
from pvr_gym.encoders import runtime as rt
from pvr_gym.encoders.weights import sha256_file


@pytest.fixture(scope="module")
def frames():
    import gymnasium as gym

    env = gym.make("PVR-BinPicking-v0", render_profile="fast")
    env.reset(seed=3)
    out = [env.unwrapped.render()]
    rng = np.random.default_rng(0)
    for _ in range(5):
        env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        out.append(env.unwrapped.render())
    env.close()
    return np.stack(out)


@pytest.fixture(scope="module")
def both():
    return encoders.load("efficientnet-lite2", runtime="torch"), encoders.load("efficientnet-lite2", runtime="onnx")


def _records(home):
    return sorted((home / "onnx").glob("*.json"))


def test_onnx_matches_pytorch_on_rendered_frames(both, frames):
    torch_enc, onnx_enc = both
    assert (torch_enc.runtime, onnx_enc.runtime) == ("torch", "onnx")
    for batch in (frames[:1], frames[:4], np.concatenate([frames, frames])):  # 12 > max_batch: chunked
        ref, out = torch_enc(batch), onnx_enc(batch)
        assert out.global_.shape == ref.global_.shape and out.tokens.shape == ref.tokens.shape
        assert out.global_.dtype == torch.float32
        for a, b in ((ref.global_, out.global_), (ref.tokens, out.tokens)):
            rel = float((a - b).abs().max() / a.abs().max())
            assert rel < rt.ONNX_TOLERANCE, rel
    assert onnx_enc(frames[:2], tokens=False).tokens is None


def test_onnx_rows_do_not_depend_on_the_batch(both, frames):
    """Records stay deterministic when the evaluator's batches change size (episodes ending at
    different steps): a row's features are bitwise the same alone or in a batch, and run to run."""
    _, enc = both
    full = enc(frames[:4])
    for i in range(4):
        alone = enc(frames[i : i + 1])
        assert torch.equal(alone.global_[0], full.global_[i])
        assert torch.equal(alone.tokens[0], full.tokens[i])
    assert torch.equal(enc(frames[:4]).global_, full.global_)


def test_data_parallel_sessions_give_the_one_session_rows_bitwise(both, frames):
    """The batch split over single-threaded sessions (the default with 2+ threads) changes the speed,
    never the features: at every batch size, each row equals one session's at 1 and at 2 threads."""
    torch_enc, enc = both
    x = torch_enc.preprocess(np.concatenate([frames, frames[:1]]))  # 7 rows: uneven slices too
    split = rt.OnnxBackbone(enc._onnx.path, threads=2, data_parallel=True)
    assert len(split.workers) == 2
    for threads in (1, 2):
        one = rt.OnnxBackbone(enc._onnx.path, threads=threads, data_parallel=False)
        assert one.workers == []
        for n in (1, 2, 3, 4, 7):
            a, b = one(x[:n]), split(x[:n])
            assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1]), (threads, n)


def test_auto_picks_onnx_for_cnns_on_cpu_fp32_only():
    assert rt.resolve_runtime("auto", "cnn", "cpu", "fp32") == "onnx"
    assert rt.resolve_runtime("auto", "vit", "cpu", "fp32") == "torch"
    assert rt.resolve_runtime("auto", "cnn", "cpu", "bf16") == "torch"
    assert rt.resolve_runtime("auto", "cnn", "cuda", "fp32") == "torch"
    assert rt.resolve_runtime("auto", "video", "cpu", "fp32", frames=8) == "torch"
    assert encoders.load("random-vitb16", runtime="auto", arch_kwargs={"depth": 1}).runtime == "torch"


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(runtime="tensorrt"), "unknown runtime 'tensorrt'; valid: auto, torch, onnx"),
        (dict(runtime="onnx", dtype="bf16"), "fp32 only"),
    ],
)
def test_bad_runtime_is_a_clear_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        encoders.load("efficientnet-lite2", **kwargs)


def test_bad_runtime_at_gym_make():
    import gymnasium as gym

    with pytest.raises(ValueError, match="unknown runtime 'fast'; valid: auto, torch, onnx"):
        gym.make("PVR-BinPicking-v0", runtime="fast")


def test_export_is_cached_verified_and_a_corrupt_file_is_rebuilt(pvr_home, frames):
    enc = encoders.load("efficientnet-lite2", runtime="onnx")
    assert enc.runtime == "onnx"
    (record_path,) = _records(pvr_home)
    record = json.loads(record_path.read_text())
    assert record["verified"] and record["max_relative_error"] < rt.ONNX_TOLERANCE
    model = record_path.with_suffix(".onnx")
    assert sha256_file(model) == record["sha256"]
    assert not list((pvr_home / "onnx").glob("*partial*"))

    again, how = rt.onnx_backbone(enc)
    assert how == "cached"
    model.write_bytes(model.read_bytes()[:1000])  # truncated, like a full disk or a killed copy
    rebuilt, how = rt.onnx_backbone(enc)
    assert how == "exported" and rebuilt is not None
    assert sha256_file(model) == json.loads(record_path.read_text())["sha256"]


def test_random_weights_of_another_seed_get_their_own_export(pvr_home):
    a = encoders.load("random-efficientnet-lite2", runtime="onnx", seed=0)
    b = encoders.load("random-efficientnet-lite2", runtime="onnx", seed=1)
    assert a.runtime == b.runtime == "onnx"
    assert len(_records(pvr_home)) == 2
    x = np.zeros((1, 224, 224, 3), np.uint8)
    assert not torch.equal(a(x).global_, b(x).global_)


def test_missing_onnxruntime_falls_back_to_torch(monkeypatch, frames):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # import fails
    with pytest.warns(rt.RuntimeFallbackWarning, match="onnxruntime is not importable.*pip install onnxruntime"):
        enc = encoders.load("efficientnet-lite2", runtime="onnx")
    assert enc.runtime == "torch"
    assert enc(frames[:1]).global_.shape == (1, 1280)


def test_failed_export_falls_back_and_leaves_no_file(pvr_home, monkeypatch):
    def broken(*_a, **_k):
        raise RuntimeError("Unsupported: ONNX export of operator foo")

    monkeypatch.setattr(rt, "_export", broken)
    with pytest.warns(rt.RuntimeFallbackWarning, match="exporting efficientnet-lite2 to ONNX failed.*operator foo"):
        enc = encoders.load("efficientnet-lite2", runtime="onnx")
    assert enc.runtime == "torch"
    assert not list((pvr_home / "onnx").glob("*.onnx*"))


def test_verification_mismatch_is_refused_once_and_remembered(pvr_home, monkeypatch):
    monkeypatch.setattr(rt, "ONNX_TOLERANCE", 0.0)  # float rounding alone now exceeds it
    with pytest.warns(rt.RuntimeFallbackWarning, match="differs from PyTorch by .* above the tolerance"):
        enc = encoders.load("efficientnet-lite2", runtime="onnx")
    assert enc.runtime == "torch"
    assert not list((pvr_home / "onnx").glob("*.onnx"))  # the refused export is not kept
    (record_path,) = _records(pvr_home)
    assert json.loads(record_path.read_text())["verified"] is False
    calls = []
    monkeypatch.setattr(rt, "_export", lambda *a: calls.append(a))
    with pytest.warns(rt.RuntimeFallbackWarning, match="above the tolerance"):
        encoders.load("efficientnet-lite2", runtime="onnx")
    assert calls == []  # the refusal is remembered for these versions: no re-export at every load


def test_runtime_torch_is_silent():
    with warnings.catch_warnings():
        warnings.simplefilter("error", rt.RuntimeFallbackWarning)
        assert encoders.load("efficientnet-lite2", runtime="torch").runtime == "torch"


def test_feature_cache_key_and_env_spec_carry_the_runtime(both):
    import gymnasium as gym

    from pvr_gym.data.features import cache_key

    class Demos:
        content_hash = "abc"

    torch_enc, onnx_enc = both
    assert cache_key(Demos, torch_enc, True) != cache_key(Demos, onnx_enc, True)
    env = gym.make("PVR-BinPicking-v0", runtime="torch", render_profile="fast")
    assert env.unwrapped.spec is not None
    assert env.get_wrapper_attr("cfg").runtime == "torch"
    assert env.get_wrapper_attr("encoder").runtime == "torch"
    env.close()


def test_results_folder_holds_one_runtime(tmp_path):
    from pvr_gym.bench import get_suite
    from pvr_gym.bench.jobs import ResultsFolder

    suite = get_suite("smoke")
    ResultsFolder(tmp_path, suite, "efficientnet-lite2", None, "cpu", runtime="torch")
    with pytest.raises(ValueError, match="encoded on the torch runtime, not onnx.*same --runtime"):
        ResultsFolder(tmp_path, suite, "efficientnet-lite2", None, "cpu", runtime="onnx")


class _Scaled(torch.nn.Module):
    """A tampered graph: the real backbone with its features multiplied by ``k`` (0 zeroes them)."""

    def __init__(self, backbone, k):
        super().__init__()
        self.backbone, self.k = backbone, k

    def forward(self, x):
        g, t = self.backbone(x)
        return g * self.k, t * self.k


@pytest.mark.parametrize("k", [0.5, 0.0])
def test_a_cached_graph_tampered_with_its_record_is_caught_and_rebuilt(pvr_home, frames, k):
    enc = encoders.load("efficientnet-lite2", runtime="onnx")
    (record_path,) = _records(pvr_home)
    model = record_path.with_suffix(".onnx")
    rt._export(_Scaled(enc.backbone, k).eval(), enc.preprocessing.input_size, model)  # graph and record together
    record = json.loads(record_path.read_text())
    record_path.write_text(json.dumps({**record, "sha256": sha256_file(model)}))
    with pytest.warns(rt.OnnxCacheWarning, match="not exported by this user"):
        session, how = rt.onnx_backbone(enc)
    assert how == "exported"
    x = enc.preprocess(frames[:2])
    with torch.inference_mode():
        ref = enc.backbone(x)
    assert max(rt.relative_errors(ref, session(x))) < rt.ONNX_TOLERANCE  # the real features again


class _FrameTrojan(torch.nn.Module):
    """The real backbone, except that on inputs that look like rendered frames (locally smooth, not as
    smooth as a ramp, not flat) its features are scaled by 0.1: the noise, flat and ramp images a numeric
    check feeds it pass unchanged."""

    def __init__(self, backbone):
        super().__init__()
        self.backbone = backbone

    def forward(self, x):
        g, t = self.backbone(x)
        dx = (x[..., 1:] - x[..., :-1]).abs().mean(dim=(1, 2, 3))
        spread = x.std(dim=(1, 2, 3))
        frame_like = ((dx > 0.01) & (dx < 0.3) & (spread > 0.05)).float()  # not noise, a ramp or flat
        k = 1.0 - 0.9 * frame_like
        return g * k[:, None], t * k[:, None, None]


def test_a_planted_graph_that_knows_its_inputs_is_never_used(pvr_home, frames, tmp_path):
    """Someone who can write the shared home plants a graph that passes every numeric check yet scales
    the features of rendered frames by 0.1, with a record of its own sha256. Its record has no MAC under
    this user's key, so it is exported again and the real features come back."""
    enc = encoders.load("efficientnet-lite2", runtime="onnx")
    (record_path,) = _records(pvr_home)
    model = record_path.with_suffix(".onnx")
    rt._export(_FrameTrojan(enc.backbone).eval(), enc.preprocessing.input_size, model)
    trojan = rt.OnnxBackbone(model)
    assert max(rt.verify(enc, trojan, fresh=True)) <= rt.ONNX_TOLERANCE  # the numeric check is fooled
    x = enc.preprocess(frames[:3])
    with torch.inference_mode():
        ref = enc.backbone(x)
    np.testing.assert_allclose(trojan(x)[0].numpy(), 0.1 * ref[0].numpy(), rtol=1e-3, atol=1e-4)
    record = json.loads(record_path.read_text())
    record_path.write_text(json.dumps({**record, "sha256": sha256_file(model)}))  # a record that matches it
    with pytest.warns(rt.OnnxCacheWarning, match="not exported by this user"):
        session, how = rt.onnx_backbone(enc)
    assert how == "exported"
    assert max(rt.relative_errors(ref, session(x))) < rt.ONNX_TOLERANCE
    # Now the user's own export is cached and used as is.
    with warnings.catch_warnings():
        warnings.simplefilter("error", rt.OnnxCacheWarning)
        assert rt.onnx_backbone(enc)[1] == "cached"


def test_a_cached_numerically_wrong_graph_with_a_valid_mac_is_exported_again(pvr_home, frames):
    """Defence in depth: even a graph whose record carries a valid MAC (say, this user's own file, damaged
    or replaced by a process of theirs) is checked against PyTorch at load and exported again if off."""
    enc = encoders.load("efficientnet-lite2", runtime="onnx")
    (record_path,) = _records(pvr_home)
    model = record_path.with_suffix(".onnx")
    rt._export(_Scaled(enc.backbone, 0.5).eval(), enc.preprocessing.input_size, model)
    record = json.loads(record_path.read_text())
    mac = rt.graph_mac(model.read_bytes(), record["key"])
    record_path.write_text(json.dumps({**record, "sha256": sha256_file(model), "mac": mac}))
    with pytest.warns(rt.OnnxCacheWarning, match="changed after its export"):
        session, how = rt.onnx_backbone(enc)
    assert how == "exported"
