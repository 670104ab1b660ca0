import mujoco
import numpy as np
import pytest

from pvr_gym.envs import PAPER_TASKS, MetaWorldPixelEnv
from pvr_gym.envs.perturbations import PERTURBATIONS, PerturbationSet, _object_geoms, parse_perturbation
from pvr_gym.envs.textures import TEXTURE_FAMILIES, make_texture

FAST = {"render_profile": "fast"}


def _frame_and_seg(task, perturbation, seed=0, **kw):
    env = MetaWorldPixelEnv(task, perturbation=perturbation, **FAST, **kw)
    obs, info = env.reset(seed=seed)
    seg = env.renderer.segmentation(env.unwrapped_metaworld.data)
    model = env.unwrapped_metaworld.model
    env.close()
    return obs["image"].astype(int), seg, model, info


def _geoms_of_material(model, names):
    ids = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_MATERIAL, n) for n in names}
    return [g for g in range(model.ngeom) if model.geom_matid[g] in ids]


@pytest.mark.parametrize(
    "name, region",
    [
        ("texture", lambda m: _geoms_of_material(m, ["table_wood"])),
        ("floor", lambda m: _geoms_of_material(m, ["basic_floor"])),
        ("wall", lambda m: _geoms_of_material(m, ["wall_metal"])),
        ("color", _object_geoms),
    ],
)
def test_perturbation_changes_only_its_region(name, region):
    clean, seg, model, _ = _frame_and_seg("BinPicking", None)
    pert, seg2, _, info = _frame_and_seg("BinPicking", name)
    np.testing.assert_array_equal(seg, seg2)  # geometry and camera untouched
    inside = np.isin(seg, region(model))
    assert inside.any()
    changed = np.abs(pert - clean).sum(-1) > 0
    assert changed[inside].mean() > 0.3, "the perturbation barely changed its region"
    assert not changed[~inside].any(), "pixels outside the perturbed region changed"
    assert name in info["perturbation"]["values"]


def test_distractors_only_add_pixels_and_keep_clear_of_the_task():
    clean, seg, _, _ = _frame_and_seg("BinPicking", None, seed=1)
    pert, seg2, model, info = _frame_and_seg("BinPicking", "distractors", seed=1, level="hard")
    ours = [
        g
        for g in range(model.ngeom)
        if (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "").startswith("pvr_distractor")
    ]
    on_distractor = np.isin(seg2, ours)
    assert on_distractor.sum() > 20, "no distractor visible"
    np.testing.assert_array_equal(pert[~on_distractor], clean[~on_distractor])
    placed = [i["xy"] for i in info["perturbation"]["values"]["distractors"]["items"] if i["xy"]]
    objects = [info["state"][4:6], info["state"][36:38]]
    for xy in placed:
        assert all(np.linalg.norm(np.array(xy) - o) >= 0.12 for o in objects)


@pytest.mark.parametrize("name", ["light", "camera"])
def test_global_perturbations_change_the_frame(name):
    clean, *_ = _frame_and_seg("BinPicking", None)
    pert, *_ = _frame_and_seg("BinPicking", name, level="hard")
    assert np.abs(pert - clean).mean() > 2


def test_light_moves_shadows_in_the_benchmark_profile():
    a = MetaWorldPixelEnv("BinPicking", perturbation="light", render_profile="benchmark", level="hard")
    f1 = a.reset(seed=0)[0]["image"].astype(int)
    f2 = a.reset(seed=1)[0]["image"].astype(int)
    v1, v2 = (a.reset(seed=s)[1]["perturbation"]["values"]["light"] for s in (0, 1))
    a.close()
    assert v1["azimuth_deg"] != v2["azimuth_deg"]
    assert np.abs(f1 - f2).mean() > 2


def test_deterministic_under_seed_and_reproducible_from_info():
    a = MetaWorldPixelEnv("DrawerOpen", perturbation="all", **FAST)
    b = MetaWorldPixelEnv("DrawerOpen", perturbation="all", **FAST)
    oa, ia = a.reset(seed=4)
    b.reset(seed=9)
    ob, ib = b.reset(seed=4)
    assert ia["perturbation"] == ib["perturbation"]
    np.testing.assert_array_equal(oa["image"], ob["image"])
    a.reset()
    second = a.reset()[1]
    replay = b.reset(seed=second["episode_seed"])
    np.testing.assert_array_equal(a.render(), replay[0]["image"])
    a.close()
    b.close()


