"""The paper's 14 image PVRs: real loading code for each upstream checkpoint format.

None of these weights ships in a package; fetch them on a machine with internet access
(``pvr-gym pvr download NAME``) or register a file you have (``pvr-gym pvr import NAME FILE``).
Where we know the upstream file's sha256 it is in the spec and enforced; where we do not, the
hash is pinned locally on first import/download (trust on first use) and recorded in results.
"""

from __future__ import annotations

from typing import Any

from .base import IMAGENET, Preprocessing
from .checkpoints import CheckpointFormat
from .registry import PVRSpec, register_pvr
from .resnet import build_resnet, mmcv_to_torchvision
from .vit import build_vit
from .weights import WeightsSource

IMAGENET_BICUBIC = Preprocessing(interpolation="bicubic")
CLIP_PREPROCESSING = Preprocessing(
    interpolation="bicubic",
    mean=(0.48145466, 0.4578275, 0.40821073),
    std=(0.26862954, 0.26130258, 0.27577711),
)
# eai-vc's load_mae_encoder drops every key containing "decoder" or "mask_token" before its strict load.
MAE_DECODER_KEYS = (r"decoder", r"mask_token")
HALF = Preprocessing(interpolation="bicubic", mean=(0.5, 0.5, 0.5), std=(0.5, 0.5, 0.5))

_VIT: dict[str, Any] = dict(
    family="vit",
    global_feature="CLS token after the final norm",
    tokens="patch tokens without CLS (14x14 = 196 at 224 px for /16, 16x16 = 256 for /14)",
    global_dim=768,
    token_dim=768,
    build=build_vit,
)
_RN50: dict[str, Any] = dict(
    family="cnn",
    architecture="resnet50",
    global_feature="average pool of layer 4",
    tokens="layer-4 map cells (7x7 = 49 at 224 px)",
    global_dim=2048,
    token_dim=2048,
    preprocessing=IMAGENET,
    build=build_resnet,
)

