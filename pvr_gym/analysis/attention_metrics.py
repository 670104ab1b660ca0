"""Attention as measurements: how much of an AFA head's weight falls on the task, and how spread it is.

The task-relevant region comes from MuJoCo's segmentation rendering of the very frame the policy saw:
the geoms of the robot arm (its gripper included) and of the task's objects, exact and without hand
labels. The scene (floor, table, walls) and the robot's fixed pedestal are not task-relevant. The pixel
mask follows the encoder's resize and crop, then is averaged over each token's cell, so token ``n`` has
``coverage[n]`` in [0, 1] (the share of its cell that is task-relevant).

Per head, for attention ``a`` over ``N`` tokens (summing to 1):

* ``mass = sum_n a_n coverage[n]``: 1 when the head attends only to cells wholly inside the mask; a head
  spreading its weight evenly gets the mask's share of the frame (``uniform_mass``);
* ``entropy = H(a) / log N``: 1 for uniform attention, 0 for a head on a single token.

Examples:
    >>> a = np.array([[0.0, 1.0, 0.0, 0.0]])               # one head on token 1
    >>> attention_mass(a, np.array([0.0, 1.0, 0.5, 0.0])), relative_entropy(a)
    (array([1.]), array([0.]))
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from .attention import policy_env

# MetaWorld's scene bodies (direct children of the world body) and its robot: the arm hangs from
# ``right_arm_base_link`` under ``base``, whose other children are the fixed pedestal, torso and controller box.
SCENE_BODIES = ("world", "tablelink", "RetainingWall")
ROBOT_BODY, ARM_BODY = "base", "right_arm_base_link"


def task_relevant_geoms(model) -> dict[str, np.ndarray]:
    """The geom ids of the arm (gripper included) and of the task's objects in a MetaWorld ``model``.

    Objects are the geoms of every top-level body that is neither the scene (floor, table, walls) nor the
    robot; the arm is the subtree of ``right_arm_base_link``.
    """
    import mujoco

    def name(body: int) -> str:
        return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body) or ""

    def top(body: int) -> int:  # the ancestor just below the world body
        while body > 0 and model.body_parentid[body] > 0:
            body = int(model.body_parentid[body])
        return body

    def under(body: int, ancestor: str) -> bool:
        while body > 0:
            if name(body) == ancestor:
                return True
            body = int(model.body_parentid[body])
        return False

    arm, objects = [], []
    for geom in range(model.ngeom):
        body = int(model.geom_bodyid[geom])
        root = name(top(body)) if body > 0 else "world"
        if root == ROBOT_BODY:
            if under(body, ARM_BODY):
                arm.append(geom)
        elif root not in SCENE_BODIES:
            objects.append(geom)
    if not arm:
        raise ValueError(f"no body named {ARM_BODY!r} under {ROBOT_BODY!r}: not a MetaWorld Sawyer scene")
    return {"arm": np.array(arm, int), "objects": np.array(objects, int)}


def token_coverage(mask: np.ndarray, grid: int, preprocessing=None) -> np.ndarray:
    """The share of each token's cell inside ``mask`` (``[H, W]`` bool), as ``[grid * grid]`` in the
    tokens' row-major order, after the encoder's resize and crop (``preprocessing``; none: the frame as is)."""
    import cv2

    m = mask.astype(np.float32)
    if preprocessing is not None:
        from pvr_gym.encoders.base import resize_crop_box

        (h, w), (top, left) = resize_crop_box(m.shape[0], m.shape[1], preprocessing)
        if (h, w) != m.shape:
            m = cv2.resize(m, (w, h), interpolation=cv2.INTER_AREA)
        m = m[top : top + preprocessing.input_size, left : left + preprocessing.input_size]
    if m.shape[0] % grid == 0 and m.shape[1] % grid == 0:  # exact cell means
        cells = m.reshape(grid, m.shape[0] // grid, grid, m.shape[1] // grid).mean(axis=(1, 3))
    else:
        cells = cv2.resize(m, (grid, grid), interpolation=cv2.INTER_AREA)
    return np.clip(cells, 0.0, 1.0).reshape(-1)


def attention_mass(attention: np.ndarray, coverage: np.ndarray) -> np.ndarray:
    """Per head (rows of ``[heads, N]``), the attention weight inside the task-relevant region."""
    return np.asarray(attention, np.float64) @ np.asarray(coverage, np.float64)


def relative_entropy(attention: np.ndarray) -> np.ndarray:
    """Per head, the entropy of its attention over the ``N`` tokens divided by ``log N`` (1: uniform)."""
    a = np.asarray(attention, np.float64)
    n = a.shape[-1]
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -np.where(a > 0, a * np.log(a), 0.0).sum(-1)
    return h / np.log(n)


@dataclasses.dataclass
class AttentionMetrics:
    """One condition's measurements over its episodes and steps (means), per head."""

    condition: str
    episodes: list[int]
    successes: list[bool]
    steps: int
    mass: list[float]  # per head
    uniform_mass: float  # the mask's mean coverage: what a uniform head would get
    entropy: list[float]  # per head, relative to uniform
    mass_by_group: dict[str, list[float]]  # per head, inside the arm's and the objects' masks alone
    per_episode: list[dict] = dataclasses.field(
        default_factory=list
    )  # seed, success, steps, mass, entropy (head means)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def measure_episode(policy, env_cfg, episode_seed: int) -> dict:
    """Roll ``policy`` out for one episode of ``env_cfg`` and measure every step's attention against the
    segmentation of the frame it saw. Returns per-step ``mass`` / ``entropy`` ``[T, heads]``, group masses,
    ``uniform`` ``[T]`` and ``success``."""
    from pvr_gym.pvr_env.factory import encoder_for

    from .attention import attended_episode

    if env_cfg.token_layout != "cells":
        raise ValueError(
            f"attention over {env_cfg.token_layout} tokens has no place in the frame: needs token_layout='cells'"
        )
    preprocessing = encoder_for(env_cfg).preprocessing  # the shared copy the episode's env encodes with
    out: dict[str, list] = {"mass": [], "entropy": [], "uniform": [], "arm": [], "objects": []}
    groups: dict[str, np.ndarray] = {}

    def measure(_t: int, pixel, att: np.ndarray) -> None:
        if not groups:
            groups.update(task_relevant_geoms(pixel.unwrapped_metaworld.model))
        relevant = np.concatenate([groups["arm"], groups["objects"]])
        seg = pixel.renderer.segmentation(pixel.unwrapped_metaworld.data)  # the frame the policy acted on
        grid = int(round(np.sqrt(att.shape[-1])))
        if grid * grid != att.shape[-1]:
            raise ValueError(f"{att.shape[-1]} tokens are not a square grid: attention has no place in the frame")
        cover = {
            name: token_coverage(np.isin(seg, ids), grid, preprocessing)
            for name, ids in (("all", relevant), *groups.items())
        }
        out["mass"].append(attention_mass(att, cover["all"]))
        out["arm"].append(attention_mass(att, cover["arm"]))
        out["objects"].append(attention_mass(att, cover["objects"]))
        out["entropy"].append(relative_entropy(att))
        out["uniform"].append(float(cover["all"].mean()))

    success = attended_episode(policy, env_cfg, episode_seed, measure, need="attention metrics")
    return {**{k: np.array(v) for k, v in out.items()}, "success": success}


