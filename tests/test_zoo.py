"""Every PVR of the paper loads from a small random checkpoint in its upstream format and layout,
through the real loading code, with strict keys -- and computes what the original network computes."""

import re

import numpy as np
import pytest
import timm
import torch

from pvr_gym import encoders
from pvr_gym.encoders import WeightsChecksumError
from pvr_gym.encoders.zoo import RN50_SPECS, VIT_SPECS

SMALL_VIT = {"depth": 2, "embed_dim": 64, "num_heads": 2}
SMALL_RN = {"layers": [1, 1, 1, 1]}
IMAGES = np.random.default_rng(0).integers(0, 255, (2, 224, 224, 3), dtype=np.uint8)


# --- converting timm state dicts into the upstream layouts (written independently of the loaders) ---


def _openai_clip(sd):
    out = {}
    for k, v in sd.items():
        if k == "cls_token":
            out["visual.class_embedding"] = v[0, 0]
            continue
        if k == "pos_embed":
            out["visual.positional_embedding"] = v[0]
            continue
        if k == "head.weight":
            out["visual.proj"] = v.t()
            continue
        if k == "head.bias":
            continue
        k = k.replace("patch_embed.proj", "conv1").replace("norm_pre", "ln_pre")
        k = re.sub(r"^norm\.", "ln_post.", k)
        if k.startswith("blocks."):
            k = "transformer.res" + re.sub(r"\.norm(\d)\.", r".ln_\1.", k)
        k = k.replace("attn.qkv.", "attn.in_proj_")
        k = k.replace("attn.proj", "attn.out_proj").replace("mlp.fc1", "mlp.c_fc").replace("mlp.fc2", "mlp.c_proj")
        out["visual." + k] = v
    out["token_embedding.weight"] = torch.zeros(10, 8)  # the text tower, which must be ignored
    out["transformer.resblocks.0.ln_1.weight"] = torch.ones(8)
    return out


def _mmcv(sd):
    out = {}
    for k, v in sd.items():
        k = re.sub(r"^conv1\.", "conv1.conv.", k)
        k = re.sub(r"^bn1\.", "conv1.bn.", k)
        k = re.sub(r"(layer\d\.\d+)\.conv(\d)\.", r"\1.conv\2.conv.", k)
        k = re.sub(r"(layer\d\.\d+)\.bn(\d)\.", r"\1.conv\2.bn.", k)
        k = k.replace("downsample.0.", "downsample.conv.").replace("downsample.1.", "downsample.bn.")
        out["backbone." + k] = v
    out["cls_head.fc_cls.weight"] = torch.zeros(400, 8)
    return {"meta": {"mmcv_version": "1.3"}, "state_dict": out}


def _prefixed(prefix, sd):
    return {prefix + k: v for k, v in sd.items()}


UPSTREAM = {
    "dinov2-vitb14": lambda sd: {**sd, "mask_token": torch.zeros(1, sd["cls_token"].shape[-1])},
    "dino-vitb16": lambda sd: sd,
    "mae-vitb16": lambda sd: {"model": sd},
    "clip-vitb16": _openai_clip,
    "vit-b16": lambda sd: sd,
    "ibot-vitb16": lambda sd: {"state_dict": {**sd, "head.mlp.0.weight": torch.zeros(4, 4)}},
    "vc1-vitb16": lambda sd: {"model": sd, "config": "vc1"},
    "mocov2-rn50": lambda sd: {
        "epoch": 800,
        "arch": "resnet50",
        "state_dict": {
            **_prefixed("module.encoder_q.", sd),
            **_prefixed("module.encoder_k.", sd),
            "module.encoder_q.fc.0.weight": torch.zeros(4, 4),
            "module.queue": torch.zeros(4, 4),
        },
    },
    "swav-rn50": lambda sd: {
        **_prefixed("module.", sd),
        "module.projection_head.0.weight": torch.zeros(4, 4),
        "module.prototypes.weight": torch.zeros(4, 4),
    },
    "densecl-rn50": lambda sd: {"state_dict": sd, "meta": {}},
    "vicregl-rn50": lambda sd: sd,
    "vfs-rn50": _mmcv,
    "r3m-rn50": lambda sd: {"r3m": {**_prefixed("module.convnet.", sd), "module.lang_rew.0.weight": torch.zeros(4)}},
    "vip-rn50": lambda sd: {"vip": _prefixed("module.convnet.", sd)},
}


