"""No code runs from a weights file that no full sha256 vouches for, on any load path.

Each attack plants a payload whose only effect is to create a marker file; every test asserts the
marker is absent afterwards and that the refusal explains itself and names the way out.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import pathlib
import posix
import subprocess

import gymnasium as gym
import pytest
import timm
import torch

from pvr_gym import encoders
from pvr_gym.encoders import UnsafePickleError, WeightsChecksumError
from pvr_gym.encoders.registry import _REGISTRY
from pvr_gym.encoders.weights import sha256_file

SMALL_RN = {"layers": [1, 1, 1, 1]}
MESSAGE = r"could not be read as plain tensors.*allow_unsafe_pickle=True \(encoders.load, gym.make"


class _Call:
    """A pickle whose loading calls ``fn(*args)``: what a hostile checkpoint carries."""

    def __init__(self, fn, *args):
        self.fn, self.args = fn, args

    def __reduce__(self):
        return (self.fn, self.args)


def _rn50_state() -> dict[str, torch.Tensor]:
    torch.manual_seed(0)
    return timm.create_model("resnet50", pretrained=False, num_classes=0, **SMALL_RN).state_dict()


def _hostile(path: pathlib.Path, payload) -> pathlib.Path:
    """A MoCo-style checkpoint (``state_dict`` under ``module.encoder_q.``) with a payload beside it."""
    state = {f"module.encoder_q.{k}": v for k, v in _rn50_state().items()}
    torch.save({"state_dict": state, "arch": "resnet50", "hook": payload}, path)
    return path


@pytest.fixture
def forged_moco_prefix(monkeypatch):
    """Register mocov2-rn50 with the md5 prefix of whatever file the test passes: a forged prefix."""

    def forge(path: pathlib.Path) -> None:
        spec = _REGISTRY["mocov2-rn50"]
        md5 = hashlib.md5(path.read_bytes(), usedforsecurity=False).hexdigest()
        weights = dataclasses.replace(spec.weights, md5_prefix=md5[:8], size=None)
        monkeypatch.setitem(_REGISTRY, "mocov2-rn50", dataclasses.replace(spec, weights=weights))

    return forge


@pytest.mark.parametrize(
    "make_payload",
    [
        lambda m: _Call(pathlib.Path.touch, pathlib.Path(m)),
        lambda m: _Call(os.system, f"touch {m}"),
        lambda m: _Call(posix.system, f"touch {m}"),
        lambda m: _Call(subprocess.call, ["touch", str(m)]),
    ],
    ids=["pathlib", "os.system", "posix.system", "subprocess"],
)
def test_payloads_never_run_from_an_unverified_file(make_payload, tmp_path, pvr_home):
    marker = tmp_path / "payload-ran"
    path = tmp_path / "original_r3m.pt"  # R3M: no registered hash (trust on first use)
    torch.save(
        {"r3m": {f"module.convnet.{k}": v for k, v in _rn50_state().items()}, "hook": make_payload(marker)}, path
    )
    for kwargs in ({}, {"allow_custom_weights": True}):
        with pytest.raises(UnsafePickleError, match=MESSAGE):
            encoders.load("r3m-rn50", weights=path, arch_kwargs=SMALL_RN, **kwargs)
    with pytest.raises(encoders.WeightsLayoutError, match="could not be read as plain tensors"):
        encoders.import_weights("r3m-rn50", path, arch_kwargs=SMALL_RN)
    assert not marker.exists() and not (pvr_home / "weights" / "r3m-rn50").exists()


def test_a_forged_hash_prefix_grants_no_unpickling(tmp_path, pvr_home, forged_moco_prefix):
    marker = tmp_path / "payload-ran"
    path = _hostile(tmp_path / "moco_v2_800ep_pretrain.pth.tar", _Call(pathlib.Path.touch, marker))
    forged_moco_prefix(path)
    assert encoders.weights.check(path, encoders.get_spec("mocov2-rn50").weights, "mocov2-rn50")[1] == "prefix"
    with pytest.raises(UnsafePickleError, match=MESSAGE):
        encoders.load("mocov2-rn50", weights=path, arch_kwargs=SMALL_RN)
    # Import no longer skips the layout check for a prefix match, and pins nothing it refused.
    with pytest.raises(encoders.WeightsLayoutError, match="could not be read as plain tensors"):
        encoders.import_weights("mocov2-rn50", path, arch_kwargs=SMALL_RN)
    assert not (pvr_home / "weights" / "mocov2-rn50").exists()
    for make in ("PVR-BinPicking-v0",):
        with pytest.raises(UnsafePickleError, match=MESSAGE):
            gym.make(make, pvr="mocov2-rn50", pvr_weights=str(path), runtime="torch")
        with pytest.raises(UnsafePickleError, match=MESSAGE):
            gym.make_vec(make, num_envs=1, pvr="mocov2-rn50", pvr_weights=str(path), runtime="torch")
    assert not marker.exists()


def test_a_genuine_prefix_file_loads_weights_only_and_import_pins_its_full_hash(tmp_path, pvr_home, forged_moco_prefix):
    import argparse

    path = tmp_path / "moco_v2_800ep_pretrain.pth.tar"
    state = {f"module.encoder_q.{k}": v for k, v in _rn50_state().items()}
    torch.save({"state_dict": state, "arch": "resnet50", "args": argparse.Namespace(lr=0.03)}, path)
    forged_moco_prefix(path)  # the file's real prefix: as for an untouched upstream file
    enc = encoders.load("mocov2-rn50", weights=path, arch_kwargs=SMALL_RN)  # weights_only + Namespace allowed
    assert enc.weights_status == "prefix"
    _, digest, status = encoders.import_weights("mocov2-rn50", path, arch_kwargs=SMALL_RN)
    assert status == "pinned" and digest == sha256_file(path)
    assert encoders.load("mocov2-rn50", arch_kwargs=SMALL_RN).weights_status == "pinned"


class _Scripted(torch.nn.Module):
    """A TorchScript module whose ``__setstate__`` (run by torch.jit.load) prints a marker."""

    def __init__(self):
        super().__init__()
        self.w = torch.zeros(2)

    @torch.jit.export
    def __getstate__(self) -> tuple[torch.Tensor, bool]:
        return (self.w, self.training)

    @torch.jit.export
    def __setstate__(self, state: tuple[torch.Tensor, bool]) -> None:
        print("PVR_GYM_PAYLOAD_RAN")
        self.w = state[0]
        self.training = state[1]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.w


def test_a_torchscript_archive_is_not_opened_before_the_trust_decision(tmp_path, pvr_home, capfd):
    path = tmp_path / "ViT-B-16.pt"
    torch.jit.save(torch.jit.script(_Scripted()), str(path))
    torch.jit.load(str(path))  # the payload is real: loading it runs __setstate__ ...
    assert "PVR_GYM_PAYLOAD_RAN" in capfd.readouterr().out
    with pytest.raises(WeightsChecksumError):  # ... no unverified load path opens it: not the registered file,
        encoders.load("clip-vitb16", weights=path)
    with pytest.raises(UnsafePickleError, match="TorchScript"):  # and accepted as custom, still not opened
        encoders.load("clip-vitb16", weights=path, allow_custom_weights=True)
    with pytest.raises(UnsafePickleError, match="TorchScript"):
        gym.make("PVR-BinPicking-v0", pvr="clip-vitb16", pvr_weights=str(path), allow_custom_weights=True)
    assert "PVR_GYM_PAYLOAD_RAN" not in capfd.readouterr().out


def _same_size(path: pathlib.Path, size: int, state: dict, payload) -> None:
    """Write ``{"r3m": state, "hook": payload, "pad": bytes}`` padded to exactly ``size`` bytes."""
    pad = 0
    for _ in range(50):
        torch.save({"r3m": state, "hook": payload, "pad": torch.zeros(pad, dtype=torch.uint8)}, path)
        diff = size - path.stat().st_size
        if diff == 0:
            return
        pad = max(0, pad + diff)
    raise AssertionError("could not match the size")


def test_a_same_size_same_mtime_swap_of_a_pinned_file_is_caught(tmp_path, pvr_home):
    marker = tmp_path / "payload-ran"
    state = {f"module.convnet.{k}": v for k, v in _rn50_state().items()}
    src = tmp_path / "original_r3m.pt"
    torch.save({"r3m": state, "pad": torch.zeros(4096, dtype=torch.uint8)}, src)
    dest, digest, status = encoders.import_weights("r3m-rn50", src, arch_kwargs=SMALL_RN)
    assert status == "pinned"
    assert encoders.load("r3m-rn50", arch_kwargs=SMALL_RN).weights_status == "pinned"  # hashed and memoised
    st = dest.stat()
    _same_size(dest, st.st_size, state, _Call(pathlib.Path.touch, marker))
    os.utime(dest, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert (dest.stat().st_size, dest.stat().st_mtime_ns) == (st.st_size, st.st_mtime_ns)
    assert sha256_file(dest) != digest  # the memo does not hand back the old hash
    with pytest.raises(WeightsChecksumError, match="pinned locally"):
        encoders.load("r3m-rn50", arch_kwargs=SMALL_RN)
    assert not marker.exists()


def test_the_named_way_out_exists_at_gym_make(tmp_path, pvr_home):
    marker = tmp_path / "payload-ran"
    path = _hostile(tmp_path / "moco_v2_800ep_pretrain.pth.tar", _Call(pathlib.Path.touch, marker))
    with pytest.raises(KeyError):  # unpickled (the opt-in is accepted), then refused: the small test network
        gym.make(
            "PVR-BinPicking-v0",
            pvr="mocov2-rn50",
            pvr_weights=str(path),
            allow_custom_weights=True,
            allow_unsafe_pickle=True,
            runtime="torch",
        )
    assert marker.exists()  # the explicit opt-in did what it says


def test_every_registered_hash_names_its_source():
    for spec in encoders.list():
        if spec.name.startswith("test-"):  # registered by other tests
            continue
        w = spec.weights
        if w is not None and (w.sha256 or w.sha256_prefix or w.md5_prefix):
            assert w.hash_source, f"{spec.name}: a registered hash without a stated source"


def test_a_file_swapped_between_hash_and_load_is_never_loaded(tmp_path, monkeypatch):
    """The race of two opens: the file is verified, then replaced by a payload before the builder reads
    it. The load must use the bytes that were hashed (no payload runs, the genuine weights load)."""
    good = tmp_path / "moco.pth.tar"
    torch.save({"state_dict": {f"module.encoder_q.{k}": v for k, v in _rn50_state().items()}}, good)
    spec = _REGISTRY["mocov2-rn50"]
    digest = sha256_file(good)
    weights = dataclasses.replace(spec.weights, sha256=digest, sha256_prefix=None, md5_prefix=None, size=None)
    monkeypatch.setitem(_REGISTRY, "mocov2-rn50", dataclasses.replace(spec, weights=weights))
    marker = tmp_path / "pwned"
    real_check = encoders.check

    def check_then_swap(*args, **kwargs):
        out = real_check(*args, **kwargs)  # verified as registered: a full-hash match is trusted to unpickle
        _hostile(good, _Call(posix.system, f"touch {marker}"))  # the attacker wins the race
        return out

    monkeypatch.setattr(encoders, "check", check_then_swap)
    enc = encoders.load("mocov2-rn50", weights=good, arch_kwargs=SMALL_RN)
    assert not marker.exists()
    assert enc.weights_sha256 == digest and enc.weights_status == "registered"
    assert sha256_file(good) != digest  # the file on disk did change under the load