def test_episode_mode_changes_values_fixed_mode_keeps_them_across_resets():
    env = MetaWorldPixelEnv("BinPicking", perturbation="texture", **FAST)
    v = [env.reset(seed=s)[1]["perturbation"]["values"]["texture"] for s in range(3)]
    assert len({x["seed"] for x in v}) == 3
    env.close()
    env = MetaWorldPixelEnv(
        "BinPicking", perturbation="texture", perturbation_mode="fixed", perturbation_seed=5, **FAST
    )
    first = env.reset(seed=0)
    later = env.reset(seed=1)
    assert first[1]["perturbation"]["values"] == later[1]["perturbation"]["values"]
    clean = MetaWorldPixelEnv("BinPicking", **FAST)
    # The texture survives reset: the table still differs from the clean scene after a new reset.
    assert np.abs(later[0]["image"].astype(int) - clean.reset(seed=1)[0]["image"]).mean() > 5
    env.close()
    clean.close()


def test_train_and_eval_splits_are_disjoint():
    train = PerturbationSet("all", split="train", level="hard")
    evals = PerturbationSet("all", split="eval", level="hard")
    tr = [train.sample(s) for s in range(200)]
    ev = [evals.sample(s) for s in range(200)]
    for key in ("texture", "floor", "wall"):
        assert {v[key]["seed"] % 2 for v in tr} == {0} and {v[key]["seed"] % 2 for v in ev} == {1}
    sector = lambda deg: int(deg // 45) % 2  # noqa: E731
    assert {sector(v["light"]["azimuth_deg"]) for v in tr} == {0}
    assert {sector(v["light"]["azimuth_deg"]) for v in ev} == {1}
    assert max(v["camera"]["angle_deg"] for v in tr) <= min(v["camera"]["angle_deg"] for v in ev)
    hue_sector = lambda h: int(h * 12) % 2  # noqa: E731
    assert {hue_sector(h) for v in tr for h in v["color"]["hues"]} == {0}
    assert {hue_sector(h) for v in ev for h in v["color"]["hues"]} == {1}


def test_levels_scale_strength():
    easy, hard = (PerturbationSet("texture+camera+distractors", level=lv) for lv in ("easy", "hard"))
    e = [easy.sample(s) for s in range(50)]
    h = [hard.sample(s) for s in range(50)]
    assert max(v["texture"]["alpha"] for v in e) < min(v["texture"]["alpha"] for v in h)
    assert np.mean([v["camera"]["angle_deg"] for v in e]) < np.mean([v["camera"]["angle_deg"] for v in h])
    assert max(len(v["distractors"]["items"]) for v in e) < min(len(v["distractors"]["items"]) for v in h)


@pytest.mark.parametrize("task", ["PickPlaceWall", "DrawerOpen"])
def test_physics_untouched_by_every_perturbation(task):
    actions = np.random.default_rng(0).uniform(-1, 1, (25, 4)).astype(np.float32)
    states = []
    for pert in (None, "all"):
        env = MetaWorldPixelEnv(task, perturbation=pert, level="hard", **FAST)
        _, info = env.reset(seed=2)
        traj = [info["state"]]
        for act in actions:
            traj.append(env.step(act)[4]["state"])
        states.append(np.array(traj))
        env.close()
    np.testing.assert_array_equal(states[0], states[1])


def test_scripted_expert_still_succeeds_in_perturbed_scenes():
    from metaworld.policies import ENV_POLICY_MAP

    env = MetaWorldPixelEnv("DrawerOpen", perturbation="all", level="hard", terminate_on_success=True, **FAST)
    policy = ENV_POLICY_MAP["drawer-open-v3"]()
    successes = 0
    for seed in range(2):
        _, info = env.reset(seed=seed)
        done = False
        while not done:
            _, _, term, trunc, info = env.step(policy.get_action(info["state"]))
            done = term or trunc
        successes += int(info["success"])
    env.close()
    assert successes == 2


@pytest.mark.parametrize("task", [t.display_name for t in PAPER_TASKS])
def test_all_perturbations_work_on_every_paper_task(task):
    clean = MetaWorldPixelEnv(task, **FAST)
    env = MetaWorldPixelEnv(task, perturbation="all", level="hard", **FAST)
    c = clean.reset(seed=0)[0]["image"].astype(int)
    obs, info = env.reset(seed=0)
    assert set(info["perturbation"]["values"]) == set(PERTURBATIONS)
    assert np.abs(obs["image"] - c).mean() > 5
    np.testing.assert_array_equal(info["state"], clean.reset(seed=0)[1]["state"])
    env.close()
    clean.close()


def test_textures_are_deterministic_and_vibrant():
    for family in TEXTURE_FAMILIES:
        a, b = make_texture(family, 3, 128), make_texture(family, 3, 128)
        np.testing.assert_array_equal(a, b)
        assert not np.array_equal(a, make_texture(family, 5, 128))
        assert a.std() > 20, f"{family} is flat"


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"perturbation": "fog"}, "unknown perturbation 'fog'; valid: texture, light"),
        ({"perturbation": "texture", "split": "test"}, "unknown split 'test'; valid: train, eval"),
        (
            {"perturbation": "texture", "level": "extreme"},
            "unknown level 'extreme'; valid: severities 1, 2, 3, 4, 5 \\(1 mild .. 5 severe\\) or the named points easy, medium, hard",
        ),
        ({"perturbation": "texture", "perturbation_mode": "step"}, "unknown perturbation mode 'step'"),
        ({"perturbation": "texture+texture"}, "names one twice"),
    ],
)
def test_bad_perturbation_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        MetaWorldPixelEnv("BinPicking", **kwargs)