def _reference(spec, small):
    if spec.family == "vit":
        kwargs = {"img_size": 224, "num_classes": spec.extra.get("num_classes", 0), **small}
    else:
        kwargs = {"num_classes": 1024 if spec.name == "vip-rn50" else 0, **small}
    torch.manual_seed(1)
    return timm.create_model(spec.architecture, pretrained=False, **kwargs).eval()


def _write(spec, payload, path):
    fmt = spec.checkpoint.file_type
    if fmt == "safetensors":
        from safetensors.torch import save_file

        save_file({k: v.contiguous() for k, v in payload.items()}, str(path))
    elif fmt == "jit":
        torch.jit.save(torch.jit.script(_Archive(payload)), str(path))
    else:
        torch.save(payload, path)


class _Archive(torch.nn.Module):
    """A TorchScript archive whose state dict has exactly the given (dotted) keys, like OpenAI's files."""

    def __init__(self, state):
        super().__init__()
        for key, value in state.items():
            *parents, leaf = key.split(".")
            module = self
            for name in parents:
                if not hasattr(module, name):
                    module.add_module(name, torch.nn.Module())
                module = getattr(module, name)
            module.register_buffer(leaf, value.clone())

    def forward(self) -> int:
        return 0


def _expected(spec, ref, x):
    with torch.inference_mode():
        feats = ref.forward_features(x)
        if spec.family == "vit":
            return feats[:, 0], feats[:, ref.num_prefix_tokens :]
        pooled = feats.mean((2, 3))
        return (ref.fc(pooled) if spec.name == "vip-rn50" else pooled), feats.flatten(2).transpose(1, 2)


