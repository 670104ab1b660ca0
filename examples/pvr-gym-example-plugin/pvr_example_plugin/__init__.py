"""An example PVR plugin: EfficientNet-Lite0's ImageNet weights read at an earlier layer.

``efficientnet-lite0-s16`` is EfficientNet-Lite0 cut after its fifth stage (``blocks.4``): a 112-channel
map at stride 16, so 14 x 14 = 196 tokens at 224 px (a ViT-B/16's patch count) and a 112-d global
feature (their average). The weights are pvr-gym's own Lite0 file, verified by its registered sha256,
so the plugin ships no weights; a plugin with weights of its own gives a ``WeightsSource`` with their
sha256 and where to get them (``pvr-gym pvr download`` then fetches or imports them).

Install it next to pvr-gym and its PVR is in the zoo::

    pip install -e examples/pvr-gym-example-plugin
    pvr-gym pvr list | grep s16
    pvr-gym bench --suite rank --pvr efficientnet-lite0-s16
"""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

from pvr_gym.encoders import PVRSpec, get_spec
from pvr_gym.encoders.base import Backbone
from pvr_gym.encoders.efficientnet import build_efficientnet

NAME = "efficientnet-lite0-s16"
LAST_BLOCK = 4  # timm's blocks.4: 112 channels at stride 16


class EarlyStageBackbone(Backbone):
    """The stem and the first ``LAST_BLOCK + 1`` stages of a timm EfficientNet: global = average pool of
    that map, tokens = its cells."""

    def __init__(self, model: nn.Module, last_block: int = LAST_BLOCK):
        super().__init__()
        self.stem = nn.Sequential(model.conv_stem, model.bn1)
        self.blocks = nn.Sequential(*list(model.blocks)[: last_block + 1])

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        fmap = self.blocks(self.stem(x))  # [B, 112, 14, 14] at 224 px
        return fmap.mean(dim=(2, 3)), fmap.flatten(2).transpose(1, 2)


def build(spec: PVRSpec, weights, arch_kwargs=None) -> EarlyStageBackbone:
    """Load the full Lite0 strictly (every key checked), then keep its early stages."""
    full = build_efficientnet(spec, weights, arch_kwargs)
    return EarlyStageBackbone(full.model)


def specs() -> list[PVRSpec]:
    """The entry point: the PVRs this package adds (pvr-gym registers them on first use)."""
    lite0 = get_spec("efficientnet-lite0")  # its architecture, preprocessing and verified weights file
    return [
        dataclasses.replace(
            lite0,
            name=NAME,
            global_feature="avg-pool of the stride-16 map (blocks.4, 112 channels)",
            tokens="stride-16 map cells (14x14 = 196 at 224 px)",
            global_dim=112,
            token_dim=112,
            build=build,
            description="EfficientNet-Lite0 read at stride 16 (example plugin: pvr-gym-example-plugin)",
        )
    ]
