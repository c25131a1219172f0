"""A run's evaluations in blocks (BabbleConfig.eval_batch): several networks' reaches in one loop, each as alone."""

from __future__ import annotations

import copy

import pytest
import torch

from cortex_ik.direct import DirectNet, PositionModel, stack_networks
from cortex_ik.hand import Hand
from cortex_ik.training import BabbleConfig, Trainer

HAND = dict(urdf="robots/shadow_hand.urdf", movements=600, eval_points=5, n_basis=16, probe_size=16, seed=2)
MM = 1e-9  # the batched kernels' rounding is ~1e-14 mm; anything a block changed for real would be far larger
#: A closed-loop reach that ends this far off has not converged: an early network's finger crawling along a limit,
#: whose path a rounding difference sends elsewhere (the same network's reach moves by millimetres with the other
#: targets in its batch, one at a time too). Those are compared by outcome only.
UNCONVERGED_MM = 1.0


def _errors_match(ra: dict, rb: dict, prefix: str = "") -> None:
    """Two evaluations' errors: equal to MM, but for the closed-loop reaches that did not converge (by outcome)."""
    for key in ("open_loop_error_mm", "inverse_error_fingers"):
        torch.testing.assert_close(ra[prefix + key], rb[key], rtol=0, atol=MM)
    converged = ra[prefix + "reach_error_mm"] < UNCONVERGED_MM
    torch.testing.assert_close(ra[prefix + "reach_error_mm"][converged], rb["reach_error_mm"][converged], rtol=0,
                               atol=MM)
    assert bool((rb["reach_error_mm"][~converged] > UNCONVERGED_MM / 2).all())


def _histories_match(a: list[dict], b: list[dict]) -> None:
    assert [r["movements"] for r in a] == [r["movements"] for r in b]
    for ra, rb in zip(a, b, strict=True):
        assert set(ra) == set(rb)
        assert ra["loss"] == rb["loss"] or (ra["loss"] != ra["loss"] and rb["loss"] != rb["loss"])
        _errors_match(ra, rb)
        assert ra["inverse_error"] == pytest.approx(rb["inverse_error"], abs=1e-12)


@pytest.mark.parametrize("limit_model", ["map", "forward"])
def test_a_hand_run_in_blocks_records_what_it_records_at_each_point(limit_model):
    """Blocks of 4 over 6 evaluations ([0..3], [4, 5]): the same records, in order, as one at a time; the same
    network bit for bit (babbling never reads an evaluation); the end's measures on the last record only."""
    one = Trainer(BabbleConfig(**HAND, limit_model=limit_model, eval_batch=1))
    one.run()
    seen, states = [], []
    blocks = Trainer(BabbleConfig(**HAND, limit_model=limit_model, eval_batch=4))
    blocks.run(on_eval=lambda rec: (seen.append(rec["movements"]), states.append(blocks.movements)))
    _histories_match(one.history, blocks.history)
    assert seen == [r["movements"] for r in one.history] == [0, 200, 300, 400, 500, 600]  # batch 100
    assert states == [400] * 4 + [600] * 2  # each block reported at its last point
    for (name, p), q in zip(blocks.net.named_parameters(), one.net.parameters(), strict=True):
        assert torch.equal(p, q), name
    if limit_model == "forward":  # the hand's position model is measured at the end, on the last record
        assert "forward_reach_error_mm" in blocks.history[-1] and "corrected_reach_error_mm" in blocks.history[-1]
        assert not any("forward_reach_error_mm" in r for r in blocks.history[:-1])
        torch.testing.assert_close(blocks.history[-1]["corrected_reach_error_mm"],
                                   one.history[-1]["corrected_reach_error_mm"], rtol=0, atol=0)
    assert blocks.history[2]["reach_error_mm"].shape == (18, 5)



@pytest.mark.parametrize("config", [dict(shared_context=False, learner="sgd", batch=10),  # the paper's regime
                                    dict(learner="adam", batch=20)], ids=["per-pair-sgd", "adam"])
def test_a_finger_run_of_gradient_learners_in_blocks_records_what_it_records_at_each_point(config):
    """The default finger (a hand of one finger) with the paper's per-(i, j) fields and a gradient learner, whose
    networks change at every step: blocks of 4 record what one evaluation at a time records."""
    cfg = dict(movements=200, eval_points=5, n_basis=16, probe_size=16, seed=2, **config)
    one = Trainer(BabbleConfig(**cfg, eval_batch=1))
    one.run()
    blocks = Trainer(BabbleConfig(**cfg, eval_batch=4))
    blocks.run()
    assert len(blocks.history) == 6
    _histories_match(one.history, blocks.history)
    for (name, p), q in zip(blocks.net.named_parameters(), one.net.parameters(), strict=True):
        assert torch.equal(p, q), name

