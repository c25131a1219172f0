"""Reaching without vision in a command plant: ``reach_plant(..., internal_model=P)`` closes the loop on a learned
model of where the fingertips are over the sensed joints, and a command plant's run babbles, measures and
checkpoints that model."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import pytest
import torch

from cortex_ik import protocol
from cortex_ik.babbling import LeastSquaresLearner
from cortex_ik.checkpoint import load_checkpoint, plant_and_net, plant_position_net, save_checkpoint
from cortex_ik.direct import DirectNet, PositionModel
from cortex_ik.hand import Hand
from cortex_ik.perturb import Noise
from cortex_ik.plant import KinematicPlant, Plant
from cortex_ik.plant_reach import reach_plant, urdf_controller
from cortex_ik.training import POSITION_RIDGE, BabbleConfig, Trainer

ROOT = Path(__file__).resolve().parent.parent
SHADOW_HAND = ROOT / "robots" / "shadow_hand.urdf"
USER_PLANT = ROOT / "examples" / "user_plant_finger.py"
F64 = torch.float64


@pytest.fixture(scope="module")
def ff_plant_and_model():
    """The Shadow first finger as a kinematic command plant of 18 instances, and a position model of its sensed
    joints fitted by least squares to the fingertips sensed at 3,000 random commands."""
    hand = Hand(SHADOW_HAND, ["rh_fftip"], dtype=F64)
    plant = Plant(KinematicPlant(hand, 500), "urdf")
    if plant.proprio_lower is None:
        plant.set_proprio_range(hand.lower, hand.upper)
    model = PositionModel(plant.proprio_lower, plant.proprio_upper, joint_mask=plant.proprio_mask, n_basis=32,
                          dtype=F64, generator=torch.Generator().manual_seed(1))
    learner = LeastSquaresLearner(model, ridge=POSITION_RIDGE["float64"])
    gen = torch.Generator().manual_seed(0)
    lo, hi = plant.command_lower, plant.command_upper
    for _ in range(6):
        plant.reset(lo + torch.rand(500, *lo.shape, generator=gen, dtype=F64) * (hi - lo))
        theta, x = plant.sense()
        learner.step(theta, x, torch.ones_like(x[..., :1]), solve=False)
    learner.sync()
    return plant.with_batch(18), model.requires_grad_(False)


def test_the_blind_loop_ends_where_the_model_puts_the_target(ff_plant_and_model):
    plant, model = ff_plant_and_model
    plant.reset()
    _, x0 = plant.sense()
    targets = protocol.targets(x0[0, 0])[:, None]  # (18, 1, 3)
    ctrl = urdf_controller(plant, SHADOW_HAND, "pinv")
    seeing = reach_plant(plant, ctrl, targets, lead_s=0.0)
    plant.reset()
    blind = reach_plant(plant, ctrl, targets, lead_s=0.0, internal_model=model)
    theta, x = plant.sense()
    torch.testing.assert_close(blind.error_mm, (x - targets).norm(dim=-1) * 1000, rtol=0, atol=1e-12)  # the truth
    seen = (model.position(theta) - targets).norm(dim=-1) * 1000
    assert float(seen.max()) < 0.01  # it reached what it sees
    assert float(seeing.error_mm.max()) < 0.01
    assert 0.0 < float(blind.error_mm.mean()) < 0.5
    # a model shifted 1 mm along x moves the blind reach 1 mm the other way
    biased = PositionModel(plant.proprio_lower, plant.proprio_upper, joint_mask=plant.proprio_mask, n_basis=32,
                           dtype=F64)
    biased.load_state_dict(model.state_dict())
    with torch.no_grad():
        biased.w[:, 0] += 1e-3
    plant.reset()
    shifted = reach_plant(plant, ctrl, targets, lead_s=0.0, internal_model=biased)
    offset = shifted.x[-1] - blind.x[-1]
    torch.testing.assert_close(offset, torch.tensor([-1e-3, 0.0, 0.0], dtype=F64).expand(18, 1, 3), rtol=0,
                               atol=5e-5)


def test_bad_internal_models_on_a_plant_are_refused(ff_plant_and_model):
    plant, model = ff_plant_and_model
    plant.reset()
    _, x0 = plant.sense()
    ctrl = urdf_controller(plant, SHADOW_HAND, "pinv")
    g = DirectNet(plant.proprio_lower, plant.proprio_upper, joint_mask=plant.proprio_mask, n_basis=4, dtype=F64)
    with pytest.raises(ValueError, match="internal_model: expected a PositionModel of the sensed joints"):
        reach_plant(plant, ctrl, x0, internal_model=g)
    hand = Hand(SHADOW_HAND, dtype=F64)
    other = PositionModel(hand.lower, hand.upper, joint_mask=hand.joint_mask, n_basis=4, dtype=F64)
    with pytest.raises(ValueError, match=r"internal_model: expected a model of this plant's sensed joints \(1, 4\)"):
        reach_plant(plant, ctrl, x0, internal_model=other)
    with pytest.raises(ValueError, match="internal_model: expected the plant's dtype"):
        reach_plant(plant, ctrl, x0, internal_model=PositionModel(plant.proprio_lower.float(),
                                                                  plant.proprio_upper.float(),
                                                                  joint_mask=plant.proprio_mask, n_basis=4,
                                                                  dtype=torch.float32))
    with pytest.raises(ValueError, match=r"internal_model: expected None here \(an open-loop reach senses nothing\)"):
        reach_plant(plant, ctrl, x0, internal_model=model, open_loop=True)
    with pytest.raises(ValueError, match="internal_model: expected None here"):
        reach_plant(plant, ctrl, x0, internal_model=model, perturbations=[Noise(0.1, seed=0)])


def test_a_command_plant_run_babbles_measures_and_checkpoints_its_position_model(tmp_path):
    cfg = BabbleConfig(plant="user", model=str(USER_PLANT), movements=1000, eval_points=1)
    trainer = Trainer(cfg)
    assert trainer.config.position_model is True and isinstance(trainer.position_net, PositionModel)
    summary = trainer.run()
    assert "blind_error_mm" not in trainer.history[0]  # measured once, at the end
    row = summary["fingers"]["tip"]["final"]
    assert 0.0 < row["blind_error_mm_mean"] <= row["blind_error_mm_max"] < 0.5
    assert row["open_loop_error_mm_mean"] > row["blind_error_mm_mean"]
    save_checkpoint(tmp_path / "c.pt", trainer)
    ckpt = load_checkpoint(tmp_path / "c.pt")
    assert "position_learner" not in ckpt  # resuming's part lives in the resume file
    plant, _ = plant_and_net(ckpt, batch=2)
    loaded = plant_position_net(ckpt, plant)
    for (name, a), b in zip(loaded.state_dict().items(), trainer.position_net.state_dict().values(), strict=True):
        assert torch.equal(a, b), name
    resumed = Trainer.from_checkpoint(load_checkpoint(tmp_path / "c.pt", resume_state=True))
    assert torch.equal(resumed.position_net.w, trainer.position_net.w)
    # without it: no model, no measure, no key
    off = Trainer(BabbleConfig(plant="user", model=str(USER_PLANT), movements=200, eval_points=1,
                               position_model=False))
    assert off.position_net is None
    off.run()
    save_checkpoint(tmp_path / "off.pt", off)
    off_ckpt = load_checkpoint(tmp_path / "off.pt")
    assert plant_position_net(off_ckpt, plant_and_net(off_ckpt, batch=2)[0]) is None
    assert "blind_error_mm_mean" not in off.summary()["fingers"]["tip"]["final"]


def test_position_model_config_values():
    assert BabbleConfig().resolved(1).position_model is False  # a URDF run's forward model is one already
    with pytest.raises(ValueError, match="position_model: a URDF run's forward model is a position model already"):
        BabbleConfig(position_model=True).validate()
    with pytest.raises(ValueError, match="position_model: expected True, False or None, got 'yes'"):
        BabbleConfig(plant="user", model=str(USER_PLANT), position_model="yes").validate()
    saved = asdict(BabbleConfig(plant="user", model=str(USER_PLANT)))
    del saved["position_model"]  # a config saved before the field: no position model was babbled
    assert BabbleConfig.from_dict(saved).position_model is False
