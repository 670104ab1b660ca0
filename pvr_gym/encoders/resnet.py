"""ResNet-50 PVRs (MoCo v2, SwAV, DenseCL, VICRegL, VFS, R3M, VIP) built with timm."""

from __future__ import annotations

import re
from pathlib import Path

import torch
from torch import nn

from .base import Backbone
from .checkpoints import extract_state_dict, load_strict, read_file


class ResNetBackbone(Backbone):
    """global = average pool of layer 4 (or the model's own head, e.g. VIP's 2048->1024 linear);
    tokens = layer-4 map cells (7x7 = 49 at 224 px, 2048 channels)."""

    def __init__(self, model: nn.Module, head: nn.Module | None = None):
        super().__init__()
        self.model = model
        self.head = head

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        fmap = self.model.forward_features(x)
        pooled = fmap.mean(dim=(2, 3))
        global_ = self.head(pooled) if self.head is not None else pooled
        return global_, fmap.flatten(2).transpose(1, 2)


def build_resnet(spec, weights: Path | None, arch_kwargs: dict | None = None) -> ResNetBackbone:
    import timm

    model = timm.create_model(spec.architecture, pretrained=False, num_classes=0, **(arch_kwargs or {}))
    head = nn.Linear(model.num_features, spec.global_dim) if spec.global_dim != model.num_features else None
    if weights is not None:
        state = extract_state_dict(read_file(weights, spec.checkpoint.file_type), spec.checkpoint)
        head_state = {k[len("fc.") :]: state.pop(k) for k in list(state) if k.startswith("fc.")}
        load_strict(model, state, spec.name)
        if head is not None:
            load_strict(head, head_state, spec.name)
        elif head_state:
            raise KeyError(f"checkpoint for {spec.name!r} has an fc layer the spec does not expect")
    return ResNetBackbone(model, head)


def mmcv_to_torchvision(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """mmcv/mmaction ResNet names (``conv1.conv``, ``layer1.0.conv2.bn``, ``downsample.conv``) ->
    torchvision / timm names (``conv1``, ``layer1.0.bn2``, ``downsample.0``)."""
    out = {}
    for key, value in state.items():
        k = re.sub(r"^conv1\.conv\.", "conv1.", key)
        k = re.sub(r"^conv1\.bn\.", "bn1.", k)
        k = re.sub(r"\.conv(\d)\.conv\.", r".conv\1.", k)
        k = re.sub(r"\.conv(\d)\.bn\.", r".bn\1.", k)
        k = k.replace(".downsample.conv.", ".downsample.0.").replace(".downsample.bn.", ".downsample.1.")
        out[k] = value
    return out
