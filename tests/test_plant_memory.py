"""A command plant's babbled posture memory (:class:`cortex_ik.plant_reach.PostureMemory`): a uniform sample of the
run's babbling movements, saved in its checkpoint, from which ``reach_plant``'s corrective submovements start by
default, with no memory sensed. On the user finger of examples/ (a numpy plant, deterministic)."""

from __future__ import annotations

import copy

import pytest
import torch

from conftest import suite_hidden_targets
from cortex_ik.controllers import DirectController
from cortex_ik.perturb import Rotate
from cortex_ik.plant_reach import PLANT_MEMORY, PostureMemory, reach_plant
from cortex_ik.reach import DEFAULT_SUBMOVEMENTS


def _stream(n: int, start: int = 0, fingers: int = 2):
    """(n, F, 2) commands, (n, F, 3) joints, (n, F, 3) fingertips whose first entry is the item's index."""
    index = torch.arange(start, start + n, dtype=torch.float64)[:, None, None]
    return index.expand(n, fingers, 2).clone(), index.expand(n, fingers, 3) + 0.5, index.expand(n, fingers, 3) - 0.5


def _masks(fingers: int = 2):
    return torch.ones(fingers, 2, dtype=torch.bool), torch.ones(fingers, 3, dtype=torch.bool)


def test_the_memory_keeps_the_first_items_then_a_uniform_sample_of_the_stream():
    memory = PostureMemory(*_masks(), size=10, seed=1)
    assert memory.memory() is None
    memory.step(*_stream(6))
    c, q, x = memory.memory()
    assert c.shape == (6, 2, 2) and torch.equal(c[:, 0, 0], torch.arange(6.0))  # the first ones, in order
    memory.step(*_stream(94, start=6))
    c, q, x = memory.memory()
    assert c.shape == (10, 2, 2) and memory.seen == 100
    # every kept triple is one item of the stream, whole: its commands, joints and fingertips together
    assert torch.equal(q, c[..., :1].expand(10, 2, 3) + 0.5) and torch.equal(x, c[..., :1].expand(10, 2, 3) - 0.5)
    assert len(set(c[:, 0, 0].tolist())) == 10
    # uniform: over many seeds every part of the stream is kept as often (here each half half the time)
    late = []
    for seed in range(200):
        m = PostureMemory(*_masks(), size=10, seed=seed)
        for k in range(0, 1000, 50):
            m.step(*_stream(50, start=k))
        late.append(float((m.memory()[0][:, 0, 0] >= 500).double().mean()))
    assert abs(sum(late) / len(late) - 0.5) < 0.03
    same = PostureMemory(*_masks(), size=10, seed=1)
    same.step(*_stream(6))
    same.step(*_stream(94, start=6))
    assert torch.equal(same.memory()[0], c)  # seeded
    other = PostureMemory(*_masks(), size=10, seed=2)
    other.step(*_stream(100))
    assert not torch.equal(other.memory()[0], c)


def test_the_memory_resumes_bit_for_bit_and_refuses_another_shape():
    memory = PostureMemory(*_masks(), size=8, seed=3)
    memory.step(*_stream(20))
    state = copy.deepcopy(memory.state_dict())
    memory.step(*_stream(30, start=20))
    again = PostureMemory(*_masks(), size=8, seed=99)
    again.load_state_dict(state)
    again.step(*_stream(30, start=20))
    for a, b in zip(memory.memory(), again.memory(), strict=True):
        assert torch.equal(a, b)
    with pytest.raises(ValueError, match=r"^posture memory: a state of shapes"):
        PostureMemory(*_masks(3), size=8).load_state_dict(state)
    with pytest.raises(ValueError, match=r"^posture memory: a state of shapes"):
        PostureMemory(*_masks(), size=9).load_state_dict(state)