VIT_SPECS = [
    PVRSpec(
        name="dinov2-vitb14",
        paper_name="DINOv2",
        architecture="vit_base_patch14_dinov2",
        preprocessing=IMAGENET_BICUBIC,
        weights=WeightsSource(
            filename="dinov2_vitb14_pretrain.pth",
            sha256="0b8b82f85de91b424aded121c7e1dcc2b7bc6d0adeea651bf73a13307fad8c73",
            hash_source="sha256 of the file the official URL serves; upstream publishes none, so it is taken from independent public lock files that pin this download (several agree)",
            size=346_378_731,
            urls=("https://dl.fbaipublicfiles.com/dinov2/dinov2_vitb14/dinov2_vitb14_pretrain.pth",),
            torch_hub="facebookresearch/dinov2:dinov2_vitb14",
            notes="upstream interpolates its 37x37 position grid at run time (bicubic, no antialias, 0.1 offset); "
            "done here the same way, once at load (timm's default resampling is antialiased and differs)",
        ),
        license="Apache-2.0",
        description="DINOv2 ViT-B/14 (torch hub backbone; 37x37 position grid resampled to 16x16 the upstream way)",
        extra={"pos_embed_resample": "dinov2"},
        **_VIT,
    ),
    PVRSpec(
        name="dino-vitb16",
        paper_name="DINOv1",
        architecture="vit_base_patch16_224",
        preprocessing=IMAGENET_BICUBIC,
        weights=WeightsSource(
            filename="dino_vitbase16_pretrain.pth",
            sha256="bf34ad0f424b9029b593e8dc3ed553bf26e88bcba0d32bf3e62a6209cb64c85e",
            hash_source="sha256 of the file the official URL serves; upstream publishes none, so it is taken from independent public lock files that pin this download (several agree)",
            size=343_242_485,
            urls=("https://dl.fbaipublicfiles.com/dino/dino_vitbase16_pretrain/dino_vitbase16_pretrain.pth",),
        ),
        license="Apache-2.0",
        description="DINO ViT-B/16, teacher backbone as released",
        **_VIT,
    ),
    PVRSpec(
        name="mae-vitb16",
        paper_name="MAE",
        architecture="vit_base_patch16_224",
        preprocessing=IMAGENET_BICUBIC,
        weights=WeightsSource(
            filename="mae_pretrain_vit_base.pth",
            sha256="aec5f0b68e5f3193a00b07bc65a37440db549c15b36b8bea242606cc40c4bc5d",
            hash_source="sha256 of the file the official URL serves; upstream publishes none, so it is taken from independent public lock files that pin this download (several agree)",
            size=343_249_461,
            urls=("https://dl.fbaipublicfiles.com/mae/pretrain/mae_pretrain_vit_base.pth",),
        ),
        checkpoint=CheckpointFormat(container=("model",), drop=MAE_DECODER_KEYS),
        license="CC-BY-NC-4.0",
        description="MAE ViT-B/16 encoder ({'model': ...})",
        **_VIT,
    ),
    PVRSpec(
        name="clip-vitb16",
        paper_name="CLIP",
        architecture="vit_base_patch16_clip_quickgelu_224",  # OpenAI's blocks use QuickGELU, not GELU
        preprocessing=CLIP_PREPROCESSING,
        weights=WeightsSource(
            filename="ViT-B-16.pt",
            sha256="5806e77cd80f8b59890b7e101eabd078d9fb84e6937f9e85e4ecb61988df416f",
            hash_source="OpenAI's download URL carries the file's sha256, and OpenAI's clip.py checks it after download",
            urls=(
                "https://openaipublic.azureedge.net/clip/models/"
                "5806e77cd80f8b59890b7e101eabd078d9fb84e6937f9e85e4ecb61988df416f/ViT-B-16.pt",
            ),
            notes="built as timm's vit_base_patch16_clip_quickgelu_224: OpenAI's blocks use QuickGELU "
            "(checked against a re-implementation of OpenAI's forward); global = CLS after ln_post, before proj",
        ),
        checkpoint=CheckpointFormat(file_type="jit"),
        license="MIT",
        description="OpenAI CLIP ViT-B/16 image tower (TorchScript archive or its state dict; text tower ignored)",
        extra={"num_classes": 512},
        **_VIT,
    ),
    PVRSpec(
        name="vit-b16",
        paper_name="ViT",
        architecture="vit_base_patch16_224",
        preprocessing=HALF,
        weights=WeightsSource(
            filename="model.safetensors",
            sha256="32aa17d6e17b43500f531d5f6dc9bc93e56ed8841b8a75682e1bb295d722405b",
            hf_repo="timm/vit_base_patch16_224.augreg2_in21k_ft_in1k",
            hash_source="the Hugging Face hub's LFS sha256 of the file (revision 063c6c38a5d8), as pinned by two "
            "independent public projects that download it",
            notes="safetensors hold no code: nothing is ever unpickled from this file",
        ),
        checkpoint=CheckpointFormat(file_type="safetensors"),
        license="Apache-2.0",
        description="supervised ViT-B/16 (timm augreg2, ImageNet-21k -> 1k)",
        extra={"num_classes": 1000},
        **_VIT,
    ),
    PVRSpec(
        name="ibot-vitb16",
        paper_name="iBot",
        architecture="vit_base_patch16_224",
        preprocessing=IMAGENET_BICUBIC,
        weights=WeightsSource(
            filename="checkpoint_teacher.pth",
            sha256=None,
            urls=(
                "https://lf3-nlp-opensource.bytetos.com/obj/nlp-opensource/archive/2022/ibot/vitb_16/checkpoint_teacher.pth",
            ),
        ),
        checkpoint=CheckpointFormat(container=("state_dict",), drop=(r"^head\.",)),
        license="Apache-2.0",
        description="iBOT ViT-B/16 teacher ({'state_dict': ...}; the projection head is dropped)",
        **_VIT,
    ),
    PVRSpec(
        name="vc1-vitb16",
        paper_name="VC1",
        architecture="vit_base_patch16_224",
        preprocessing=IMAGENET_BICUBIC,
        weights=WeightsSource(
            filename="vc1_vitb.pth",
            sha256=None,
            urls=("https://dl.fbaipublicfiles.com/eai-vc/vc1_vitb.pth",),
            notes="the released file holds the MAE decoder too (~448 MB); its decoder and mask-token keys are "
            "dropped, as eai-vc's load_mae_encoder does",
        ),
        checkpoint=CheckpointFormat(container=("model",), drop=MAE_DECODER_KEYS),
        license="CC-BY-NC-4.0",
        description="VC-1 ViT-B/16 (MAE on Ego4D + manipulation / navigation data; {'model': ...}, decoder dropped)",
        **_VIT,
    ),
]