def measure_condition(policy, env_cfg, episode_seeds: list[int], condition: str) -> AttentionMetrics:
    """:func:`measure_episode` over ``episode_seeds``, every step of every episode weighted equally."""
    runs = [measure_episode(policy, env_cfg, s) for s in episode_seeds]

    def mean(key: str) -> list[float]:
        return np.concatenate([r[key] for r in runs]).mean(0).round(6).tolist()

    return AttentionMetrics(
        condition=condition,
        episodes=list(episode_seeds),
        successes=[r["success"] for r in runs],
        steps=int(sum(len(r["uniform"]) for r in runs)),
        mass=mean("mass"),
        uniform_mass=round(float(np.concatenate([r["uniform"] for r in runs]).mean()), 6),
        entropy=mean("entropy"),
        mass_by_group={"arm": mean("arm"), "objects": mean("objects")},
        per_episode=[
            {
                "episode_seed": int(s),
                "success": r["success"],
                "steps": len(r["uniform"]),
                "mass": round(float(r["mass"].mean()), 6),
                "uniform_mass": round(float(r["uniform"].mean()), 6),
                "entropy": round(float(r["entropy"].mean()), 6),
            }
            for s, r in zip(episode_seeds, runs, strict=True)
        ],
    )


def policy_metrics(
    policy_dir: str | Path, task: str, conditions: dict[str, dict], episode_seeds: list[int], **env_options
) -> list[AttentionMetrics]:
    """Measure the saved AFA policy in ``policy_dir`` on ``task`` in each condition (name -> env overrides,
    e.g. ``{"texture-3": {"perturbation": "texture", "level": "3"}}``), over ``episode_seeds``."""
    policy, cfg = policy_env(policy_dir, task, **env_options)
    return [measure_condition(policy, cfg.replace(**kw), episode_seeds, name) for name, kw in conditions.items()]