def test_bad_memory_input_is_refused_in_one_line():
    with pytest.raises(ValueError, match=r"^size: expected a positive integer, got 0"):
        PostureMemory(*_masks(), size=0)
    with pytest.raises(ValueError, match=r"^proprio_mask: expected 2 fingers"):
        PostureMemory(torch.ones(2, 2, dtype=torch.bool), torch.ones(3, 3, dtype=torch.bool))
    memory = PostureMemory(*_masks(), size=4)
    c, q, x = _stream(5)
    for args, name in (((c[:, :1], q, x), "commands"), ((c, q[..., :2], x), "theta"), ((c, q, x[:4]), "x")):
        with pytest.raises(ValueError, match=rf"^{name}: expected shape"):
            memory.step(*args)
    assert memory.seen == 0 and memory.memory() is None  # nothing half-kept


@pytest.fixture(scope="module")
def babbled(user_finger_run):
    """The conftest user-finger run, its babbled memory, and 24 hidden targets over its whole command box."""
    plant, start, targets = suite_hidden_targets(user_finger_run.plant, 24, 5)
    return user_finger_run, user_finger_run.posture_memory.memory(), plant, start, targets


def test_the_run_babbles_its_memory_and_its_checkpoint_carries_it(babbled, tmp_path):
    from cortex_ik.checkpoint import babbled_posture_memory, load_checkpoint, save_checkpoint

    trainer, memory, plant, _, _ = babbled
    commands, theta, x = memory
    assert trainer.posture_memory.seen == trainer.movements == 1000
    assert commands.shape[0] == min(PLANT_MEMORY, trainer.movements)
    lo, hi = plant.command_lower, plant.command_upper
    assert bool(((commands >= lo - 1e-12) & (commands <= hi + 1e-12)).all())
    assert x.shape == (commands.shape[0], plant.n_fingers, 3) and bool(torch.isfinite(theta).all())
    save_checkpoint(tmp_path / "c.pt", trainer)
    ckpt = load_checkpoint(tmp_path / "c.pt")  # the model's file, without the resume state
    for a, b in zip(babbled_posture_memory(ckpt, plant), memory, strict=True):
        assert torch.equal(a, b.to(a))
    assert babbled_posture_memory({k: v for k, v in ckpt.items() if k != "posture_memory"}, plant) is None


def test_with_a_memory_reach_plant_makes_submovements_by_default_and_senses_none(babbled):
    """memory=M: the default is submovements=DEFAULT_SUBMOVEMENTS, bit for bit, from M (the plant's memo stays empty:
    nothing sensed); without one, one movement; open loop or perturbed, one movement with or without it."""
    trainer, memory, plant, start, targets = babbled
    ctrl = DirectController(trainer.net)
    fresh = plant.with_batch(targets.shape[0])
    fresh.memo.clear()
    default = reach_plant(fresh, ctrl, targets, start_state=start, memory=memory, tol_mm=0.01)
    assert "posture_memory" not in fresh.memo  # the babbled memory, none sensed
    explicit = reach_plant(fresh, ctrl, targets, start_state=start, memory=memory, tol_mm=0.01,
                           submovements=DEFAULT_SUBMOVEMENTS)
    assert torch.equal(default.x, explicit.x) and torch.equal(default.submovements, explicit.submovements)
    one = reach_plant(fresh, ctrl, targets, start_state=start)
    assert one.submovements is None
    missed = one.error_mm > 0.01
    assert bool(missed.any()), "the fixture should leave some target missed in one movement"
    made = default.submovements
    assert bool((made[missed] >= 1).all()) and int(made[~missed].sum()) == 0
    assert torch.equal(default.error_mm[~missed], one.error_mm[~missed])  # a finger that reached made none
    for kw in ({"open_loop": True}, {"perturbations": [Rotate(10)]}):
        with_memory = reach_plant(fresh, ctrl, targets, start_state=start, memory=memory, **kw)
        without = reach_plant(fresh, ctrl, targets, start_state=start, **kw)
        assert with_memory.submovements is None and torch.equal(with_memory.x, without.x)
    assert "posture_memory" not in fresh.memo