def test_parse_and_env_ids():
    import gymnasium as gym

    import pvr_gym

    assert parse_perturbation("all") == list(PERTURBATIONS)
    assert pvr_gym.parse_env_id("PVR-BinPicking-TE-Texture-v0") == {
        "task": "BinPicking",
        "temporal": "te",
        "perturbation": "texture",
    }
    env = gym.make("PVR-BinPicking-TE-Light-v0", **FAST)
    _, info = env.reset(seed=0)
    assert info["perturbation"]["split"] == "eval" and "light" in info["perturbation"]["values"]
    env.close()
    env = gym.make("PVR-BinPicking-TE-v0", perturbation="texture+light", split="eval", level="hard", **FAST)
    assert env.reset(seed=0)[1]["perturbation"]["level"] == "hard"
    env.close()


@pytest.mark.parametrize("name", ["texture", "light"])
def test_severities_grow_from_near_clean_to_severe(name):
    """Severity k moves the frame further from the clean one than severity k - 2 (one start, fast profile)."""
    frames = {}
    for level in (None, "1", "3", "5"):
        env = MetaWorldPixelEnv(
            "BinPicking", render_profile="fast", perturbation=None if level is None else name, level=level or "medium"
        )
        obs, info = env.reset(seed=590_001)
        frames[level] = obs["image"].astype(float)
        if level is not None:
            assert info["perturbation"]["level"] == level
        env.close()
    change = {lv: float(np.abs(frames[lv] - frames[None]).mean()) for lv in ("1", "3", "5")}
    assert 0 < change["1"] < change["3"] < change["5"], change


def test_material_textures_are_natural_and_deterministic():
    from pvr_gym.envs.textures import MATERIAL_FAMILIES

    for family in MATERIAL_FAMILIES:
        a, b = make_texture(family, 3, 128), make_texture(family, 3, 128)
        assert np.array_equal(a, b) and a.shape == (128, 128, 3)
        hsv = _saturation(a)
        assert hsv < 0.6, (family, hsv)  # natural colours: far from the vivid palette's >= 0.7


def _saturation(img: np.ndarray) -> float:
    """Mean HSV saturation of an RGB image."""
    x = img.astype(float) / 255
    mx, mn = x.max(-1), x.min(-1)
    return float(np.where(mx > 0, (mx - mn) / np.maximum(mx, 1e-9), 0).mean())