def format_metrics(rows: list[AttentionMetrics]) -> str:
    """A Markdown table: per condition, each head's mass (and the uniform head's) and entropy."""
    lines = [
        "| condition | successes | mass per head | uniform mass | entropy per head (1 = uniform) |",
        "|---|---:|---|---:|---|",
    ]
    for r in rows:
        mass = " ".join(f"{m:.3f}" for m in r.mass)
        ent = " ".join(f"{e:.3f}" for e in r.entropy)
        lines.append(
            f"| {r.condition} | {sum(r.successes)}/{len(r.successes)} | {mass} | {r.uniform_mass:.3f} | {ent} |"
        )
    return "\n".join(lines)


ATTENTION_FILE = "attention.json"


def measure_results(folder: str | Path, episodes: int = 3, progress=None) -> dict:
    """Measure every AFA policy of a results folder in every condition of its suite, on the first
    ``episodes`` of the suite's test starts (the episodes its records hold), into ``<folder>/attention.json``.

    Resumable: each (task, method, seed, condition) is written as it finishes and never measured twice.
    Each entry records whether its rollouts' successes equal the folder's records of the same starts.
    """
    import json

    from pvr_gym.atomic import atomic_write_text
    from pvr_gym.bench.jobs import all_records
    from pvr_gym.bench.suites import get_suite

    folder = Path(folder)
    meta = json.loads((folder / "meta.json").read_text())
    suite = get_suite(meta["suite"]["name"], meta["suite"]["version"])
    path = folder / ATTENTION_FILE
    data = json.loads(path.read_text()) if path.exists() else {"suite": meta["suite"]["hash"], "entries": []}
    if data["suite"] != meta["suite"]["hash"]:
        raise ValueError(f"{path} measures another suite ({data['suite'][:12]}); move it away to remeasure")
    done = {(e["task"], e["method"], e["seed"], e["condition"]) for e in data["entries"]}
    outcome = {
        (r["task"], r["method"], r["seed"], r["condition"], r["episode_seed"]): r["success"]
        for r in all_records(folder)
    }
    for task in suite.tasks:
        for method in (m for m in suite.methods if m.head == "afa"):
            for seed in suite.seeds:
                pdir = folder / "policies" / task / method.name / f"seed{seed}"
                if not (pdir / "policy.json").exists():
                    continue
                todo = [c for c in suite.conditions if (task, method.name, seed, c.name) not in done]
                if not todo:
                    continue
                policy, cfg = policy_env(pdir, task)
                starts = suite.episode_seeds(seed)[:episodes]
                for c in todo:
                    m = measure_condition(policy, cfg.replace(**c.env_overrides), starts, c.name)
                    recorded = [outcome.get((task, method.name, seed, c.name, s)) for s in starts]
                    entry = {"task": task, "method": method.name, "seed": seed, **m.to_dict()}
                    entry["matches_records"] = recorded == m.successes
                    data["entries"].append(entry)
                    atomic_write_text(path, json.dumps(data, indent=1))
                    if progress is not None:
                        progress(
                            f"{task} {method.name} s{seed} {c.name}: mass {np.mean(m.mass):.3f} "
                            f"(uniform {m.uniform_mass:.3f}), entropy {np.mean(m.entropy):.3f}"
                        )
    return data


