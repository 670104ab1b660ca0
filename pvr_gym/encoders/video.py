"""The paper's video PVRs (its Table 1): TimeSformer (8 frames), VideoMAE (16), ViViT (32).

Built with Hugging Face ``transformers`` (``pip install 'pvr-gym[video]'``). The encoder takes a clip
``[B, T, H, W, 3]`` uint8; the envs' frame encoder (``pvr_gym.pvr_env.frames.FrameEncoder``) keeps each
env's last T frames (the first frame repeated after a reset), so ``gym.make("PVR-BinPicking-TE-v0", pvr="videomae-b16")`` just works.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from torch import nn

from .base import Backbone, Preprocessing
from .checkpoints import CheckpointFormat, extract_state_dict, load_strict, read_file
from .registry import PVRSpec, register_pvr
from .weights import WeightsSource

# MCG-NJU/videomae-base's config.json (a VideoMAEForPreTraining checkpoint). use_mean_pooling=false
# gives the model a final `layernorm` over all tokens (videomae.layernorm.* in the file); transformers'
# default (true) has none and strict loading fails.
VIDEOMAE_BASE_CONFIG = {
    "image_size": 224,
    "patch_size": 16,
    "num_channels": 3,
    "num_frames": 16,
    "tubelet_size": 2,
    "hidden_size": 768,
    "num_hidden_layers": 12,
    "num_attention_heads": 12,
    "intermediate_size": 3072,
    "hidden_act": "gelu",
    "qkv_bias": True,
    "layer_norm_eps": 1e-12,
    "use_mean_pooling": False,
    "norm_pix_loss": True,
}

# ViViT: the original Scenic code feeds [-1, 1] pixels (what the weights were trained on), so mean/std
# 0.5 on [0, 1]; the HF image processor's offset + normalise would give [-3, 1].
KINETICS = Preprocessing(interpolation="bilinear", mean=(0.45, 0.45, 0.45), std=(0.225, 0.225, 0.225))
IMAGENET_VIDEO = Preprocessing(interpolation="bilinear")
HALF_VIDEO = Preprocessing(interpolation="bilinear", mean=(0.5, 0.5, 0.5), std=(0.5, 0.5, 0.5))


class VideoBackbone(Backbone):
    """``forward(x [B, T, 3, S, S]) -> (global [B, D], tokens [B, N, C])``."""

    def __init__(self, model: nn.Module, pooling: str, prefix_tokens: int):
        super().__init__()
        self.model = model
        self.pooling = pooling
        self.prefix_tokens = prefix_tokens

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        hidden = self.model(pixel_values=x).last_hidden_state
        tokens = hidden[:, self.prefix_tokens :]
        global_ = hidden[:, 0] if self.pooling == "cls" else tokens.mean(dim=1)
        return global_, tokens


def _config(spec: PVRSpec, arch_kwargs: dict | None):
    import transformers

    cls = getattr(transformers, spec.extra["config"])
    return cls(**{**spec.extra.get("config_kwargs", {}), **(arch_kwargs or {})})


def build_video(spec: PVRSpec, weights: Path | None, arch_kwargs: dict | None = None) -> VideoBackbone:
    try:
        import transformers
    except ImportError as exc:
        raise ImportError(
            f"the video PVR {spec.name!r} needs Hugging Face transformers: pip install 'pvr-gym[video]'"
        ) from exc
    model_cls = getattr(transformers, spec.extra["model"])
    config = _config(spec, arch_kwargs)
    kwargs = {"add_pooling_layer": False} if spec.extra["model"] == "VivitModel" else {}
    model = model_cls(config, **kwargs)
    if weights is not None:
        state = extract_state_dict(read_file(weights, spec.checkpoint.file_type), spec.checkpoint)
        load_strict(model, state, spec.name)
    return VideoBackbone(model, spec.extra["pooling"], spec.extra["prefix_tokens"])


_VIDEO: dict[str, Any] = dict(
    family="video", global_dim=768, token_dim=768, build=build_video, license="see the model card"
)

VIDEO_SPECS = [
    PVRSpec(
        name="timesformer-b16",
        paper_name="TimeSformer",
        architecture="transformers.TimesformerModel (divided space-time attention, 8 x 224^2)",
        global_feature="CLS token after the final norm",
        tokens="space-time patch tokens (8 x 196)",
        preprocessing=KINETICS,
        frames=8,
        weights=WeightsSource(
            filename="pytorch_model.bin",
            sha256="bdb264469ffc423fb86c78932268a290bfbd69bd768b7ce8595c047a2dc54089",
            hf_repo="facebook/timesformer-base-finetuned-k400",
            hash_source="the Hugging Face hub's LFS sha256 of the file on main, as pinned (2026-10) by an independent "
            "public project that downloads it (one source: if the hub's file changes, the refusal shows both hashes)",
            notes="a plain state dict, read with weights_only=True",
        ),
        checkpoint=CheckpointFormat(prefix="timesformer.", drop=(r"^classifier\.",)),
        extra={
            "model": "TimesformerModel",
            "config": "TimesformerConfig",
            "config_kwargs": {"num_frames": 8},
            "pooling": "cls",
            "prefix_tokens": 1,
        },
        description="TimeSformer-B, Kinetics-400, 8 frames",
        **_VIDEO,
    ),
    PVRSpec(
        name="videomae-b16",
        paper_name="VideoMAE",
        architecture="transformers.VideoMAEModel (ViT-B, tubelet 2 x 16^2, 16 x 224^2)",
        global_feature="mean of the tokens after the final layernorm (use_mean_pooling=false in the repo's config)",
        tokens="tubelet tokens (8 x 196)",
        preprocessing=IMAGENET_VIDEO,
        frames=16,
        weights=WeightsSource(
            filename="pytorch_model.bin",
            sha256=None,
            hf_repo="MCG-NJU/videomae-base",
            notes="no source for a sha256 of this file was found (0.1's registered 2e0c3f4b... matches a VideoMAE "
            ".pth release file elsewhere, not this pytorch_model.bin), so the first download checks the layout and "
            "pins it. Built from the repo's config (use_mean_pooling=false: a final layernorm, in the file); "
            "no CLS token, so global = mean of the normed tokens; decoder keys dropped",
        ),
        checkpoint=CheckpointFormat(prefix="videomae.", drop=(r"^encoder_to_decoder", r"^decoder", r"^mask_token")),
        extra={
            "model": "VideoMAEModel",
            "config": "VideoMAEConfig",
            "config_kwargs": VIDEOMAE_BASE_CONFIG,
            "pooling": "mean",
            "prefix_tokens": 0,
        },
        description="VideoMAE-B, Kinetics-400 self-supervised, 16 frames",
        **_VIDEO,
    ),
    PVRSpec(
        name="vivit-b16",
        paper_name="ViViT",
        architecture="transformers.VivitModel (ViT-B, tubelet 2 x 16^2, 32 x 224^2)",
        global_feature="CLS token after the final norm",
        tokens="tubelet tokens (16 x 196)",
        preprocessing=HALF_VIDEO,
        frames=32,
        weights=WeightsSource(
            filename="pytorch_model.bin",
            sha256="160c79526e796d6101c4d9d0fe4000e26a6098a4d8e97f4cb8935fa6deb060d0",
            hash_source="the Hugging Face hub's LFS sha256 of the file at revision 8a7171a57f79 (as recorded by an "
            "independent public audit of that revision)",
            hf_repo="google/vivit-b-16x2-kinetics400",
            notes="pixels are scaled to [-1, 1] as in the original Scenic code; the HF image processor maps them "
            "to [-3, 1] (rescale with offset, then mean/std 0.5 a second time)",
        ),
        checkpoint=CheckpointFormat(prefix="vivit.", drop=(r"^classifier\.",)),
        extra={
            "model": "VivitModel",
            "config": "VivitConfig",
            "config_kwargs": {"num_frames": 32},
            "pooling": "cls",
            "prefix_tokens": 1,
        },
        description="ViViT-B 16x2, Kinetics-400, 32 frames",
        **_VIDEO,
    ),
]

for _spec in VIDEO_SPECS:
    register_pvr(_spec)
