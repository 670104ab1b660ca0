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
    # The released VC-1 file is the whole MAE: encoder plus decoder and mask token (eai-vc drops them).
    "vc1-vitb16": lambda sd: {
        "model": {
            **sd,
            "mask_token": torch.zeros(1, 1, sd["cls_token"].shape[-1]),
            "decoder_embed.weight": torch.zeros(8, sd["cls_token"].shape[-1]),
            "decoder_pos_embed": torch.zeros(1, 197, 8),
            "decoder_blocks.0.norm1.weight": torch.ones(8),
            "decoder_norm.weight": torch.ones(8),
            "decoder_pred.weight": torch.zeros(768, 8),
        },
        "config": "vc1",
    },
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
    needs_override = spec.weights.hash_status != "trust on first use"
    if needs_override:  # a test file cannot have the real file's hash
        with pytest.raises(WeightsChecksumError):
            encoders.load(spec.name, weights=path, arch_kwargs=small)
    # A TorchScript archive (CLIP) is a program: one not vouched for by its full hash opens only on request.
    jit = spec.checkpoint.file_type == "jit"
    if jit:
        with pytest.raises(encoders.UnsafePickleError, match="TorchScript"):
            encoders.load(spec.name, weights=path, arch_kwargs=small, allow_custom_weights=True)
    enc = encoders.load(
        spec.name, weights=path, arch_kwargs=small, allow_custom_weights=needs_override, allow_unsafe_pickle=jit
    )
    assert enc.weights_status == ("custom" if needs_override else "unpinned")
    out = enc(IMAGES)
    want_global, want_tokens = _expected(spec, ref, enc.preprocess(IMAGES))
    torch.testing.assert_close(out.global_, want_global, atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(out.tokens, want_tokens, atol=1e-4, rtol=1e-4)
    n_tokens = {14: 256, 16: 196}[enc.backbone.model.patch_embed.patch_size[0]] if spec.family == "vit" else 49
    assert out.tokens.shape[1] == n_tokens


def test_dinov2_release_grid_is_resampled_to_224_the_upstream_way(tmp_path):
    spec = encoders.get_spec("dinov2-vitb14")
    ref = timm.create_model(spec.architecture, pretrained=False, img_size=518, num_classes=0, **SMALL_VIT)
    state = UPSTREAM["dinov2-vitb14"](ref.state_dict())
    assert state["pos_embed"].shape[1] == 1 + 37 * 37  # the released layout
    path = tmp_path / "dinov2_vitb14_pretrain.pth"
    torch.save(state, path)
    enc = encoders.load("dinov2-vitb14", weights=path, arch_kwargs=SMALL_VIT, allow_custom_weights=True)
    assert enc(IMAGES).tokens.shape == (2, 256, 64)
    # facebookresearch/dinov2 interpolate_pos_encoding at 224 px: w0 = 224 // 14 + 0.1, bicubic by
    # scale factor w0 / sqrt(N), no antialias.
    grid = state["pos_embed"][:, 1:].reshape(1, 37, 37, 64).permute(0, 3, 1, 2)
    want = torch.nn.functional.interpolate(grid, scale_factor=(16.1 / 37, 16.1 / 37), mode="bicubic")
    want = torch.cat([state["pos_embed"][:, :1], want.permute(0, 2, 3, 1).reshape(1, 256, 64)], dim=1)
    torch.testing.assert_close(enc.backbone.model.pos_embed.detach(), want, atol=1e-6, rtol=0)
    # timm's own resampling (antialiased, by size) gives something else: the choice matters.
    from timm.layers import resample_abs_pos_embed

    timm_way = resample_abs_pos_embed(state["pos_embed"], (16, 16), num_prefix_tokens=1)
    assert not torch.allclose(timm_way, want, atol=1e-4)


def _openai_clip_visual_forward(sd, x, heads):
    """OpenAI's clip/model.py VisionTransformer (ResidualAttentionBlock with QuickGELU), written from
    its source: the reference the timm-built CLIP must reproduce. Returns (ln_post(CLS), ln_post(patches))."""
    ln = torch.nn.functional.layer_norm
    conv = torch.nn.functional.conv2d(x, sd["visual.conv1.weight"], sd.get("visual.conv1.bias"), stride=16)
    b, c = conv.shape[:2]
    h = conv.reshape(b, c, -1).permute(0, 2, 1)
    h = torch.cat([sd["visual.class_embedding"] + torch.zeros(b, 1, c), h], dim=1) + sd["visual.positional_embedding"]
    h = ln(h, (c,), sd["visual.ln_pre.weight"], sd["visual.ln_pre.bias"])
    blocks = sorted({int(k.split(".")[3]) for k in sd if k.startswith("visual.transformer.resblocks.")})
    for i in blocks:
        p = f"visual.transformer.resblocks.{i}."
        y = ln(h, (c,), sd[p + "ln_1.weight"], sd[p + "ln_1.bias"])
        q, k, v = (y @ sd[p + "attn.in_proj_weight"].t() + sd[p + "attn.in_proj_bias"]).chunk(3, dim=-1)
        split = lambda t: t.reshape(b, -1, heads, c // heads).transpose(1, 2)  # noqa: E731
        att = torch.softmax(split(q) @ split(k).transpose(-1, -2) / (c // heads) ** 0.5, dim=-1) @ split(v)
        att = att.transpose(1, 2).reshape(b, -1, c)
        h = h + att @ sd[p + "attn.out_proj.weight"].t() + sd[p + "attn.out_proj.bias"]
        y = ln(h, (c,), sd[p + "ln_2.weight"], sd[p + "ln_2.bias"])
        y = y @ sd[p + "mlp.c_fc.weight"].t() + sd[p + "mlp.c_fc.bias"]
        y = y * torch.sigmoid(1.702 * y)  # QuickGELU
        h = h + y @ sd[p + "mlp.c_proj.weight"].t() + sd[p + "mlp.c_proj.bias"]
    h = ln(h, (c,), sd["visual.ln_post.weight"], sd["visual.ln_post.bias"])
    return h[:, 0], h[:, 1:]


def test_clip_matches_openais_forward_with_quickgelu(tmp_path):
    from timm.layers import QuickGELU

    torch.manual_seed(3)
    ref = timm.create_model("vit_base_patch16_clip_quickgelu_224", num_classes=512, **SMALL_VIT)
    for p in ref.parameters():  # big enough activations that GELU and QuickGELU differ visibly
        torch.nn.init.normal_(p, std=0.2)
    sd = _openai_clip(ref.state_dict())
    path = tmp_path / "ViT-B-16.pt"
    _write(encoders.get_spec("clip-vitb16"), sd, path)
    enc = encoders.load(
        "clip-vitb16", weights=path, arch_kwargs=SMALL_VIT, allow_custom_weights=True, allow_unsafe_pickle=True
    )  # a TorchScript archive the test made: opened on request only
    acts = {type(m.mlp.act) for m in enc.backbone.model.blocks}
    assert acts == {QuickGELU}
    x = enc.preprocess(IMAGES)
    want_global, want_tokens = _openai_clip_visual_forward(sd, x, heads=SMALL_VIT["num_heads"])
    out = enc(IMAGES)
    torch.testing.assert_close(out.global_, want_global, atol=1e-3, rtol=1e-3)
    torch.testing.assert_close(out.tokens, want_tokens, atol=1e-3, rtol=1e-3)


def test_published_hashes_are_registered():
    want = {
        "dinov2-vitb14": ("0b8b82f85de91b424aded121c7e1dcc2b7bc6d0adeea651bf73a13307fad8c73", 346_378_731),
        "dino-vitb16": ("bf34ad0f424b9029b593e8dc3ed553bf26e88bcba0d32bf3e62a6209cb64c85e", 343_242_485),
        "mae-vitb16": ("aec5f0b68e5f3193a00b07bc65a37440db549c15b36b8bea242606cc40c4bc5d", 343_249_461),
        "vivit-b16": ("160c79526e796d6101c4d9d0fe4000e26a6098a4d8e97f4cb8935fa6deb060d0", None),
        "clip-vitb16": ("5806e77cd80f8b59890b7e101eabd078d9fb84e6937f9e85e4ecb61988df416f", None),
        "vit-b16": ("32aa17d6e17b43500f531d5f6dc9bc93e56ed8841b8a75682e1bb295d722405b", None),
        "timesformer-b16": ("bdb264469ffc423fb86c78932268a290bfbd69bd768b7ce8595c047a2dc54089", None),
    }
    for name, (sha, size) in want.items():
        w = encoders.get_spec(name).weights
        assert (w.sha256, w.size) == (sha, size), name
        assert w.hash_status == "registered"
    # No source found for 0.1's VideoMAE hash (it matches a .pth release elsewhere): pinned on first use.
    assert encoders.get_spec("videomae-b16").weights.hash_status == "trust on first use"
    densecl = encoders.get_spec("densecl-rn50").weights
    assert densecl.hf_repo == "xinlongwang/DenseCL" and densecl.filename == "densecl_r50_imagenet_200ep.pth"
    moco = encoders.get_spec("mocov2-rn50").weights
    assert moco.md5_prefix == "a04e12f8" and moco.hash_status == "prefix"
    assert encoders.get_spec("vfs-rn50").weights.sha256_prefix == "d7ce3ad0"
    urls = {n: encoders.get_spec(n).weights.urls for n in ("vip-rn50", "vfs-rn50", "r3m-rn50")}
    assert urls["vip-rn50"] == ("https://pytorch.s3.amazonaws.com/models/rl/vip/model.pt",)
    assert urls["r3m-rn50"] == ("https://pytorch.s3.amazonaws.com/models/rl/r3m/r3m_50.pt",)
    assert urls["vfs-rn50"][0].endswith("/v0.1-rc1/r50_nc_sgd_cos_100e_r5_1xNx2_k400-d7ce3ad0.pth")


def test_a_truncated_file_fails_the_size_check_before_hashing(tmp_path):
    path = tmp_path / "dino_vitbase16_pretrain.pth"
    path.write_bytes(b"\0" * 1000)
    with pytest.raises(WeightsChecksumError, match="1,000 bytes, but the upstream file is 343,242,485 bytes"):
        encoders.load("dino-vitb16", weights=path)


def test_md5_prefix_is_checked(tmp_path):
    import dataclasses
    import hashlib

    from pvr_gym.encoders.weights import check

    path = tmp_path / "moco.pth.tar"
    path.write_bytes(b"some bytes")
    source = dataclasses.replace(
        encoders.get_spec("mocov2-rn50").weights, md5_prefix=hashlib.md5(b"some bytes").hexdigest()[:8]
    )
    assert check(path, source, "mocov2-rn50")[1] == "prefix"
    with pytest.raises(WeightsChecksumError, match="md5 prefix a04e12f8"):
        check(path, encoders.get_spec("mocov2-rn50").weights, "mocov2-rn50")


class _Payload:
    """A pickle that runs code when loaded: what an unverified checkpoint may carry."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        import pathlib

        return (pathlib.Path.touch, (pathlib.Path(self.marker),))


def test_an_unverified_pickle_is_never_unpickled(tmp_path, pvr_home):
    from pvr_gym.encoders import UnsafePickleError

    marker = tmp_path / "payload-ran"
    ref = _reference(encoders.get_spec("r3m-rn50"), SMALL_RN)
    path = tmp_path / "original_r3m.pt"
    torch.save({**UPSTREAM["r3m-rn50"](ref.state_dict()), "hook": _Payload(str(marker))}, path)
    with pytest.raises(UnsafePickleError, match="allow_unsafe_pickle"):
        encoders.load("r3m-rn50", weights=path, arch_kwargs=SMALL_RN)
    assert not marker.exists()
    # Import refuses it too (and caches / pins nothing) ...
    with pytest.raises(encoders.WeightsLayoutError, match="pickled Python objects"):
        encoders.import_weights("r3m-rn50", path, arch_kwargs=SMALL_RN)
    assert not marker.exists() and not (pvr_home / "weights" / "r3m-rn50").exists()
    # ... and only the explicit, named opt-in unpickles it.
    encoders.load("r3m-rn50", weights=path, arch_kwargs=SMALL_RN, allow_unsafe_pickle=True)
    assert marker.exists()


def test_a_pinned_old_style_checkpoint_loads_without_the_opt_in(tmp_path, pvr_home):
    import argparse

    ref = _reference(encoders.get_spec("r3m-rn50"), SMALL_RN)
    path = tmp_path / "original_r3m.pt"
    torch.save({**UPSTREAM["r3m-rn50"](ref.state_dict()), "args": argparse.Namespace(lr=1e-4)}, path)
    _, _, status = encoders.import_weights("r3m-rn50", path, arch_kwargs=SMALL_RN, allow_unsafe_pickle=True)
    assert status == "pinned"
    enc = encoders.load("r3m-rn50", arch_kwargs=SMALL_RN)  # verified by its pin: full unpickling is allowed
    assert enc.weights_status == "pinned"


def test_import_refuses_what_is_not_the_pvrs_checkpoint(tmp_path, pvr_home):
    from pvr_gym.cli import main

    notes = tmp_path / "notes.txt"
    notes.write_text("not a checkpoint at all\n")
    assert main(["pvr", "import", "r3m-rn50", str(notes)]) != 0
    with pytest.raises(encoders.WeightsLayoutError, match="could not be read as plain tensors.*no checkpoint at all"):
        encoders.import_weights("r3m-rn50", notes, arch_kwargs=SMALL_RN)
    # Another PVR's file (MoCo's layout) is not R3M's either.
    moco = tmp_path / "moco.pth.tar"
    ref = _reference(encoders.get_spec("mocov2-rn50"), SMALL_RN)
    torch.save(UPSTREAM["mocov2-rn50"](ref.state_dict()), moco)
    with pytest.raises(encoders.WeightsLayoutError, match="refusing"):
        encoders.import_weights("r3m-rn50", moco, arch_kwargs=SMALL_RN)
    assert not (pvr_home / "weights" / "r3m-rn50").exists()  # nothing copied, nothing pinned
    # A registered PVR checks its size and hash before anything else.
    with pytest.raises(WeightsChecksumError, match="bytes"):
        encoders.import_weights("dinov2-vitb14", notes)


def test_wrong_layout_is_refused_with_the_keys(tmp_path):
    path = tmp_path / "moco_v2_800ep_pretrain.pth.tar"
    torch.save({"state_dict": {"module.encoder_q.conv1.weight": torch.zeros(64, 3, 7, 7)}}, path)
    with pytest.raises(KeyError, match="does not match the architecture: missing"):
        encoders.load("mocov2-rn50", weights=path, arch_kwargs=SMALL_RN, allow_custom_weights=True)
    torch.save({"state_dict": {"conv1.weight": torch.zeros(1)}}, path)
    with pytest.raises(KeyError, match="module.encoder_q."):
        encoders.load("mocov2-rn50", weights=path, arch_kwargs=SMALL_RN, allow_custom_weights=True)


def test_every_paper_pvr_is_registered_with_its_paper_name():
    names = {s.paper_name for s in encoders.list() if s.paper_name and s.family != "video"}
    assert {s.paper_name for s in encoders.list() if s.family == "video"} == {"TimeSformer", "VideoMAE", "ViViT"}
    assert names == set("DINOv2 DINOv1 MAE CLIP ViT iBot VC1 MoCov2 SWAV VIP DenseCL R3M VFS VICRegL".split())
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
    ref = _reference(encoders.get_spec("r3m-rn50"), SMALL_RN)
    good = tmp_path / "original_r3m.pt"
    torch.save(UPSTREAM["r3m-rn50"](ref.state_dict()), good)
    path, _, status = encoders.import_weights("r3m-rn50", good, arch_kwargs=SMALL_RN)
    cached = pvr_home / "weights" / "r3m-rn50" / "original_r3m.pt"
    assert status == "pinned" and path == cached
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
        encoders.get_spec("dino-vitb16").weights, urls=(payload.as_uri(),), sha256=sha256_file(payload), size=None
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
    assert [(r.pvr, r.dtype, r.batch) for r in rows] == [
        ("efficientnet-lite0", "fp32", 1),
        ("efficientnet-lite0", "fp32", 2),
    ]
    table = format_rows(rows)
    assert "wrapper overhead" in table and all(f"{r.plain_ips:.1f} | {r.wrapper_ips:.1f}" in table for r in rows)


def test_bench_rate_is_items_per_second_of_a_known_call():
    """The images/s the PVR bench reports, on a call of known duration (10 ms for a batch of 4)."""
    import time

    from pvr_gym.encoders.bench import _rate

    rate = _rate(lambda: time.sleep(0.01), items=4, seconds=0.3)
    assert 4 / 0.03 < rate <= 4 / 0.01  # sleep never returns early; a loaded machine can triple it


def test_a_file_swapped_during_import_is_never_what_gets_cached_or_pinned(tmp_path, pvr_home):
    """`pvr import` hashes, checks and copies one read of the file: swapping the file while its layout is
    checked (the slow step) leaves the checked bytes in the cache, under the pin of those bytes."""
    import dataclasses
    import hashlib

    from pvr_gym.encoders.weights import import_file, read_pin

    original = tmp_path / "upstream.pth"
    torch.save({"x": torch.zeros(3)}, original)
    genuine = original.read_bytes()
    source = dataclasses.replace(encoders.get_spec("dino-vitb16").weights, sha256=None, size=None, filename="w.pth")

    def swap_while_checking(path):
        original.write_bytes(b"payload that would run on load")  # the attacker's swap, mid-import

    path, digest, status = import_file("test-race", source, original, verify=swap_while_checking)
    assert status == "pinned" and digest == hashlib.sha256(genuine).hexdigest()
    assert path.read_bytes() == genuine
    assert read_pin("test-race", "w.pth") == digest
