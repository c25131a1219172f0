"""The position model carried onto a command plant's commands: the joints' learned response S and G = (∂P/∂θ · S)⁺."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from conftest import suite_hidden_targets
from cortex_ik.controllers import ForwardModelController
from cortex_ik.plant_reach import PositionController, learned_joint_response, position_controller, reach_plant

ROOT = Path(__file__).resolve().parent.parent


def test_the_joint_response_finds_the_user_fingers_servos_and_its_passive_coupling(user_finger_run):
    """examples/user_plant_finger.py: abduction, MCP and PIP follow their own commands one to one, and the
    uncommanded DIP follows the PIP through its linkage, DIP = 0.7·PIP + 0.04·sin(2·PIP) (slope 0.7 to 0.78 over
    the PIP's range); S learns both from sensing alone."""
    plant = user_finger_run.plant
    s = learned_joint_response(plant)  # (1, 4, 3): the sensed joints abd, MCP, PIP, DIP by the 3 commands
    assert s.shape == (1, 4, 3)
    torch.testing.assert_close(s[0, :3], torch.eye(3, dtype=s.dtype), rtol=0, atol=0.02)
    assert 0.6 < float(s[0, 3, 2]) < 0.8  # the DIP rides on the PIP command
    assert float(s[0, 3, :2].abs().max()) < 0.02
    torch.testing.assert_close(learned_joint_response(plant), s, rtol=0, atol=1e-12)  # the same memory, refitted


def test_the_run_babbles_the_joint_response_its_checkpoint_carries(user_finger_run, tmp_path):
    """A command plant's run fits S from every babbling movement's held command and the joints sensed after the
    hold, with no sensing of its own: near the posture memory's S (the DIP's coupling included). The checkpoint
    carries it, the position controller of eval/reach.py takes it, and the run measured that controller at its end;
    a checkpoint without it (saved before it) gives None, and the S is sensed instead."""
    from cortex_ik.checkpoint import load_checkpoint, plant_joint_response, save_checkpoint

    trainer = user_finger_run
    learner = trainer.response_learner
    assert learner.count == trainer.movements
    babbled, sensed = learner.solve(), learned_joint_response(trainer.plant)
    torch.testing.assert_close(babbled, sensed, rtol=0, atol=0.03)
    assert 0.6 < float(babbled[0, 3, 2]) < 0.8
    save_checkpoint(tmp_path / "c.pt", trainer)
    ckpt = load_checkpoint(tmp_path / "c.pt")
    torch.testing.assert_close(plant_joint_response(ckpt, trainer.plant), babbled, rtol=0, atol=0)
    assert plant_joint_response({k: v for k, v in ckpt.items() if k != "joint_response"}, trainer.plant) is None
    last = trainer.history[-1]
    assert last["position_reach_error_mm"].shape == last["reach_error_mm"].shape
    assert float(last["position_reach_error_mm"].max()) < 0.1  # the 18 targets, with the babbled S
    final = trainer.summary()["fingers"][trainer.plant.tips[0]]["final"]
    assert final["position"]["reach_error_mm_mean"] == pytest.approx(float(last["position_reach_error_mm"].mean()))


def test_bad_joint_response_input_is_refused_in_one_line(user_finger_run):
    from cortex_ik.plant_reach import JointResponseLearner

    plant = user_finger_run.plant
    learner = JointResponseLearner(plant.command_mask, plant.proprio_mask)
    with pytest.raises(ValueError, match=r"^joint response: no \(commands, sensed joints\) pairs to fit yet$"):
        learner.solve()
    with pytest.raises(ValueError, match=r"^commands: expected shape \(B, 1, 3\), got \(2, 1, 4\)$"):
        learner.step(torch.zeros(2, 1, 4, dtype=torch.float64), torch.zeros(2, 1, 4, dtype=torch.float64))
    with pytest.raises(ValueError, match=r"^theta: expected shape \(2, 1, 4\), got \(2, 1, 3\)$"):
        learner.step(torch.zeros(2, 1, 3, dtype=torch.float64), torch.zeros(2, 1, 3, dtype=torch.float64))
    other = JointResponseLearner(plant.command_mask[:, :2], plant.proprio_mask)
    with pytest.raises(ValueError, match=r"^joint response: a state of shape"):
        learner.load_state_dict(other.state_dict())


def test_a_tendon_splits_its_command_between_its_joints():
    """The toy MuJoCo finger's J0 tendon sets J1 + J2: its column of S splits about one between them; J4 and J3
    follow their servos."""
    pytest.importorskip("mujoco")
    from cortex_ik.plant import make_plant

    plant = make_plant("mujoco", ROOT / "tests" / "data" / "toy_finger.xml", 1)
    s = learned_joint_response(plant, size=256)[0]  # (W, U)
    j0 = plant.command_names.index("A_J0")
    col = plant.pack_commands(torch.eye(plant.n_commands, dtype=s.dtype)[j0]).reshape(-1).bool()  # J0's slot
    split = s[:, col].reshape(-1)
    names = list(plant.proprio_names)
    assert 0.9 < float(split[names.index("J1")] + split[names.index("J2")]) < 1.1
    assert float(split[names.index("J1")]) > 0.1 and float(split[names.index("J2")]) > 0.1
    for joint, command in (("J4", "A_J4"), ("J3", "A_J3")):
        slot = plant.pack_commands(torch.eye(plant.n_commands, dtype=s.dtype)[plant.command_names.index(command)])
        assert abs(float(s[names.index(joint), slot.reshape(-1).bool()]) - 1.0) < 0.1


def test_the_position_controller_is_the_pseudoinverse_of_its_model_and_reaches(user_finger_run):
    trainer = user_finger_run
    pnet = trainer.position_net
    p, start, targets = suite_hidden_targets(trainer.plant, 40, 7)
    ctrl = position_controller(p, pnet)
    assert isinstance(ctrl, PositionController) and ctrl.name == "position"
    theta = p.sense()[0]
    a = ctrl.forward_model(theta)  # (B, F, 3, U)
    torch.testing.assert_close(a, pnet(theta) @ learned_joint_response(p), rtol=1e-9, atol=1e-12)  # refitted S
    torch.testing.assert_close(a @ ctrl(theta), torch.eye(3, dtype=a.dtype).expand(*a.shape[:-1], 3), rtol=0,
                               atol=1e-9)  # A G = I: A has full rank 3 over three commands
    mine = reach_plant(p, ctrl, targets, start_state=start).error_mm
    theirs = reach_plant(p, ForwardModelController(trainer.forward_net), targets, start_state=start).error_mm
    assert float((mine <= 0.01).double().mean()) >= 0.95
    assert float((mine <= 0.01).double().mean()) >= float((theirs <= 0.01).double().mean()) - 0.05


def test_bad_position_controllers_are_refused_in_one_line(user_finger_run):
    trainer = user_finger_run
    plant, pnet = trainer.plant, trainer.position_net
    with pytest.raises(ValueError, match=r"^response: expected shape \(1, 4, 3\), got \(1, 3, 3\)$"):
        position_controller(plant, pnet, torch.zeros(1, 3, 3, dtype=torch.float64))
    with pytest.raises(ValueError, match=r"^internal_model: expected a PositionModel of the sensed joints"):
        position_controller(plant, trainer.net)
