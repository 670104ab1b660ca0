"""``pvr-gym probe``: how temporally entangled a PVR is, measured on expert demos without training a policy.

The paper's Figure 1 shows R3M features of a Bin Picking demo where the descent and the ascent overlap:
frames at different stages of the task get similar features, so a policy that sees only the feature
cannot tell which stage it is in. The probe measures that on held-out demo episodes:

- ``nn_phase_error``: for each held-out frame, the phase distance ``|t/T - t'/T'|`` to its nearest
  neighbour among the other (training) episodes' frames. 0 = the nearest frame is always at the same
  stage; ~0.33 = unrelated (the mean distance of two uniform phases).
- ``phase_r2``: R^2 of a ridge-regression probe from the feature to the phase (1 = the phase is a
  linear function of the feature).
- ``knn_action_mse`` and ``knn_action_mse_te``: the MSE of the expert action predicted as the mean
  action of the k nearest training frames, from the feature alone and from the feature + the temporal
  encoding (the thing BC suffers from, and what TE fixes). The two blocks are weighted equally: each is
  standardised on the training frames and scaled to unit mean squared norm.

Features are standardised per dimension on the training episodes first, so PVRs of any scale compare.

Examples:
    >>> scores = probe_scores([f0, f1, f2, f3], [a0, a1, a2, a3], held_out=1)
    >>> scores["nn_phase_error"], scores["phase_r2"]
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

SCORES = ("nn_phase_error", "phase_r2", "knn_action_mse", "knn_action_mse_te")


def phases(n_frames: int) -> np.ndarray:
    """Phase ``t / (n - 1)`` of each of an episode's ``n`` frames (0 at the start, 1 at the end)."""
    return np.arange(n_frames) / max(n_frames - 1, 1)


def _standardize(train: np.ndarray, *others: np.ndarray) -> list[np.ndarray]:
    mean, std = train.mean(0), train.std(0) + 1e-6
    dim = train.shape[1]
    # unit mean squared norm per block, so blocks of different widths weigh the same in a distance
    return [(x - mean) / std / np.sqrt(dim) for x in (train, *others)]


def _nearest(query: np.ndarray, bank: np.ndarray, k: int, chunk: int = 1024) -> np.ndarray:
    """Indices of the ``k`` nearest rows of ``bank`` for each row of ``query`` (squared L2)."""
    bank_sq = (bank**2).sum(1)
    out = []
    for i in range(0, len(query), chunk):
        q = query[i : i + chunk]
        d = bank_sq[None] - 2 * q @ bank.T
        idx = np.argpartition(d, kth=min(k, len(bank)) - 1, axis=1)[:, :k]
        order = np.take_along_axis(d, idx, 1).argsort(1)
        out.append(np.take_along_axis(idx, order, 1))
    return np.concatenate(out)


def probe_scores(
    features: Sequence[np.ndarray],
    actions: Sequence[np.ndarray],
    held_out: int | None = None,
    k: int = 5,
    ridge: float = 1.0,
    te: Callable[[np.ndarray], np.ndarray] | None = None,
) -> dict[str, Any]:
    """The probe's scores (see module docstring) for one PVR.

    Args:
        features: per episode, ``[T_i + 1, D]`` features of its frames (the last one after the last action).
        actions: per episode, ``[T_i, A]`` expert actions.
        held_out: how many episodes (the last ones) are scored against the others; default 20%, >= 1.
        k: neighbours for the action estimate.
        ridge: L2 penalty of the phase probe (on standardised features).
        te: the temporal encoding of steps ``t`` (default: the envs' default TE).
    """
    n = len(features)
    if n < 2 or len(actions) != n:
        raise ValueError(
            f"need >= 2 episodes with one action array each, got {n} feature and {len(actions)} action arrays"
        )
    held_out = max(1, round(0.2 * n)) if held_out is None else held_out
    if not 1 <= held_out < n:
        raise ValueError(f"held_out must be in 1..{n - 1}, got {held_out}")
    if te is None:
        from pvr_gym.pvr_env.temporal import temporal_encoding

        te = temporal_encoding
    train_idx, test_idx = range(n - held_out), range(n - held_out, n)

    def stack(idx, with_last: bool):
        f = [np.asarray(features[i], np.float32)[: None if with_last else len(actions[i])] for i in idx]
        t = [np.arange(len(x)) for x in f]
        ph = [phases(len(features[i]))[: len(x)] for i, x in zip(idx, f, strict=True)]
        return np.concatenate(f), np.concatenate(t), np.concatenate(ph)

    f_tr, t_tr, ph_tr = stack(train_idx, True)
    f_te, t_te, ph_te = stack(test_idx, True)
    z_tr, z_te = _standardize(f_tr, f_te)

    nn = _nearest(z_te, z_tr, 1)[:, 0]
    nn_phase_error = float(np.abs(ph_te - ph_tr[nn]).mean())

    x_tr = np.c_[z_tr, np.ones(len(z_tr))]
    w = np.linalg.solve(x_tr.T @ x_tr + ridge * np.eye(x_tr.shape[1]), x_tr.T @ ph_tr)
    pred = np.c_[z_te, np.ones(len(z_te))] @ w
    phase_r2 = float(1 - ((ph_te - pred) ** 2).sum() / ((ph_te - ph_te.mean()) ** 2).sum())

    fa_tr, ta_tr, _ = stack(train_idx, False)
    fa_te, ta_te, _ = stack(test_idx, False)
    a_tr = np.concatenate([np.asarray(actions[i], np.float32) for i in train_idx])
    a_te = np.concatenate([np.asarray(actions[i], np.float32) for i in test_idx])
    za_tr, za_te = _standardize(fa_tr, fa_te)

    def knn_mse(q: np.ndarray, bank: np.ndarray) -> float:
        idx = _nearest(q, bank, k)
        return float(((a_tr[idx].mean(1) - a_te) ** 2).mean())

    e_tr, e_te = _standardize(np.asarray(te(ta_tr), np.float32), np.asarray(te(ta_te), np.float32))
    return {
        "nn_phase_error": nn_phase_error,
        "phase_r2": phase_r2,
        "knn_action_mse": knn_mse(za_te, za_tr),
        "knn_action_mse_te": knn_mse(np.c_[za_te, e_te], np.c_[za_tr, e_tr]),
        "train_episodes": len(train_idx),
        "held_out_episodes": held_out,
        "frames": int(len(f_tr) + len(f_te)),
        "k": k,
    }


