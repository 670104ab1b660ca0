"""OpenMP's idle-thread policy, chosen before torch loads its OpenMP runtime.

PyTorch's CPU kernels run on an OpenMP pool whose idle threads busy-wait for the next parallel
region by default. In pvr-gym the next thing to run after a torch op is usually not torch: ONNX
Runtime's encoder sessions (after the preprocessing) or the render workers (after the policy). The
spinning threads then take a core from them. Sleeping instead (``OMP_WAIT_POLICY=PASSIVE``) changes
no result (work is split among threads the same way; only idle threads behave differently) and
measured here: the quick suite's evaluation 96 -> 80 s, the encoder alone at batch 4 on ONNX Runtime
79.6 -> 97.5 img/s, BC training unchanged (docs/performance.md, "Encoder runtime").

The setting is read once, when the OpenMP library loads (on ``import torch``), so it must be made
before: ``import pvr_gym`` does it first thing. A value the user set is kept (``OMP_WAIT_POLICY=ACTIVE``
restores spinning).
"""

from __future__ import annotations

import os
import sys

WAIT_POLICY = "PASSIVE"
# Read when this module is imported, which ``import pvr_gym`` does before anything else: torch was
# already loaded with no policy in the environment, so this process keeps spinning.
torch_was_loaded_first = "torch" in sys.modules and "OMP_WAIT_POLICY" not in os.environ


def prefer_passive_omp_wait() -> str:
    """Set ``OMP_WAIT_POLICY`` to ``PASSIVE`` unless it is set; returns the policy in the environment.

    Torch imported earlier keeps the policy it loaded with (child processes started later, such as
    the render workers, still get this one); :data:`torch_was_loaded_first` records that.

    >>> prefer_passive_omp_wait() == os.environ["OMP_WAIT_POLICY"]
    True
    """
    return os.environ.setdefault("OMP_WAIT_POLICY", WAIT_POLICY)
