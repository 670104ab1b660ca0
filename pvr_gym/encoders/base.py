"""The encoder interface: uint8 images in, a global vector and local tokens out.

Every PVR in the zoo is a :class:`PVREncoder`: it owns its preprocessing (resize, crop, value
range, mean/std), device and dtype, is frozen, and runs under ``torch.inference_mode``.

Examples:
    >>> from pvr_gym import encoders
    >>> enc = encoders.load("efficientnet-lite2")
    >>> out = enc(images_uint8)          # numpy or torch, (B, H, W, 3) uint8
    >>> out.global_.shape, out.tokens.shape
    (torch.Size([B, 1280]), torch.Size([B, 49, 1280]))
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

DTYPES = {"fp32": torch.float32, "bf16": torch.bfloat16, "fp16": torch.float16}


TOKEN_LAYOUTS = ("cells", "channels")


def check_token_layout(layout: str) -> None:
    if layout not in TOKEN_LAYOUTS:
        raise ValueError(f"unknown token layout {layout!r}; valid: {', '.join(TOKEN_LAYOUTS)}")


def arrange_tokens(tokens, layout: str):
    """An encoder's tokens ``[..., N, C]`` (one per spatial cell or patch) in ``layout``.

    ``cells``: as they are. ``channels``: ``[..., C, N]``, one token per channel holding its flattened
    map, the other reading of the paper's "channel-wise features in CNNs" for AFA. NumPy arrays come back
    contiguous; torch tensors as a transposed view.

    >>> arrange_tokens(np.zeros((2, 49, 1280)), "channels").shape
    (2, 1280, 49)
    """
    check_token_layout(layout)
    if layout == "cells":
        return tokens
    if isinstance(tokens, np.ndarray):
        return np.ascontiguousarray(np.swapaxes(tokens, -1, -2))
    return tokens.transpose(-1, -2)


class EncoderOutput(NamedTuple):
    """``global_``: ``[B, D]`` (CLS token / average pool / the model's head); ``tokens``:
    ``[B, N, C]`` local features (ViT patch tokens without CLS, CNN map cells) or ``None``."""

    global_: torch.Tensor
    tokens: torch.Tensor | None


@dataclasses.dataclass(frozen=True)
class Preprocessing:
    """How a PVR wants its pixels.

    Attributes:
        input_size: square side the network sees.
        crop_pct: resize the shorter side to ``input_size / crop_pct``, then centre-crop
            (1.0: resize straight to ``input_size``; frames already that size are untouched).
        interpolation: ``bilinear`` or ``bicubic``.
        value_range: pixel scale before normalisation: 1.0 for [0, 1], 255.0 for [0, 255] (R3M).
        mean, std: per-channel normalisation applied after scaling to ``value_range``.
    """

    input_size: int = 224
    crop_pct: float = 1.0
    interpolation: str = "bilinear"
    value_range: float = 1.0
    mean: tuple[float, float, float] = (0.485, 0.456, 0.406)
    std: tuple[float, float, float] = (0.229, 0.224, 0.225)


IMAGENET = Preprocessing()


def resize_crop_box(h: int, w: int, p: Preprocessing) -> tuple[tuple[int, int], tuple[int, int]]:
    """Where an ``h x w`` frame goes on its way into the network: the size it is resized to, and the
    top-left corner of the ``input_size`` square cropped from that (so a pixel mask can follow it).

    >>> resize_crop_box(256, 256, Preprocessing(input_size=224, crop_pct=0.875))
    ((256, 256), (16, 16))
    """
    short = p.input_size if p.crop_pct >= 1.0 else int(math.floor(p.input_size / p.crop_pct))
    if p.crop_pct >= 1.0 and h == w:
        size = (p.input_size, p.input_size)
    else:
        scale = short / min(h, w)
        size = (max(p.input_size, round(h * scale)), max(p.input_size, round(w * scale)))
    return size, ((size[0] - p.input_size) // 2, (size[1] - p.input_size) // 2)


class Backbone(nn.Module):
    """What a PVR builder returns: ``forward(x) -> (global [B, D], tokens [B, N, C])`` on a
    preprocessed float batch ``[B, 3, S, S]``."""

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:  # pragma: no cover
        raise NotImplementedError


class PVREncoder(nn.Module):
    """A frozen PVR with its own preprocessing, device and dtype.

    Args:
        backbone: a :class:`Backbone`.
        preprocessing: the PVR's :class:`Preprocessing`.
        name: registry name (recorded in results).
        global_dim: size of ``global_``.
        token_dim: channels per token.
        device: ``cpu``, ``cuda``, ``cuda:1``, ...
        dtype: ``fp32``, ``bf16`` or ``fp16`` (autocast; outputs are always float32).
        channels_last: use the channels-last memory format (faster for CNNs on CPU).
        weights_sha256: hash of the weights file that was loaded (None for random weights).
        max_batch: split larger batches into chunks of this size (None: never). On CPU, cache
            effects make very large batches slower per image, so the default there is 8.
    """

    def __init__(
        self,
        backbone: nn.Module,
        preprocessing: Preprocessing,
        name: str,
        global_dim: int,
        token_dim: int,
        device: str | torch.device = "cpu",
        dtype: str = "fp32",
        channels_last: bool = True,
        weights_sha256: str | None = None,
        max_batch: int | None = -1,
        frames: int = 1,
    ):
        super().__init__()
        if dtype not in DTYPES:
            raise ValueError(f"unknown dtype {dtype!r}; valid: {', '.join(DTYPES)}")
        self.backbone = backbone
        self.preprocessing = preprocessing
        self.name = name
        self.global_dim = global_dim
        self.token_dim = token_dim
        self.dtype_name = dtype
        self.device = torch.device(device)
        self.channels_last = channels_last
        self.weights_sha256 = weights_sha256
        # How the weights were checked (see weights.check); set by encoders.load.
        self.weights_status = "random" if weights_sha256 is None else "unknown"
        mean = torch.tensor(preprocessing.mean).view(1, 3, 1, 1)
        std = torch.tensor(preprocessing.std).view(1, 3, 1, 1)
        # Fold value range and normalisation into one affine map of [0, 255] pixels.
        scale = preprocessing.value_range / 255.0
        self.register_buffer("_mul", scale / std, persistent=False)
        self.register_buffer("_add", -mean / std, persistent=False)
        self.requires_grad_(False)
        self.eval()
        self.to(self.device)
        if channels_last and frames == 1:
            self.backbone.to(memory_format=torch.channels_last)
        self._num_tokens: int | None = None
        self.frames = int(frames)  # > 1: a video PVR taking clips [B, T, H, W, 3]
        self.max_batch = (8 if self.device.type == "cpu" else None) if max_batch == -1 else max_batch
        self._onnx = None  # an OnnxBackbone when the encoder runs on ONNX Runtime (see encoders.runtime)

    @property
    def runtime(self) -> str:
        """``torch`` or ``onnx``: what runs the backbone (preprocessing is PyTorch's either way)."""
        return "torch" if self._onnx is None else "onnx"

    def set_onnx(self, session) -> None:
        """Run the backbone in ``session`` (a verified :class:`~pvr_gym.encoders.runtime.OnnxBackbone`),
        or back in PyTorch with None."""
        self._onnx = session

    def train(self, mode: bool = True) -> PVREncoder:
        """Always stays in eval mode: PVRs are frozen (BatchNorm statistics included)."""
        return super().train(False)

    @property
    def is_video(self) -> bool:
        return self.frames > 1

    @property
    def num_tokens(self) -> int:
        """Tokens per image (or clip) at the encoder's input size (one dummy forward, then cached)."""
        if self._num_tokens is None:
            size = self.preprocessing.input_size
            shape = (1, self.frames, size, size, 3) if self.is_video else (1, size, size, 3)
            self._num_tokens = int(self(np.zeros(shape, np.uint8), tokens=True).tokens.shape[1])
        return self._num_tokens

    def token_shape(self, layout: str = "cells") -> tuple[int, int]:
        """The shape of one image's tokens in ``layout``: ``(N, C)`` for cells, ``(C, N)`` for channels."""
        check_token_layout(layout)
        n, c = self.num_tokens, self.token_dim
        return (n, c) if layout == "cells" else (c, n)

    def preprocess(self, images: np.ndarray | torch.Tensor) -> torch.Tensor:
        """uint8 ``[B, H, W, 3]`` (or ``[H, W, 3]``) -> normalised float ``[B, 3, S, S]`` on device.

        Video PVRs take clips ``[B, T, H, W, 3]`` and return ``[B, T, 3, S, S]``."""
        x = torch.as_tensor(images)
        if x.dtype != torch.uint8:
            raise TypeError(f"images must be uint8 RGB, got dtype {x.dtype}")
        if self.is_video:
            if x.ndim != 5 or x.shape[1] != self.frames:
                raise ValueError(f"{self.name} takes clips [B, {self.frames}, H, W, 3], got {tuple(x.shape)}")
            b, t = x.shape[:2]
            flat = self._preprocess_images(x.reshape(b * t, *x.shape[2:]))
            return flat.contiguous().reshape(b, t, *flat.shape[1:])
        if x.ndim == 3:
            x = x.unsqueeze(0)
        return self._preprocess_images(x)

    def _preprocess_images(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim != 4 or x.shape[-1] != 3:
            raise ValueError(f"images must have shape [B, H, W, 3], got {tuple(x.shape)}")
        # NHWC memory permuted to NCHW is already channels-last: no copy beyond the float conversion.
        x = x.to(self.device, non_blocking=True).permute(0, 3, 1, 2).float()
        x = self._resize_crop(x)
        x.mul_(self._mul).add_(self._add)
        return (
            x.contiguous(memory_format=torch.channels_last)
            if self.channels_last and not self.is_video
            else x.contiguous()
        )

    def _resize_crop(self, x: torch.Tensor) -> torch.Tensor:
        p = self.preprocessing
        h, w = x.shape[-2:]
        if h == w == p.input_size:
            return x
        size, (top, left) = resize_crop_box(h, w, p)
        x = F.interpolate(x, size=size, mode=p.interpolation, align_corners=False, antialias=True)
        x = x.clamp_(0, 255)
        return x[..., top : top + p.input_size, left : left + p.input_size]

    @torch.inference_mode()
    def forward(self, images: np.ndarray | torch.Tensor, tokens: bool = True) -> EncoderOutput:
        """Encode a batch of uint8 RGB images; outputs are float32 on the encoder's device."""
        images = torch.as_tensor(images)
        n = len(images) if images.ndim >= 4 else 1
        if self.max_batch is None or n <= self.max_batch:
            return self._forward_chunk(images, tokens)
        chunks = [self._forward_chunk(c, tokens) for c in torch.split(images, self.max_batch)]
        toks = torch.cat([c.tokens for c in chunks]) if tokens else None
        return EncoderOutput(torch.cat([c.global_ for c in chunks]), toks)

    def _forward_chunk(self, images: torch.Tensor, tokens: bool) -> EncoderOutput:
        x = self.preprocess(images)
        if self._onnx is not None:
            global_, toks = self._onnx(x)
            return EncoderOutput(global_.to(self.device), toks.to(self.device) if tokens else None)
        use_autocast = self.dtype_name != "fp32"
        with torch.autocast(self.device.type, dtype=DTYPES[self.dtype_name], enabled=use_autocast):
            global_, toks = self.backbone(x)
        return EncoderOutput(global_.float(), toks.float() if tokens else None)

    def extra_repr(self) -> str:
        return (
            f"name={self.name!r}, device={self.device}, dtype={self.dtype_name}, runtime={self.runtime}, "
            f"global_dim={self.global_dim}"
        )
