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


def test_hidden_targets_with_and_without_vision_and_the_perturbations(tmp_path, capsys, user_finger_run):
    save_checkpoint(tmp_path / "checkpoint.pt", user_finger_run)
    out = tmp_path / "suite"
    assert suite.main(["--checkpoint", str(tmp_path / "checkpoint.pt"), "--out", str(out), "--hidden", "12"]) == 0
    res = json.loads((out / "plant_suite.json").read_text())
    assert set(res["hidden"]) == set(res["hidden_without_vision"]) >= {"direct", "forward"}
    assert "mujoco-pinv" not in res["hidden"]  # a user plant has no simulator Jacobian
    assert "position" in res["hidden"] and "position" in res["perturbations"]["none"]  # it babbled a position model
    assert "target_contacts" not in res and "hidden_by_contact" not in res  # a user plant cannot tell contacts
    assert res["target_drift"]["all"]["n"] == 12 and res["target_drift"]["all"]["median_mm"] >= 0
    for name, rows in res["hidden_without_vision"].items():
        seen, blind = res["hidden"][name]["all"], rows["all"]
        assert blind["n"] == seen["n"] == 12
        assert 0 <= blind["within_0_01_mm"] <= blind["within_0_1_mm"] <= blind["within_0_5_mm"] <= 1
        assert blind["mean_mm"] >= 0 and blind["max_mm"] >= blind["mean_mm"]
    assert {"none", "rotation 20°"} <= set(res["perturbations"])
    md = (out / "plant_suite.md").read_text()
    assert "## The same hidden targets without vision" in md
    assert res["hold_gain"] == 4.0 and "its gain rising to 4× the GO signal from 1 s on" in md
    assert "hidden targets without vision, direct" in capsys.readouterr().out
    bare = Trainer(BabbleConfig(plant="user", model=str(USER_PLANT), movements=200, eval_points=1,
                                position_model=False))
    bare.run()
    save_checkpoint(tmp_path / "bare.pt", bare)
    assert suite.main(["--checkpoint", str(tmp_path / "bare.pt"), "--out", str(tmp_path / "bare"),
                       "--hidden", "4"]) == 0
    res = json.loads((tmp_path / "bare" / "plant_suite.json").read_text())
    assert res["hidden_without_vision"] == {}  # no model, no section
    assert "position" not in res["hidden"]  # nor the controller built on it
    assert "without vision" not in (tmp_path / "bare" / "plant_suite.md").read_text()
    assert suite.run_cli(suite.main, "plant_suite.py", ["--checkpoint", str(tmp_path / "bare.pt"),
                                                        "--hidden", "0"]) == 2
    capsys.readouterr()
    assert suite.run_cli(suite.main, "plant_suite.py", ["--checkpoint", str(tmp_path / "bare.pt"), "--out",
                                                        str(tmp_path / "no"), "--hold-gain", "0.5"]) == 2
    assert "--hold-gain: expected a finite number >= 1" in capsys.readouterr().err and not (tmp_path / "no").exists()
    assert suite.main(["--checkpoint", str(tmp_path / "bare.pt"), "--out", str(tmp_path / "off"), "--hidden", "4",
                       "--hold-gain", "1"]) == 0
    off = json.loads((tmp_path / "off" / "plant_suite.json").read_text())
    assert off["hold_gain"] == 1.0 and "holding gain" not in (tmp_path / "off" / "plant_suite.md").read_text()


