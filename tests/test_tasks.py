import pytest

from pvr_gym.envs.tasks import METAWORLD_V3_TASKS, PAPER_TASKS, all_tasks, camel_case, get_task


def test_paper_tasks_are_the_ten_with_their_horizons():
    names = {t.env_name: t.horizon for t in PAPER_TASKS}
    assert len(names) == 10
    assert names["button-press-wall-v3"] == 125 and names["drawer-open-v3"] == 125
    assert all(h == 175 for n, h in names.items() if n not in ("button-press-wall-v3", "drawer-open-v3"))


def test_static_task_list_matches_metaworld():
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    assert set(METAWORLD_V3_TASKS) == set(ALL_V3_ENVIRONMENTS)
    assert len(all_tasks()) == len(ALL_V3_ENVIRONMENTS)


@pytest.mark.parametrize("name", ["BinPicking", "bin-picking-v3", "bin-picking", "binpicking"])
def test_lookup_by_any_spelling(name):
    assert get_task(name).env_name == "bin-picking-v3"


def test_non_paper_task_reachable():
    spec = get_task("SweepInto")
    assert spec.env_name == "sweep-into-v3" and not spec.paper
    assert camel_case("peg-insert-side-v3") == "PegInsertSide"


def test_unknown_task_lists_choices():
    with pytest.raises(ValueError, match="unknown task 'BinPickin'.*BinPicking.*SweepInto"):
        get_task("BinPickin")
