"""Corrective submovements in a command plant: ``reach_plant(..., submovements=N)`` moves a finger that missed to the
commands of the remembered command vector nearest its target (``plant_posture_memory``), then closes the loop again.
On the user finger of examples/ (a numpy plant with servo lag and a rate limit, deterministic)."""

from __future__ import annotations

import pytest
import torch

from conftest import suite_hidden_targets
from cortex_ik.controllers import DirectController, ForwardModelController
from cortex_ik.perturb import Rotate
from cortex_ik.plant_reach import plant_posture_memory, reach_plant


@pytest.fixture(scope="module")
def trained(user_finger_run):
    """The user-finger run of conftest (1,000 movements) and 24 hidden targets over its whole command box."""
    plant, start, targets = suite_hidden_targets(user_finger_run.plant, 24, 5)
    return user_finger_run, plant, start, targets


def test_no_submovement_is_the_plain_reach_bit_for_bit(trained):
    """submovements=0, or a tolerance no finger misses, gives the plain reach exactly (no memory is sensed)."""
    trainer, plant, start, targets = trained
    ctrl = DirectController(trainer.net)
    plain = reach_plant(plant, ctrl, targets, start_state=start, after_s=0.2)
    zero = reach_plant(plant, ctrl, targets, start_state=start, after_s=0.2, submovements=0)
    none_needed = reach_plant(plant, ctrl, targets, start_state=start, after_s=0.2, submovements=3, tol_mm=1e6)
    for other in (zero, none_needed):
        assert torch.equal(other.x, plain.x) and torch.equal(other.commands, plain.commands)
        assert torch.equal(other.t, plain.t) and other.end_index == plain.end_index
        assert torch.equal(other.error_mm, plain.error_mm) and torch.equal(other.error_after_mm, plain.error_after_mm)
    assert plain.submovements is None and zero.submovements is None
    assert int(none_needed.submovements.sum()) == 0


@pytest.mark.parametrize("which", ["direct", "forward"])
def test_submovements_reach_what_one_movement_missed(trained, which):
    """The fingers one movement left farther than tol_mm make up to N submovements and fewer of them miss; those
    that had reached stay within it (their loop stays on); the trajectory goes on through the submovements."""
    trainer, plant, start, targets = trained
    ctrl = DirectController(trainer.net) if which == "direct" else ForwardModelController(trainer.forward_net)
    one = reach_plant(plant, ctrl, targets, start_state=start, after_s=0.2)
    tol = 0.01
    corrected = reach_plant(plant, ctrl, targets, start_state=start, submovements=2, tol_mm=tol, after_s=0.2)
    missed = one.error_mm > tol
    assert bool(missed.any()), "the fixture should leave some target missed in one movement"
    made = corrected.submovements
    assert made.shape == one.error_mm.shape and int(made.max()) <= 2 + 1  # N, and a return to the best
    assert bool((made[missed] >= 1).all()) and int(made[~missed].sum()) == 0
    assert int((corrected.error_mm > tol).sum()) < int(missed.sum())
    assert float(corrected.error_mm[~missed].max()) <= tol
    assert corrected.x.shape[0] > one.x.shape[0]
    assert corrected.x.shape[0] - corrected.end_index == one.x.shape[0] - one.end_index  # after_s's rows
    assert bool((corrected.t[1:] > corrected.t[:-1]).all())  # the times go on through the submovements
    lo, hi = plant.command_lower, plant.command_upper
    assert bool(((corrected.commands >= lo - 1e-12) & (corrected.commands <= hi + 1e-12)).all())
    # each item's reach ends at its own last submovement: one that made none ends where the one movement did,
    # bit for bit, though the batch ran on for the others
    none = made.sum(-1) == 0
    assert bool(none.any()) and bool((corrected.end_rows[none] == one.end_index).all())
    assert torch.equal(corrected.error_mm[none], one.error_mm[none])
    assert torch.equal(corrected.final_x[none], one.final_x[none])
    # after_s after its own end (its loop ran on with the GO signal of the movement's end: equal to rounding)
    torch.testing.assert_close(corrected.error_after_mm[none], one.error_after_mm[none], rtol=0, atol=1e-9)
    extra = corrected.x.shape[0] - 1 - corrected.end_index
    later = corrected.x[corrected.end_rows + extra, torch.arange(corrected.x.shape[1])]  # (B, F, 3)
    assert torch.equal(corrected.error_after_mm, (later - corrected.target).norm(dim=-1) * 1000.0)
    some = ~none
    assert bool((corrected.end_rows[some] > one.end_index).all())
    assert int(corrected.end_rows.max()) == corrected.end_index


def test_the_posture_memory_is_sensed_once_inside_the_command_box(trained):
    _, plant, _, _ = trained
    commands, theta, x = plant_posture_memory(plant, 16)
    f, u = plant.command_mask.shape
    assert commands.shape == (16, f, u) and x.shape == (16, f, 3) and theta.shape[:2] == (16, f)
    assert bool(((commands >= plant.command_lower) & (commands <= plant.command_upper)).all())
    assert plant_posture_memory(plant, 16)[0] is commands  # kept on the plant
    assert plant_posture_memory(plant.with_batch(3), 16)[0] is commands  # and shared with its other batch sizes
    assert not torch.equal(plant_posture_memory(plant, 16, seed=1)[0], commands)


def test_bad_submovement_arguments_are_one_line_errors(trained):
    trainer, plant, start, targets = trained
    ctrl = DirectController(trainer.net)
    for bad in (-1, True, 1.5):
        with pytest.raises(ValueError, match=r"^submovements: expected an integer >= 0"):
            reach_plant(plant, ctrl, targets, start_state=start, submovements=bad)
    with pytest.raises(ValueError, match=r"^submovements: expected 0 here \(an open-loop reach"):
        reach_plant(plant, ctrl, targets, start_state=start, open_loop=True, submovements=1)
    with pytest.raises(ValueError, match=r"^submovements: expected 0 here \(perturbations"):
        reach_plant(plant, ctrl, targets, start_state=start, perturbations=[Rotate(10)], submovements=1)
    for bad in (0, -1.0, float("inf"), float("nan"), "0.1", True):
        with pytest.raises(ValueError, match=r"^tol_mm: expected a finite number > 0"):
            reach_plant(plant, ctrl, targets, start_state=start, submovements=1, tol_mm=bad)