def test_evaluate_many_is_each_network_evaluated_alone():
    """Three different networks (an untrained one and two stages of a run), with their forward models: each record
    of one loop equals that network's own evaluation."""
    trainer = Trainer(BabbleConfig(**HAND, limit_model="forward", eval_batch=1))
    nets, forwards = [copy.deepcopy(trainer.net)], [copy.deepcopy(trainer.forward_net)]
    for _ in range(2):
        for _ in range(3):
            trainer.step()
        trainer.learner.sync()
        trainer.forward_learner.sync()
        nets.append(copy.deepcopy(trainer.net))
        forwards.append(copy.deepcopy(trainer.forward_net))
    ev = trainer.evaluator
    many = ev.evaluate_many(iter(nets), iter(forwards))  # any iterables, each read once
    from cortex_ik.reach import DirectController

    alone = [ev(n, DirectController(n, f)) for n, f in zip(nets, forwards, strict=True)]
    assert float(alone[1]["reach_error_mm"].max()) != float(alone[2]["reach_error_mm"].max())  # really different
    for a, b in zip(many, alone, strict=True):
        for key in ("reach_error_mm", "open_loop_error_mm", "inverse_error_fingers"):
            torch.testing.assert_close(a[key], b[key], rtol=0, atol=MM)
    with pytest.raises(ValueError, match=r"^forward_nets: expected 3 models, one per network, got 2$"):
        ev.evaluate_many(nets, forwards[:2])


def test_stacked_networks_and_a_repeated_hand_are_their_parts_side_by_side():
    hand = Hand("robots/shadow_hand.urdf", dtype=torch.float64)
    gen = torch.Generator().manual_seed(0)
    nets = [DirectNet(hand.lower, hand.upper, joint_mask=hand.joint_mask, n_basis=8, generator=gen,
                      dtype=torch.float64) for _ in range(3)]
    with torch.no_grad():
        for net in nets:
            net.w.normal_(generator=gen)
            net.z.normal_(generator=gen)
    stack = stack_networks(nets)
    twice = hand.repeated(3)
    assert stack.chain_shape == (15,) and twice.chain_shape == (15,) and twice.width == hand.width
    q = hand.lower + (hand.upper - hand.lower) * torch.rand(7, *hand.lower.shape, generator=gen, dtype=torch.float64)
    g = stack(q.repeat(1, 3, 1))
    for c, net in enumerate(nets):
        torch.testing.assert_close(g[:, 5 * c:5 * (c + 1)], net(q), rtol=0, atol=1e-13)
        torch.testing.assert_close(twice.fk(q.repeat(1, 3, 1))[:, 5 * c:5 * (c + 1)], hand.fk(q), rtol=0, atol=0)
    models = [PositionModel(hand.lower, hand.upper, joint_mask=hand.joint_mask, n_basis=8, generator=gen,
                            dtype=torch.float64)
              for _ in range(2)]
    assert isinstance(stack_networks(models), PositionModel)

    with pytest.raises(ValueError, match=r"^nets: expected one or more networks, got none$"):
        stack_networks([])
    finger = DirectNet(hand.fingers[0].lower, hand.fingers[0].upper, n_basis=8)
    with pytest.raises(ValueError, match=r"^nets\[0\]: expected a hand's DirectNet \(one with a finger axis\)"):
        stack_networks([finger])
    other = DirectNet(hand.lower, hand.upper, joint_mask=hand.joint_mask, n_basis=16)
    with pytest.raises(ValueError, match=r"^nets\[1\]: its class or layout differs from nets\[0\]'s$"):
        stack_networks([nets[0], other])
    with pytest.raises(ValueError, match=r"^nets\[1\]: its class or layout differs from nets\[0\]'s$"):
        stack_networks([nets[0], models[0]])
    with pytest.raises(ValueError, match=r"^copies: expected a positive integer, got 0$"):
        hand.repeated(0)


def test_eval_batch_is_checked_and_old_configs_evaluate_one_at_a_time():
    with pytest.raises(ValueError, match=r"^eval_batch: expected a positive integer, got 0"):
        BabbleConfig(eval_batch=0).validate()
    saved = BabbleConfig().__dict__.copy()
    del saved["eval_batch"]
    assert BabbleConfig.from_dict(saved).eval_batch == 1
    assert BabbleConfig().eval_batch == 16


def test_the_end_measures_the_forward_model_and_the_corrected_map_in_one_loop_as_each_alone():
    """A URDF run's last record measures A's damped inverse and G + A⁺(I − AG) side by side (A⁺ is the corrected map
    of G = 0): each as its own controller's evaluation gives it."""
    from cortex_ik.controllers import CorrectedController, ForwardModelController

    trainer = Trainer(BabbleConfig(**HAND))  # a hand: the position model is measured at the end
    trainer.run()
    last, ev = trainer.history[-1], trainer.evaluator
    for prefix, ctrl in (("forward", ForwardModelController(trainer.forward_net)),
                         ("corrected", CorrectedController(trainer.net, trainer.forward_net))):
        _errors_match(last, ev(None, controller=ctrl), prefix=f"{prefix}_")