def attention_vs_success(folder: str | Path) -> list[dict]:
    """Spearman correlations of the measured attention with success, from a folder's ``attention.json``
    and its records: per policy (attention and success over the perturbed conditions pooled; the drop is
    clean minus perturbed success), per (policy, perturbed condition), and per measured perturbed episode
    (its own attention against its own success). Each row has ``n`` and a 95% interval
    (:func:`pvr_gym.bench.stats.spearman`); the last two units share policies, so theirs are not independent."""
    import json

    from pvr_gym.bench.jobs import all_records
    from pvr_gym.bench.stats import spearman

    folder = Path(folder)
    entries = json.loads((folder / ATTENTION_FILE).read_text())["entries"]
    wins: dict[tuple, list[bool]] = {}
    for r in all_records(folder):
        wins.setdefault((r["task"], r["method"], r["seed"], r["condition"]), []).append(bool(r["success"]))

    def rate(key: tuple) -> float | None:
        return float(np.mean(wins[key])) if key in wins else None

    measures = {
        "mass": lambda e: float(np.mean(e["mass"])),
        "mass / uniform": lambda e: float(np.mean(e["mass"])) / e["uniform_mass"],
        "entropy": lambda e: float(np.mean(e["entropy"])),
    }
    policies = sorted({(e["task"], e["method"], e["seed"]) for e in entries})
    rows = []
    for name, value in measures.items():
        per_policy, per_cell = [], []
        for p in policies:
            perturbed = [e for e in entries if (e["task"], e["method"], e["seed"]) == p and e["condition"] != "clean"]
            success = [rate((*p, e["condition"])) for e in perturbed]
            clean = rate((*p, "clean"))
            rates = [x for x in success if x is not None]
            if not perturbed or len(rates) < len(success) or clean is None:
                continue
            per_policy.append((np.mean([value(e) for e in perturbed]), np.mean(rates), clean - np.mean(rates)))
            per_cell += [(value(e), s) for e, s in zip(perturbed, rates, strict=True)]
        if per_policy:
            x, succ, drop = zip(*per_policy, strict=True)
            rows.append({"measure": name, "outcome": "perturbed success", "unit": "policy", **spearman(x, succ)})
            rows.append({"measure": name, "outcome": "drop (clean - perturbed)", "unit": "policy", **spearman(x, drop)})
        if per_cell:
            x, succ = zip(*per_cell, strict=True)
            rows.append(
                {"measure": name, "outcome": "perturbed success", "unit": "policy x condition", **spearman(x, succ)}
            )
        episodes = [
            (value({**ep, "mass": [ep["mass"]], "entropy": [ep["entropy"]]}), float(ep["success"]))
            for e in entries
            if e["condition"] != "clean"
            for ep in e.get("per_episode", [])
        ]
        if episodes:
            x, succ = zip(*episodes, strict=True)
            rows.append({"measure": name, "outcome": "perturbed success", "unit": "episode", **spearman(x, succ)})
    return rows


def format_entries(entries: list[dict]) -> str:
    """A Markdown table of a folder's measurements: per policy and condition, the heads' mean mass (and
    the uniform head's), mean entropy and the measured episodes' successes."""
    lines = [
        "| task | method | seed | condition | mass (mean of heads) | uniform | mass / uniform | entropy | successes |",
        "|---|---|---:|---|---:|---:|---:|---:|---:|",
    ]
    for e in entries:
        mass = float(np.mean(e["mass"]))
        lines.append(
            f"| {e['task']} | {e['method']} | {e['seed']} | {e['condition']} | {mass:.3f} | {e['uniform_mass']:.3f} | "
            f"{mass / e['uniform_mass']:.2f} | {float(np.mean(e['entropy'])):.3f} | "
            f"{sum(e['successes'])}/{len(e['successes'])} |"
        )
    return "\n".join(lines)


def format_correlations(rows: list[dict]) -> str:
    """A Markdown table of :func:`attention_vs_success`."""
    lines = ["| attention measure | outcome | unit | n | Spearman rho [95% CI] |", "|---|---|---|---:|---|"]
    for r in rows:
        if r["rho"] is None:
            cell = "- (constant or too few)"
        elif r["interval"] is None:
            cell = f"{r['rho']:+.2f}"
        else:
            cell = f"{r['rho']:+.2f} [{r['interval'][0]:+.2f}, {r['interval'][1]:+.2f}]"
        lines.append(f"| {r['measure']} | {r['outcome']} | {r['unit']} | {r['n']} | {cell} |")
    return "\n".join(lines)