def test_one_finger_at_a_time_is_the_same_draw_and_on_one_finger_the_same_reaches(tmp_path, capsys):
    """--each-finger reaches the same command vectors finger by finger. On a one-finger plant that is the hidden-target
    draw itself, so its stats are the table's; on two fingers each target moves only its own finger, the other's
    target being where it rests at its start commands."""
    import pytest
    import torch

    trainer = Trainer(BabbleConfig(plant="user", model=str(USER_PLANT), movements=400, eval_points=1))
    trainer.run()
    save_checkpoint(tmp_path / "checkpoint.pt", trainer)
    out = tmp_path / "suite"
    assert suite.main(["--checkpoint", str(tmp_path / "checkpoint.pt"), "--out", str(out), "--hidden", "8",
                       "--each-finger"]) == 0
    res = json.loads((out / "plant_suite.json").read_text())
    tip = res["tips"][0]
    assert set(res["hidden_each_finger"]) == set(res["hidden"])
    for name, rows in res["hidden_each_finger"].items():
        assert rows[tip] == res["hidden"][name][tip]
    assert "## The same command vectors, one finger at a time" in (out / "plant_suite.md").read_text()
    assert "hidden targets one finger at a time, direct" in capsys.readouterr().out
    # by default every hidden-target reach may make up to 4 corrective submovements, from the run's babbled memory
    assert res["submovements"] == 4 and res["memory"] == "babbled"
    text = (out / "plant_suite.md").read_text()
    assert "with up to 4 corrective submovements from the babbled posture memory" in text
    one = tmp_path / "one"  # --submovements 0: one movement each
    assert suite.main(["--checkpoint", str(tmp_path / "checkpoint.pt"), "--out", str(one), "--hidden", "8",
                       "--submovements", "0"]) == 0
    single = json.loads((one / "plant_suite.json").read_text())
    assert single["submovements"] == 0 and single["memory"] is None
    assert "one movement each" in (one / "plant_suite.md").read_text()
    sub = tmp_path / "sub"  # --submovements N: up to N
    assert suite.main(["--checkpoint", str(tmp_path / "checkpoint.pt"), "--out", str(sub), "--hidden", "8",
                       "--submovements", "2"]) == 0
    corrected = json.loads((sub / "plant_suite.json").read_text())
    assert corrected["submovements"] == 2
    for name, rows in corrected["hidden"].items():
        assert 0 <= rows["all"]["submovements_made"] <= (2 + 1) * 8  # with a return to the best
        assert rows["all"]["within_0_01_mm"] >= single["hidden"][name]["all"]["within_0_01_mm"]
        assert res["hidden"][name]["all"]["within_0_01_mm"] >= single["hidden"][name]["all"]["within_0_01_mm"]
        assert "submovements_made" not in single["hidden"][name]["all"]
    assert "with up to 2 corrective submovements" in (sub / "plant_suite.md").read_text()
    sensed = tmp_path / "sensed"  # --memory sensed: from a memory sensed now, as before the run babbled one
    assert suite.main(["--checkpoint", str(tmp_path / "checkpoint.pt"), "--out", str(sensed), "--hidden", "8",
                       "--memory", "sensed", "--no-progress"]) == 0
    from_sensed = json.loads((sensed / "plant_suite.json").read_text())
    assert from_sensed["submovements"] == 4 and from_sensed["memory"] == "sensed"
    assert "from the sensed posture memory" in (sensed / "plant_suite.md").read_text()
    assert single["perturbations"] == res["perturbations"]  # one movement each, whatever --submovements says
    assert suite.run_cli(suite.main, "plant_suite.py", ["--checkpoint", str(tmp_path / "checkpoint.pt"),
                                                        "--submovements", "-1"]) == 2

    pytest.importorskip("mujoco")
    from cortex_ik.plant import make_plant

    plant = make_plant("mujoco", ROOT / "tests" / "data" / "toy_two_fingers.xml", 1)
    p, start, per = suite.hidden_targets_each(plant, 3, 5)
    _, _, together = suite.hidden_targets(plant, 3, 5)
    assert len(per) == p.n_fingers == 2
    p.set_state(start)
    p.apply(p.start.expand(3, *p.start.shape) * p.command_mask, 2.0)
    rest = p.sense()[1]  # (3, 2, 3) each finger at its start commands, 2 s on
    for f in range(2):
        other = 1 - f
        # within 0.01 mm: the other finger's commands are its start ones; only the palm's wrist servo, shaken by the
        # moving finger, nudges it (about 3 µm here)
        torch.testing.assert_close(per[f][:, other], rest[:, other], rtol=0, atol=1e-5)
        assert float((per[f][:, f] - rest[:, f]).norm(dim=-1).min()) > 1e-4  # its own finger moved
    assert not torch.equal(per[0][:, 0], rest[:, 0]) and together.shape == (3, 2, 3)