def test_a_bad_memory_is_a_one_line_error(babbled):
    trainer, (commands, theta, x), plant, start, targets = babbled
    ctrl = DirectController(trainer.net)
    bad_x = x.clone()
    bad_x[0, 0, 0] = float("nan")
    cases = [((commands, theta), r"^memory: expected \(commands, sensed joints, sensed fingertips\), got tuple of 2"),
             ("memory", r"^memory: expected \(commands, sensed joints, sensed fingertips\), got str"),
             ((commands[:, :, :1], theta, x), r"^memory: expected commands of shape"),
             ((commands, theta[:3], x), r"^memory: expected sensed joints of shape"),
             ((commands, theta, x[..., :2]), r"^memory: expected fingertips of shape"),
             ((commands[:0], theta[:0], x[:0]), r"^memory: expected commands of shape \(M >= 1"),
             ((commands, theta, bad_x), r"^memory: its fingertips hold NaN or inf")]
    for memory, message in cases:
        with pytest.raises(ValueError, match=message):
            reach_plant(plant, ctrl, targets, start_state=start, memory=memory)
    with pytest.raises(ValueError, match=r"^submovements: expected an integer >= 0 or None"):
        reach_plant(plant, ctrl, targets, start_state=start, memory=(commands, theta, x), submovements=-1)


def test_a_submovement_starts_from_the_memory_given(user_finger_run):
    """A memory that holds the hidden targets' own command vectors (and what was sensed at them): a target missed in
    one movement is reached by its first submovement, which moves the commands to its own vector."""
    trainer, n = user_finger_run, 24
    p = trainer.plant.with_batch(n)
    p.reset()
    start = p.get_state()
    lo, hi = p.command_lower, p.command_upper
    u = torch.rand(n, *lo.shape, generator=torch.Generator().manual_seed(7), dtype=lo.dtype)
    commands = (lo + u * (hi - lo)) * p.command_mask
    p.apply(commands, 2.0)
    theta, targets = p.sense()
    p.set_state(start)
    ctrl = DirectController(trainer.net)
    one = reach_plant(p, ctrl, targets, start_state=start)
    missed = one.error_mm > 0.01
    assert bool(missed.any()), "the draw should leave some target missed in one movement (1.9 mm when written)"
    own = reach_plant(p, ctrl, targets, start_state=start, memory=(commands, theta, targets), tol_mm=0.01)
    assert bool((own.submovements[missed] == 1).all()) and float(own.error_mm.max()) <= 0.01


def test_a_finger_that_a_submovement_left_worse_off_goes_back_to_where_it_was_best(user_finger_run):
    """A controller that never moves (G = 0) and a one-entry memory at a corner of the command box: every finger
    makes its submovement to the corner; one that ends there more than tol_mm farther than at its best (the start)
    goes back to the commands it held there and ends where it had been; the others stay at the corner."""
    trainer, n = user_finger_run, 24
    still = copy.deepcopy(trainer.net)
    with torch.no_grad():
        still.w.zero_()
        still.z.zero_()
    plant, start, targets = suite_hidden_targets(trainer.plant, n, 5)
    one = reach_plant(plant, DirectController(still), targets, start_state=start)
    corner = plant.command_lower[None] * plant.command_mask  # (1, F, U)
    p = plant.with_batch(1)
    p.reset(corner)
    p.apply(corner, 2.0)
    theta, x = p.sense()
    away = (targets - x).norm(dim=-1) * 1000.0  # (B, F) at the corner
    tol = 0.01
    r = reach_plant(plant, DirectController(still), targets, start_state=start, memory=(corner, theta, x),
                    submovements=1, tol_mm=tol)
    back = away > one.error_mm + tol
    assert bool(back.any()) and bool((~back).any()), "the draw should put some targets on either side"
    assert bool((r.submovements[back] == 2).all()) and bool((r.submovements[~back] == 1).all())
    torch.testing.assert_close(r.error_mm[back], one.error_mm[back], rtol=0, atol=1e-3)
    torch.testing.assert_close(r.error_mm[~back], away[~back], rtol=0, atol=1e-3)
