"""Commands on their limits in a command plant's loop: with ``ReachSettings.limit_aware`` (the default), a finger
whose step pushes a command that is on its limit further has the step re-planned over its other commands through
the controller's forward model (``reach_plant``), instead of the step clipped. On the Shadow first finger as a
kinematic command plant (commands = joint angles), with the URDF pseudoinverse mapped onto them."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from cortex_ik import protocol
from cortex_ik.hand import Hand
from cortex_ik.plant import KinematicPlant, Plant
from cortex_ik.plant_reach import reach_plant, urdf_controller
from cortex_ik.reach import ReachSettings

ROOT = Path(__file__).resolve().parent.parent
SHADOW_HAND = ROOT / "robots" / "shadow_hand.urdf"
F64 = torch.float64


@pytest.fixture(scope="module")
def ff_plant():
    hand = Hand(SHADOW_HAND, ["rh_fftip"], dtype=F64)
    return Plant(KinematicPlant(hand, 48), "urdf")


def _reach(plant, targets, start_commands, limit_aware: bool):
    plant.reset(start_commands)
    ctrl = urdf_controller(plant, SHADOW_HAND, "pinv")
    return reach_plant(plant, ctrl, targets, start_state=plant.get_state(), start_commands=start_commands,
                       lead_s=0.0, settings=ReachSettings(limit_aware=limit_aware))


def _off_line_mm(result) -> torch.Tensor:
    """(B, F) the fingertip's largest distance from the straight line start → target, mm."""
    x0 = result.x[0]
    u = result.target - x0
    u = u / u.norm(dim=-1, keepdim=True)
    rel = result.x - x0
    return (rel - (rel * u).sum(-1, keepdim=True) * u).norm(dim=-1).amax(0) * 1000.0


def test_a_finger_starting_on_a_limit_keeps_to_the_straight_line(ff_plant):
    """From FFJ3 on its lower limit to fingertips of postures drawn over the joint box: clipped, the step the loop
    planned loses FFJ3's share and the fingertip leaves the line; re-planned over the other joints it keeps nearer
    to it, ends nearer the target and settles sooner. The limited command never leaves its range."""
    plant = ff_plant
    lo, hi = plant.command_lower, plant.command_upper
    gen = torch.Generator().manual_seed(3)
    plant.reset(lo + torch.rand(plant.batch, *lo.shape, generator=gen, dtype=F64) * (hi - lo))
    targets = plant.sense()[1].clone()
    start = plant.start.clone()
    start[..., 1] = lo[..., 1]  # FFJ3 on its lower limit
    start = start.expand(plant.batch, *start.shape).clone()
    clipped = _reach(plant, targets, start, limit_aware=False)
    planned = _reach(plant, targets, start, limit_aware=True)
    assert float(_off_line_mm(planned).mean()) < 0.8 * float(_off_line_mm(clipped).mean())
    assert float(planned.error_mm.mean()) <= float(clipped.error_mm.mean())
    assert int((planned.error_mm <= 0.01).sum()) == plant.batch
    assert float(planned.steps.double().mean()) < float(clipped.steps.double().mean())
    assert bool(((planned.commands >= lo - 1e-12) & (planned.commands <= hi + 1e-12)).all())


def test_a_reach_that_meets_no_limit_is_the_same_either_way(ff_plant):
    """The paper's 18 targets around the start fingertip: no command reaches its limit, so the re-plan never acts
    and the two loops are bit for bit equal."""
    plant = ff_plant.with_batch(18)
    plant.reset()
    targets = protocol.targets(plant.sense()[1][0, 0])[:, None]  # (18, 1, 3)
    start = plant.start.expand(18, *plant.start.shape).clone()
    clipped = _reach(plant, targets, start, limit_aware=False)
    planned = _reach(plant, targets, start, limit_aware=True)
    lo, hi = plant.command_lower, plant.command_upper
    mask = plant.command_mask.bool()
    on_limit = ((clipped.commands <= lo) | (clipped.commands >= hi)) & mask
    assert not bool(on_limit.any())
    assert torch.equal(planned.x, clipped.x) and torch.equal(planned.commands, clipped.commands)


def test_under_delayed_vision_the_step_is_clipped_as_before(ff_plant):
    """Under a delay the loop already runs near its margin; re-planned there the learned map's mean error grew
    18-fold on the MuJoCo hand, so the re-plan is off under delayed or noisy vision (as the holding gain is). The
    same reaches without the delay show that the re-plan would have acted."""
    from cortex_ik.perturb import Delay

    plant = ff_plant.with_batch(12)
    lo, hi = plant.command_lower, plant.command_upper
    gen = torch.Generator().manual_seed(3)
    plant.reset(lo + torch.rand(12, *lo.shape, generator=gen, dtype=F64) * (hi - lo))
    targets = plant.sense()[1].clone()
    start = plant.start.clone()
    start[..., 1] = lo[..., 1]
    start = start.expand(12, *start.shape).clone()
    ctrl = urdf_controller(plant, SHADOW_HAND, "pinv")

    def run(limit_aware: bool, perturbations):
        plant.reset(start)
        return reach_plant(plant, ctrl, targets, start_state=plant.get_state(), start_commands=start, lead_s=0.0,
                           perturbations=perturbations, settings=ReachSettings(limit_aware=limit_aware))

    delayed = [run(flag, [Delay(50)]) for flag in (False, True)]
    assert torch.equal(delayed[0].x, delayed[1].x) and torch.equal(delayed[0].commands, delayed[1].commands)
    seeing = [run(flag, []) for flag in (False, True)]
    assert not torch.equal(seeing[0].commands, seeing[1].commands)
