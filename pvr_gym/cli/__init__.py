"""The ``pvr-gym`` command line.

Examples::

    pvr-gym bench                      # the main job: the quick suite on the offline default PVR
    pvr-gym bench --suite paper --pvr dinov2-vitb14 --device cuda
    pvr-gym report results/quick-efficientnet-lite2
    pvr-gym demo                       # scripted expert in PVR-BinPicking-TE-v0 + throughput table
    pvr-gym throughput --num-envs 4 --render-profile fast
    pvr-gym envs                       # the registered env ids
    pvr-gym gallery --task all --perturbation all --out gallery.png
    pvr-gym pvr list                   # the PVR zoo and whether weights are present

One module per command group, each with ``register(subparsers)`` and thin handlers that build the
library's own configs and call one library function.
"""

from __future__ import annotations

import argparse
import os
import sys

from . import analysis, bench, data, explore, leaderboard, pvr, train

GROUPS = (explore, data, train, bench, analysis, leaderboard, pvr)  # the order of `pvr-gym --help`


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pvr-gym", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for group in GROUPS:
        group.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        code = args.func(args)
        sys.stdout.flush()  # a reader that left shows here, inside the handler, not at interpreter exit
    except BrokenPipeError:
        # `pvr-gym ... | head`: the reader left. Point stdout at /dev/null so the interpreter's final flush
        # does not raise again, and end quietly with the shell's status for SIGPIPE.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except (ValueError, TypeError, FileNotFoundError, KeyError, ImportError, RuntimeError) as exc:
        # Bad input: say what was wrong and what is valid, without a traceback (PVR_GYM_DEBUG=1 shows it).
        if os.environ.get("PVR_GYM_DEBUG"):
            raise
        print(f"pvr-gym: error: {exc}", file=sys.stderr)
        return 2
    return code if isinstance(code, int) else 0


if __name__ == "__main__":
    sys.exit(main())