@pytest.mark.parametrize("spec", VIT_SPECS + RN50_SPECS, ids=lambda s: s.name)
def test_upstream_checkpoint_loads_strictly_and_computes_the_same(spec, tmp_path, pvr_home):
    small = SMALL_VIT if spec.family == "vit" else SMALL_RN
    ref = _reference(spec, small)
    path = tmp_path / spec.weights.filename
    _write(spec, UPSTREAM[spec.name](ref.state_dict()), path)
    needs_override = spec.weights.sha256 is not None or spec.weights.sha256_prefix is not None
    if needs_override:  # a test file cannot have the real file's hash
        with pytest.raises(WeightsChecksumError):
            encoders.load(spec.name, weights=path, arch_kwargs=small)
    enc = encoders.load(spec.name, weights=path, arch_kwargs=small, allow_custom_weights=needs_override)
    assert enc.weights_status == ("custom" if needs_override else "unpinned")
    out = enc(IMAGES)
    want_global, want_tokens = _expected(spec, ref, enc.preprocess(IMAGES))
    torch.testing.assert_close(out.global_, want_global, atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(out.tokens, want_tokens, atol=1e-4, rtol=1e-4)
    n_tokens = {14: 256, 16: 196}[enc.backbone.model.patch_embed.patch_size[0]] if spec.family == "vit" else 49
    assert out.tokens.shape[1] == n_tokens


def test_dinov2_release_grid_is_resampled_to_224():
    spec = encoders.get_spec("dinov2-vitb14")
    ref = timm.create_model(spec.architecture, pretrained=False, img_size=518, num_classes=0, **SMALL_VIT)
    state = UPSTREAM["dinov2-vitb14"](ref.state_dict())
    assert state["pos_embed"].shape[1] == 1 + 37 * 37  # the released layout
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = f"{tmp}/dinov2_vitb14_pretrain.pth"
        torch.save(state, path)
        enc = encoders.load("dinov2-vitb14", weights=path, arch_kwargs=SMALL_VIT)
    assert enc(IMAGES).tokens.shape == (2, 256, 64)


def test_wrong_layout_is_refused_with_the_keys(tmp_path):
    path = tmp_path / "moco_v2_800ep_pretrain.pth.tar"
    torch.save({"state_dict": {"module.encoder_q.conv1.weight": torch.zeros(64, 3, 7, 7)}}, path)
    with pytest.raises(KeyError, match="does not match the architecture: missing"):
        encoders.load("mocov2-rn50", weights=path, arch_kwargs=SMALL_RN)
    torch.save({"state_dict": {"conv1.weight": torch.zeros(1)}}, path)
    with pytest.raises(KeyError, match="module.encoder_q."):
        encoders.load("mocov2-rn50", weights=path, arch_kwargs=SMALL_RN)


def test_every_paper_pvr_is_registered_with_its_paper_name():
    names = {s.paper_name for s in encoders.list() if s.paper_name and s.family != "video"}
    assert {s.paper_name for s in encoders.list() if s.family == "video"} == {"TimeSformer", "VideoMAE", "ViViT"}
    assert names == {
        "DINOv2", "DINOv1", "MAE", "CLIP", "ViT", "iBot", "VC1",
        "MoCov2", "SWAV", "VIP", "DenseCL", "R3M", "VFS", "VICRegL",
    }  # fmt: skip
    for spec in encoders.list():
        if not spec.random_weights:
            assert spec.weights is not None and spec.weights.filename
        assert spec.preprocessing.mean and spec.license


@pytest.mark.parametrize("name, dims", [("random-vits16", (384, 196)), ("random-rn50", (2048, 49))])
def test_random_variants(name, dims):
    enc = encoders.load(name)
    out = enc(IMAGES[:1])
    assert enc.weights_status == "random" and out.global_.shape[1] == dims[0] and out.tokens.shape[1] == dims[1]


def test_import_pins_the_hash_and_then_refuses_a_different_file(tmp_path, pvr_home):
    from pvr_gym.cli import main

    ref = _reference(encoders.get_spec("r3m-rn50"), SMALL_RN)
    good = tmp_path / "original_r3m.pt"
    torch.save(UPSTREAM["r3m-rn50"](ref.state_dict()), good)
    assert main(["pvr", "import", "r3m-rn50", str(good)]) == 0
    cached = pvr_home / "weights" / "r3m-rn50" / "original_r3m.pt"
    assert cached.is_file() and not list(cached.parent.glob("*.partial"))
    assert encoders.load("r3m-rn50", arch_kwargs=SMALL_RN).weights_status == "pinned"
    # A different file at the cached path now fails the pinned hash.
    other = _reference(encoders.get_spec("r3m-rn50"), SMALL_RN)
    torch.nn.init.normal_(other.conv1.weight)
    torch.save(UPSTREAM["r3m-rn50"](other.state_dict()), cached)
    with pytest.raises(WeightsChecksumError, match="pinned locally"):
        encoders.load("r3m-rn50", arch_kwargs=SMALL_RN)


def test_download_verifies_before_it_moves_and_leaves_nothing_half_written(tmp_path, pvr_home):
    import dataclasses

    from pvr_gym.encoders.weights import WeightsNotFoundError, download, sha256_file

    payload = tmp_path / "src.pth"
    torch.save({"x": torch.zeros(3)}, payload)
    good = dataclasses.replace(
        encoders.get_spec("dino-vitb16").weights, urls=(payload.as_uri(),), sha256=sha256_file(payload)
    )
    path, digest, status = download("test-dl", good)
    assert path.is_file() and status == "registered" and digest == good.sha256
    bad = dataclasses.replace(good, sha256="0" * 64, filename="bad.pth")
    with pytest.raises(WeightsNotFoundError, match="have sha256"):
        download("test-dl", bad)
    left = sorted(p.name for p in (pvr_home / "weights" / "test-dl").iterdir())
    assert "bad.pth" not in left and not [n for n in left if n.endswith(".partial")]


def test_missing_weights_message_names_where_to_get_them(pvr_home):
    from pvr_gym.encoders.weights import WeightsNotFoundError

    with pytest.raises(WeightsNotFoundError) as err:
        encoders.load("r3m-rn50")
    msg = str(err.value)
    assert "original_r3m.pt" in msg and "facebookresearch/r3m" in msg and "pvr-gym pvr import r3m-rn50" in msg


def test_pvr_bench_compares_wrapper_with_plain_forward():
    from pvr_gym.encoders.bench import bench, format_rows

    rows = bench("efficientnet-lite0", batches=(1, 2), dtypes=("fp32",), seconds=0.2)
    assert [r.batch for r in rows] == [1, 2] and all(r.plain_ips > 0 and r.wrapper_ips > 0 for r in rows)
    assert "wrapper overhead" in format_rows(rows)
