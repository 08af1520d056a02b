"""The held-out sets are declared once and share nothing with the validation sets or the
tables' own towns and missions."""

from semnav.experiments.conditions import EVAL_TOWN_SEED
from semnav.experiments.reproduce import (HELDOUT_DISTORTIONS, HELDOUT_MISSION_SEEDS, HELDOUT_TOWNS, VALIDATION,
                                          ReproduceConfig, cell_stats, table_trials)


def test_heldout_is_disjoint_from_validation_and_tables():
    validation_towns = {(town, seed) for town, seed, _ in VALIDATION}
    assert not validation_towns & set(HELDOUT_TOWNS)
    assert all(seed != EVAL_TOWN_SEED for _, seed in HELDOUT_TOWNS)
    table_seed = ReproduceConfig().seed
    assert not ({table_seed} | {m for *_, m in VALIDATION}) & set(HELDOUT_MISSION_SEEDS)


def test_heldout_trials_cover_every_set_with_its_own_mission_seed():
    trials = table_trials("heldout", ReproduceConfig(trials=3, seed=99))
    cells = {(t.town, t.seed, t.distortion) for t in trials}
    assert cells == {(f"{town}:{ts}", ms, d) for town, ts in HELDOUT_TOWNS for ms in HELDOUT_MISSION_SEEDS
                     for d in HELDOUT_DISTORTIONS}
    assert len(trials) == len(cells) * 2 * 2 * 3  # plans x methods x trials


def test_cell_stats_report_tasks_and_the_label_measure():
    records = [{"success": True, "reason": "success", "task": "building", "label_success": True},
               {"success": False, "reason": "wrong_region", "task": "building", "label_success": True},
               {"success": True, "reason": "success", "task": "bridge", "label_success": True}]
    cell = cell_stats(records)
    assert cell["success"] == 2 / 3 and cell["label_success"] == 1.0
    assert cell["by_task"] == {"bridge": {"success": 1.0, "n": 1}, "building": {"success": 0.5, "n": 2}}
    assert cell["reasons"] == {"success": 2, "wrong_region": 1}