RN50_SPECS = [
    PVRSpec(
        name="mocov2-rn50",
        paper_name="MoCov2",
        weights=WeightsSource(
            filename="moco_v2_800ep_pretrain.pth.tar",
            sha256=None,
            md5_prefix="a04e12f8",
            hash_source="the MoCo README publishes the md5 prefix of each release file",
            urls=("https://dl.fbaipublicfiles.com/moco/moco_checkpoints/moco_v2_800ep/moco_v2_800ep_pretrain.pth.tar",),
        ),
        checkpoint=CheckpointFormat(container=("state_dict",), prefix="module.encoder_q.", drop=(r"^fc\.",)),
        license="CC-BY-NC-4.0",
        description="MoCo v2 ResNet-50, 800 epochs (query encoder; MLP head dropped)",
        **_RN50,
    ),
    PVRSpec(
        name="swav-rn50",
        paper_name="SWAV",
        weights=WeightsSource(
            filename="swav_800ep_pretrain.pth.tar",
            sha256=None,
            urls=("https://dl.fbaipublicfiles.com/deepcluster/swav_800ep_pretrain.pth.tar",),
        ),
        checkpoint=CheckpointFormat(prefix="module.", drop=(r"^projection_head\.", r"^prototypes\.")),
        license="CC-BY-NC-4.0",
        description="SwAV ResNet-50, 800 epochs (projection head and prototypes dropped)",
        **_RN50,
    ),
    PVRSpec(
        name="densecl-rn50",
        paper_name="DenseCL",
        weights=WeightsSource(
            filename="densecl_r50_imagenet_200ep.pth",
            sha256=None,
            hf_repo="xinlongwang/DenseCL",
            where="the DenseCL README (github.com/WXinlong/DenseCL, ImageNet 200-epoch ResNet-50 backbone)",
            notes="the README's CloudStor link died with that service; since 2023-12 it links this file on the "
            "authors' Hugging Face repo xinlongwang/DenseCL. No hash is published: the first import or download "
            "checks the layout and pins the sha256",
        ),
        checkpoint=CheckpointFormat(container=("state_dict",), drop=(r"^fc\.",)),
        license="GPL-3.0",
        description="DenseCL ResNet-50, ImageNet 200 epochs (backbone release; see the DenseCL repository)",
        **_RN50,
    ),
    PVRSpec(
        name="vicregl-rn50",
        paper_name="VICRegL",
        weights=WeightsSource(
            filename="resnet50_alpha0.9.pth",
            sha256=None,
            urls=("https://dl.fbaipublicfiles.com/vicregl/resnet50_alpha0.9.pth",),
        ),
        checkpoint=CheckpointFormat(drop=(r"^fc\.",)),
        license="see the VICRegL repository",
        description="VICRegL ResNet-50, alpha 0.9",
        **_RN50,
    ),
    PVRSpec(
        name="vfs-rn50",
        paper_name="VFS",
        weights=WeightsSource(
            filename="r50_nc_sgd_cos_100e_r5_1xNx2_k400-d7ce3ad0.pth",
            sha256=None,
            sha256_prefix="d7ce3ad0",
            hash_source="mmcv-style file name: its last 8 hex digits are the file's sha256 prefix",
            urls=(
                "https://github.com/xvjiarui/VFS/releases/download/v0.1-rc1/"
                "r50_nc_sgd_cos_100e_r5_1xNx2_k400-d7ce3ad0.pth",
            ),
            where="the VFS release (github.com/xvjiarui/VFS, ResNet-50 non-contrastive model)",
        ),
        checkpoint=CheckpointFormat(
            container=("state_dict",), prefix="backbone.", drop=(r"^fc\.",), rename=mmcv_to_torchvision
        ),
        license="see the VFS repository",
        description="VFS ResNet-50 (mmaction checkpoint; mmcv ConvModule names converted)",
        **_RN50,
    ),
    PVRSpec(
        name="r3m-rn50",
        paper_name="R3M",
        weights=WeightsSource(
            filename="original_r3m.pt",
            sha256=None,
            urls=("https://pytorch.s3.amazonaws.com/models/rl/r3m/r3m_50.pt",),
            where="the R3M release (github.com/facebookresearch/r3m): original_r3m.pt is what "
            "load_r3m_reproduce('r3m') fetches (Google Drive)",
            notes="the paper's R3M is taken to be original_r3m.pt (the file name of the PVM-Robotics release the "
            "paper's checkpoints match); the direct URL serves r3m_50.pt (load_r3m('resnet50')), same layout, "
            "possibly other weights: results record the file's sha256, so the two stay distinguishable",
        ),
        checkpoint=CheckpointFormat(container=("r3m",), prefix="module.convnet.", drop=(r"^fc\.",)),
        license="MIT",
        description="R3M ResNet-50 (its wrapper's /255 + ImageNet normalisation reproduced here)",
        **_RN50,
    ),
    PVRSpec(
        name="vip-rn50",
        paper_name="VIP",
        weights=WeightsSource(
            filename="vip.pt",
            sha256=None,
            urls=("https://pytorch.s3.amazonaws.com/models/rl/vip/model.pt",),
            where="the VIP release (github.com/facebookresearch/vip; load_vip() saves it as model.pt)",
            notes="upstream names the file model.pt; PVM-Robotics renamed it vip.pt",
        ),
        checkpoint=CheckpointFormat(container=("vip",), prefix="module.convnet."),
        license="CC-BY-NC-4.0",
        description="VIP ResNet-50; global = its 2048 -> 1024 linear head",
        **{**_RN50, "global_dim": 1024, "global_feature": "VIP's 1024-d linear head on the average pool"},
    ),
]

RANDOM_SPECS = [
    PVRSpec(
        name="random-vitb16",
        architecture="vit_base_patch16_224",
        preprocessing=IMAGENET_BICUBIC,
        random_weights=True,
        description="ViT-B/16 with RANDOM weights (ablation)",
        **_VIT,
    ),
    PVRSpec(
        name="random-vits16",
        architecture="vit_small_patch16_224",
        preprocessing=IMAGENET_BICUBIC,
        random_weights=True,
        description="ViT-S/16 with RANDOM weights (ablation)",
        **{**_VIT, "global_dim": 384, "token_dim": 384},
    ),
    PVRSpec(name="random-rn50", random_weights=True, description="ResNet-50 with RANDOM weights (ablation)", **_RN50),
]

for _spec in VIT_SPECS + RN50_SPECS + RANDOM_SPECS:
    register_pvr(_spec)