def test_a_mujoco_plant_gets_the_simulator_reference_and_the_targets_drift(tmp_path, capsys):
    """In a MuJoCo plant the suite adds the simulator's own Jacobian (mujoco-pinv) to every table, and reports how far
    the hidden targets' fingertips move while their command vectors are held on (held_drift), finger by finger."""
    import pytest
    import torch

    pytest.importorskip("mujoco")
    trainer = Trainer(BabbleConfig(plant="mujoco", model=str(ROOT / "tests" / "data" / "toy_finger.xml"),
                                   movements=300, eval_points=1))
    trainer.run()
    save_checkpoint(tmp_path / "checkpoint.pt", trainer)
    out = tmp_path / "suite"
    assert suite.main(["--checkpoint", str(tmp_path / "checkpoint.pt"), "--out", str(out), "--hidden", "6"]) == 0
    res = json.loads((out / "plant_suite.json").read_text())
    assert "mujoco-pinv" in res["hidden"] and all("mujoco-pinv" in rows for rows in res["perturbations"].values())
    assert res["hidden"]["mujoco-pinv"]["all"]["n"] == 6
    drift = res["target_drift"]
    assert set(drift) == {"all", *res["tips"]} and drift["all"]["n"] == 6 * len(res["tips"])
    assert 0 <= drift["all"]["median_mm"] <= drift["all"]["max_mm"] and 0 <= drift["all"]["over_0_01_mm"] <= 1
    direct = suite.held_drift(trainer.plant, 6, 123)  # the suite's default seed: the same draw
    assert direct.shape == (6, len(res["tips"]))
    assert float(direct.median()) == pytest.approx(drift["all"]["median_mm"], rel=1e-9, abs=1e-12)
    longer = suite.held_drift(trainer.plant, 6, 123, seconds=2.0)  # the same reach held on, 1 s more
    assert bool(torch.isfinite(longer).all()) and not torch.equal(longer, direct)
    tip = res["tips"][0]  # one finger: it touches no other at any target, so every fingertip is a free one
    assert res["target_contacts"] == {"items": 0, "n": 6, tip: 0}
    for table in (res["hidden_by_contact"], res["hidden_without_vision_by_contact"]):
        assert set(table) == set(res["hidden"])
    for name, row in res["hidden_by_contact"].items():
        assert row["touching"] is None and row["free"] == res["hidden"][name][tip]
    md = (out / "plant_suite.md").read_text()
    assert "mujoco-pinv ≤0.01 mm" in md and "Held 1 s longer, the targets' own command vectors" in md
    assert "0 of the 6 command vectors, held 2 s, leave some finger touching another" in md
    assert "| direct | 6 |" in md and "touching ≤0.01 mm" in md
    assert "hidden targets, mujoco-pinv" in capsys.readouterr().out


def test_the_contact_split_counts_each_fingertip_on_its_side():
    """``_by_contact`` splits (n, F) errors by a (n, F) mask of the fingers touching another at their target; a side
    with no fingertip is None, and the table leaves its cells empty."""
    import torch

    err = torch.tensor([[0.001, 0.5], [0.002, 0.004]], dtype=torch.float64)
    touching = torch.tensor([[False, True], [False, True]])
    split = suite._by_contact(err, touching)
    assert split["free"]["n"] == 2 and split["free"]["within_0_01_mm"] == 1.0
    assert split["touching"]["n"] == 2 and split["touching"]["within_0_01_mm"] == 0.5
    assert split["touching"]["max_mm"] == 0.5
    none = suite._by_contact(err, torch.zeros(2, 2, dtype=torch.bool))
    assert none["touching"] is None and none["free"]["n"] == 4
    lines = suite._contact_table({"direct": none}, ("0_01", "0_1"))
    assert lines[0].startswith("| controller | free n |")
    assert lines[2] == "| direct | 4 | 0.1268 | 75.0 % | 75.0 % | 0 |  |  |  |"
