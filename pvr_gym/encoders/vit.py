"""ViT PVRs (DINOv2, DINO, MAE, CLIP, supervised ViT, iBOT, VC-1) built with timm.

Upstream files are unwrapped by the PVR's :class:`~.checkpoints.CheckpointFormat`, then passed
through timm's own ``checkpoint_filter_fn`` (which converts OpenAI CLIP and DINOv2 layouts and
resamples position embeddings to the 224 px grid) and loaded with strict key matching.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from .base import Backbone
from .checkpoints import extract_state_dict, load_strict, read_file


class ViTBackbone(Backbone):
    """global = the CLS token after the final norm; tokens = patch tokens (no CLS / registers)."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        feats = self.model.forward_features(x)  # [B, prefix + N, C], final norm applied
        prefix = self.model.num_prefix_tokens
        return feats[:, 0], feats[:, prefix:]


def build_vit(spec, weights: Path | None, arch_kwargs: dict | None = None) -> ViTBackbone:
    import timm
    from timm.models.vision_transformer import checkpoint_filter_fn

    kwargs = {"img_size": spec.preprocessing.input_size, "num_classes": spec.extra.get("num_classes", 0)}
    kwargs.update(spec.extra.get("model_kwargs", {}))
    kwargs.update(arch_kwargs or {})
    model = timm.create_model(spec.architecture, pretrained=False, **kwargs)
    if weights is not None:
        state = extract_state_dict(read_file(weights, spec.checkpoint.file_type), spec.checkpoint)
        state = checkpoint_filter_fn(state, model)
        load_strict(model, state, spec.name)
    return ViTBackbone(model)
