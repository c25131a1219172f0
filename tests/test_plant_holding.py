"""The holding gain of a command plant's closed loop: once the movement is made, ``reach_plant`` raises the loop's
gain from the GO signal to ``hold_gain`` times it (:func:`cortex_ik.plant_reach.holding_factor`), so a small error
left against the servos' friction and lag winds the command up faster. On the user finger of examples/ (a numpy
plant with servo lag and a rate limit, deterministic)."""

from __future__ import annotations

import math

import pytest
import torch

from conftest import suite_hidden_targets
from cortex_ik.controllers import DirectController
from cortex_ik.perturb import Delay
from cortex_ik.plant_reach import HOLD_FROM_S, HOLD_GAIN, HOLD_RAMP_S, holding_factor, reach_plant


@pytest.fixture(scope="module")
def trained(user_finger_run):
    """The user-finger run of conftest (1,000 movements) and 48 hidden targets over its whole command box."""
    plant, start, targets = suite_hidden_targets(user_finger_run.plant, 48, 5)
    return user_finger_run, plant, start, targets


def test_the_holding_factor_rises_from_one_to_the_gain_after_the_movement():
    assert HOLD_GAIN > 1
    times = torch.tensor([0.0, HOLD_FROM_S, HOLD_FROM_S + HOLD_RAMP_S / 2, HOLD_FROM_S + HOLD_RAMP_S, 10.0],
                         dtype=torch.float64)
    want = [1.0, 1.0, 1.0 + (HOLD_GAIN - 1.0) / 2, HOLD_GAIN, HOLD_GAIN]
    assert holding_factor(times).tolist() == pytest.approx(want, rel=1e-15)
    assert [holding_factor(float(t)) for t in times] == pytest.approx(want, rel=1e-15)
    assert holding_factor(times, 1.0) == 1.0 and holding_factor(5.0, 3.0) == 3.0


def test_the_movement_is_the_same_and_the_hold_gets_closer(trained):
    """Until HOLD_FROM_S the default reach is the GO signal's alone (hold_gain=1) bit for bit, so the movement and
    its speed profile are unchanged; after it, the loop ends nearer the targets."""
    trainer, plant, start, targets = trained
    ctrl = DirectController(trainer.net)
    plain = reach_plant(plant, ctrl, targets, start_state=start, hold_gain=1.0)
    held = reach_plant(plant, ctrl, targets, start_state=start)
    k = round(HOLD_FROM_S / float(plain.t[1] - plain.t[0]))
    assert torch.equal(held.x[:k + 1], plain.x[:k + 1]) and torch.equal(held.commands[:k + 1], plain.commands[:k + 1])
    assert not torch.equal(held.x, plain.x)
    assert int((held.error_mm <= 0.01).sum()) > int((plain.error_mm <= 0.01).sum())
    near = (plain.error_mm <= 0.1) & (plain.error_mm > 1e-6)  # the reaches the hold is for: a small error left
    assert bool(near.any()) and bool((held.error_mm[near] < plain.error_mm[near]).all())


def test_the_hold_is_off_under_delayed_vision_and_in_the_open_loop(trained):
    trainer, plant, start, targets = trained
    ctrl = DirectController(trainer.net)
    for kwargs in ({"perturbations": [Delay(50)]}, {"open_loop": True}):
        default = reach_plant(plant, ctrl, targets, start_state=start, **kwargs)
        off = reach_plant(plant, ctrl, targets, start_state=start, hold_gain=1.0, **kwargs)
        assert torch.equal(default.x, off.x) and torch.equal(default.commands, off.commands)


@pytest.mark.parametrize("bad", [True, 0.5, 0, -2.0, math.inf, math.nan, "4"])
def test_a_bad_hold_gain_is_a_one_line_error(trained, bad):
    trainer, plant, start, targets = trained
    with pytest.raises(ValueError, match=r"^hold_gain: expected a finite number >= 1") as info:
        reach_plant(plant, DirectController(trainer.net), targets, start_state=start, hold_gain=bad)
    assert "\n" not in str(info.value)
