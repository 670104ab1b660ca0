"""ViT PVRs (DINOv2, DINO, MAE, CLIP, supervised ViT, iBOT, VC-1) built with timm.

Upstream files are unwrapped by the PVR's :class:`~.checkpoints.CheckpointFormat`, then passed
through timm's own ``checkpoint_filter_fn`` (which converts OpenAI CLIP and DINOv2 layouts and
resamples position embeddings to the 224 px grid) and loaded with strict key matching.
"""

from __future__ import annotations

import math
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


def resample_pos_embed_dinov2(pos_embed: torch.Tensor, grid: int) -> torch.Tensor:
    """DINOv2's own run-time resampling of its position grid (``interpolate_pos_encoding``), done once.

    Upstream: bicubic, no antialias, ``scale_factor = (grid + 0.1) / M`` (the 0.1 offset avoids a
    floating-point off-by-one). timm's default resampling (antialiased, by output size) differs.
    """
    n = pos_embed.shape[1] - 1
    m = int(math.sqrt(n))
    if m == grid:
        return pos_embed
    dim = pos_embed.shape[-1]
    cls, patch = pos_embed[:, :1], pos_embed[:, 1:].float()
    scale = float((grid + 0.1) / math.sqrt(n))
    patch = torch.nn.functional.interpolate(
        patch.reshape(1, m, m, dim).permute(0, 3, 1, 2), scale_factor=(scale, scale), mode="bicubic"
    )
    if patch.shape[-2:] != (grid, grid):
        raise ValueError(f"DINOv2 position grid {m}x{m} resampled to {tuple(patch.shape[-2:])}, not {grid}x{grid}")
    patch = patch.permute(0, 2, 3, 1).reshape(1, grid * grid, dim).to(pos_embed.dtype)
    return torch.cat([cls, patch], dim=1)


def build_vit(spec, weights: Path | None, arch_kwargs: dict | None = None) -> ViTBackbone:
    import timm
    from timm.models.vision_transformer import checkpoint_filter_fn

    kwargs = {"img_size": spec.preprocessing.input_size, "num_classes": spec.extra.get("num_classes", 0)}
    kwargs.update(spec.extra.get("model_kwargs", {}))
    kwargs.update(arch_kwargs or {})
    model = timm.create_model(spec.architecture, pretrained=False, **kwargs)
    if weights is not None:
        state = extract_state_dict(read_file(weights, spec.checkpoint.file_type), spec.checkpoint)
        if spec.extra.get("pos_embed_resample") == "dinov2" and "pos_embed" in state:
            state["pos_embed"] = resample_pos_embed_dinov2(state["pos_embed"], model.patch_embed.grid_size[0])
        state = checkpoint_filter_fn(state, model)
        load_strict(model, state, spec.name)
    return ViTBackbone(model)
