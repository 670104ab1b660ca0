"""What several command groups share: progress lines, comma lists, the demo-set options."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..defaults import DEFAULT_PVR, DEFAULT_RENDER_PROFILE

RUNTIMES = ("auto", "torch", "onnx")
UNSAFE_PICKLE_HELP = (
    "fully unpickle an unverified checkpoint that holds more than tensors (runs any code it contains: "
    "only for files you trust); its hash is then pinned"
)


def bounded(kind: type, lo: float, hi: float):
    """An argparse ``type`` for a number in ``[lo, hi]``: anything else (NaN, inf, 0 where 1 is the least,
    a size that would not fit in memory) is refused before any work starts, naming the value and the range.

    >>> bounded(int, 1, 64)("4")
    4
    """

    def parse(text: str):
        import math

        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        if isinstance(value, float) and not math.isfinite(value) or not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{text} is out of range: valid {_num(lo)} .. {_num(hi)}")
        return value

    parse.__name__ = f"{kind.__name__} in [{_num(lo)}, {_num(hi)}]"
    return parse


def _num(x: float) -> str:
    return f"{int(x):,}" if float(x).is_integer() else f"{x:g}"


def folder(text: str) -> str:
    """An argparse ``type`` for a folder to read or write: not empty, and not a file already there."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path is no folder (it would mean the current folder)")
    if Path(text).exists() and not Path(text).is_dir():
        raise argparse.ArgumentTypeError(f"{text}: a file is there; give a folder")
    return text


def output_file(text: str) -> str:
    """An argparse ``type`` for a file to write: not empty, not a folder, in a folder that exists or can be made."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path is no file name")
    p = Path(text)
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: a folder is there; give a file name")
    parent = next((a for a in p.resolve().parents if a.exists()), None)
    if parent is not None and not parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: {parent} is a file, so no file can be written under it")
    return text


def nonempty(text: str) -> str:
    """An argparse ``type`` for a name (a camera, a board folder): not empty or blank."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty value is not allowed here")
    return text


# Bounds that fit a machine: what the CLI refuses before starting (the library checks the same in configs).
SEED = bounded(int, 0, 2**32 - 1)  # numpy's and MetaWorld's seeds are unsigned 32-bit
IMAGE_SIZE = bounded(int, 16, 1024)
NUM_ENVS = bounded(int, 1, 64)
EPISODES = bounded(int, 1, 100_000)
SECONDS = bounded(float, 0.1, 3600)


def say(msg: str) -> None:
    """A progress line on stderr (stdout stays the command's result)."""
    print(f"  {msg}", file=sys.stderr, flush=True)


def csv(text: str | None, kind=str, option: str = ""):
    """``"a, b"`` -> ``["a", "b"]`` (``None`` stays ``None``); ``kind=int`` names ``option`` when a value is no integer."""
    if text is None:
        return None
    try:
        return [kind(x.strip()) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"{option} takes comma-separated integers, got {text!r}") from None


def add_demo_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", default="BinPicking")
    p.add_argument("--n", type=bounded(int, 1, 10_000), default=25, help="successful demos")
    p.add_argument("--camera", type=nonempty, default=None)
    p.add_argument("--size", type=IMAGE_SIZE, default=None, help="image size (default: the task table's)")
    p.add_argument("--render-profile", default=DEFAULT_RENDER_PROFILE)
    p.add_argument("--stop", default="success", help="success (end at first success) or horizon")
    p.add_argument("--root", type=folder, default=None, help="demo root (default $PVR_GYM_HOME/demos)")


def add_encoder_args(p: argparse.ArgumentParser, runtime_default: str | None = "auto") -> None:
    p.add_argument("--pvr", default=DEFAULT_PVR, help="encoder name (see `pvr-gym pvr list`)")
    p.add_argument("--device", default="cpu", help="encoder device: cpu, cuda, cuda:1, ...")
    p.add_argument("--runtime", default=runtime_default, choices=RUNTIMES, help="encoder backbone runtime")


def demo_set(args: argparse.Namespace, task: str | None = None):
    """The demo set the ``add_demo_args`` options name (collected or completed if needed)."""
    from ..data import collect_demos

    return collect_demos(
        task or args.task,
        n=args.n,
        camera=args.camera,
        image_size=args.size,
        render_profile=args.render_profile,
        stop=args.stop,
        root=args.root,
        progress=say,
        workers=getattr(args, "workers", None),
    )