def pca_2d(features: Sequence[np.ndarray]) -> tuple[list[np.ndarray], np.ndarray]:
    """Each episode's frames projected on the first two principal components of all frames, and the
    share of variance they explain."""
    allf = np.concatenate([np.asarray(f, np.float64) for f in features])
    mean = allf.mean(0)
    _, s, vt = np.linalg.svd(allf - mean, full_matrices=False)
    var = s**2 / (s**2).sum()
    return [(np.asarray(f, np.float64) - mean) @ vt[:2].T for f in features], var[:2]


def plot_pca(panels: Mapping[str, Sequence[np.ndarray]], path: str | Path, task: str, episodes: int = 3) -> Path:
    """Figure 1 as a tool: per PVR, ``episodes`` demos on the first two PCs, coloured by phase."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(panels)
    fig, axes = plt.subplots(1, len(names), figsize=(4.4 * len(names), 4), squeeze=False, layout="constrained")
    sc = None
    for ax, name in zip(axes[0], names, strict=True):
        proj, var = pca_2d(panels[name])
        for p in proj[:episodes]:
            ax.plot(p[:, 0], p[:, 1], color="0.8", lw=0.8, zorder=1)
            sc = ax.scatter(p[:, 0], p[:, 1], c=phases(len(p)), cmap="viridis", s=9, vmin=0, vmax=1, zorder=2)
            ax.scatter(p[:1, 0], p[:1, 1], marker="o", facecolors="none", edgecolors="k", s=40, zorder=3)
        ax.set_title(name, fontsize=10)
        ax.set_xlabel(f"PC1 ({100 * var[0]:.0f}%)")
        ax.set_ylabel(f"PC2 ({100 * var[1]:.0f}%)")
    fig.suptitle(f"{task}: demo features on their first two principal components (circle: start)", fontsize=10)
    if sc is not None:
        fig.colorbar(sc, ax=axes[0].tolist(), label="phase t / T", shrink=0.8)
    from pvr_gym.figures import save_figure

    return save_figure(fig, path, tight=False)


def format_table(rows: dict[str, dict[str, Any]]) -> str:
    lines = [
        "| PVR | NN phase error (lower: less entangled) | phase R^2 | k-NN action MSE | + TE | frames |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name, s in rows.items():
        lines.append(
            f"| {name} | {s['nn_phase_error']:.3f} | {s['phase_r2']:.3f} | {s['knn_action_mse']:.4f} "
            f"| {s['knn_action_mse_te']:.4f} | {s['frames']} |"
        )
    return "\n".join(lines)


def run_probe(
    task: str,
    pvrs: Sequence[str],
    demos: int = 25,
    out: str | Path = "probe",
    render_profile: str = "fast",
    image_size: int | None = None,
    device: str = "cpu",
    held_out: int | None = None,
    k: int = 5,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Collect (or reuse) ``demos`` expert demos of ``task``, encode them with each PVR (through the
    caches), score them, and write ``probe.json`` and ``pca.png`` under ``out``."""
    import json
    import time

    from pvr_gym import encoders
    from pvr_gym.atomic import atomic_write_text
    from pvr_gym.data import collect_demos, extract_features

    say = progress or (lambda _m: None)
    for name in pvrs:
        encoders.get_spec(name)  # unknown names fail before any work
    demo_set = collect_demos(task, n=demos, render_profile=render_profile, image_size=image_size, progress=say)
    episodes = list(demo_set.episodes())
    actions = [ep["actions"] for ep in episodes]
    rows, panels = {}, {}
    for name in pvrs:
        t0 = time.perf_counter()
        enc = encoders.load(name, device=device)
        cache = extract_features(demo_set, enc, progress=say)
        feats = [np.asarray(cache.global_[cache.episode_slice(i)], np.float32) for i in range(len(episodes))]
        rows[name] = {**probe_scores(feats, actions, held_out=held_out, k=k), "seconds": time.perf_counter() - t0}
        panels[name] = feats
        say(f"probed {name} in {rows[name]['seconds']:.0f} s")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    result = {"task": task, "demos": len(episodes), "render_profile": render_profile, "scores": rows}
    atomic_write_text(out / "probe.json", json.dumps(result, indent=1))
    plot_pca(panels, out / "pca.png", task)
    return result
