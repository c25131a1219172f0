"""eval/plant_suite.py on a user plant (pure numpy): hidden targets with and without vision, and perturbations."""

from __future__ import annotations

import json
from pathlib import Path

from conftest import load_script
from cortex_ik.checkpoint import save_checkpoint
from cortex_ik.training import BabbleConfig, Trainer

ROOT = Path(__file__).resolve().parent.parent
USER_PLANT = ROOT / "examples" / "user_plant_finger.py"
suite = load_script(ROOT / "eval" / "plant_suite.py", "_test_plant_suite")


def test_hidden_targets_with_and_without_vision_and_the_perturbations(tmp_path, capsys):
    trainer = Trainer(BabbleConfig(plant="user", model=str(USER_PLANT), movements=1000, eval_points=1))
    trainer.run()
    save_checkpoint(tmp_path / "checkpoint.pt", trainer)
    out = tmp_path / "suite"
    assert suite.main(["--checkpoint", str(tmp_path / "checkpoint.pt"), "--out", str(out), "--hidden", "12"]) == 0
    res = json.loads((out / "plant_suite.json").read_text())
    assert set(res["hidden"]) == set(res["hidden_without_vision"]) >= {"direct", "forward"}
    for name, rows in res["hidden_without_vision"].items():
        seen, blind = res["hidden"][name]["all"], rows["all"]
        assert blind["n"] == seen["n"] == 12
        assert 0 <= blind["within_0_01_mm"] <= blind["within_0_1_mm"] <= blind["within_0_5_mm"] <= 1
        assert blind["mean_mm"] >= 0 and blind["max_mm"] >= blind["mean_mm"]
    assert {"none", "rotation 20°"} <= set(res["perturbations"])
    md = (out / "plant_suite.md").read_text()
    assert "## The same hidden targets without vision" in md
    assert "hidden targets without vision, direct" in capsys.readouterr().out
    bare = Trainer(BabbleConfig(plant="user", model=str(USER_PLANT), movements=200, eval_points=1,
                                position_model=False))
    bare.run()
    save_checkpoint(tmp_path / "bare.pt", bare)
    assert suite.main(["--checkpoint", str(tmp_path / "bare.pt"), "--out", str(tmp_path / "bare"),
                       "--hidden", "4"]) == 0
    res = json.loads((tmp_path / "bare" / "plant_suite.json").read_text())
    assert res["hidden_without_vision"] == {}  # no model, no section
    assert "without vision" not in (tmp_path / "bare" / "plant_suite.md").read_text()
    assert suite.run_cli(suite.main, "plant_suite.py", ["--checkpoint", str(tmp_path / "bare.pt"),
                                                        "--hidden", "0"]) == 2
