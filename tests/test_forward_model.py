"""The forward model babbled alongside G: it leaves G's run untouched and its damped inverse is a better map."""

from __future__ import annotations

from dataclasses import asdict

import torch

from cortex_ik.checkpoint import load_checkpoint, plant_and_net, plant_forward_net, save_checkpoint
from cortex_ik.controllers import ForwardModelController
from cortex_ik.training import BabbleConfig, Trainer


def _run(**kw) -> Trainer:
    trainer = Trainer(BabbleConfig(movements=2000, eval_points=2, **kw))
    trainer.run()
    return trainer


def test_a_forward_model_leaves_the_direct_run_bit_for_bit_unchanged():
    plain, with_forward = _run(), _run(forward_model=True)
    assert plain.forward_net is None and with_forward.forward_net is not None
    for a, b in zip(plain.history, with_forward.history, strict=True):
        torch.testing.assert_close(a["reach_error_mm"], b["reach_error_mm"], rtol=0, atol=0)
        torch.testing.assert_close(a["open_loop_error_mm"], b["open_loop_error_mm"], rtol=0, atol=0)
    for name, p in plain.net.named_parameters():
        torch.testing.assert_close(p, dict(with_forward.net.named_parameters())[name], rtol=0, atol=0)


def test_the_forward_models_inverse_is_closer_to_the_true_inverse_than_g():
    trainer = _run(forward_model=True)
    final = trainer.summary()["fingers"]["rh_fftip"]["final"]
    forward = final["forward"]
    assert forward["inverse_error"] < 0.5 * final["inverse_error"]  # ‖JG − I‖: measured 0.08 against 0.45
    assert forward["open_loop_error_mm_mean"] < 0.5 * final["open_loop_error_mm_mean"]
    assert forward["reach_error_mm_max"] < 0.01


def test_a_user_plant_checkpoint_rebuilds_its_forward_model(tmp_path):
    trainer = Trainer(BabbleConfig(plant="user", model="examples/user_plant_finger.py", movements=600,
                                   eval_points=1))
    trainer.run()
    save_checkpoint(tmp_path / "c.pt", trainer)
    ckpt = load_checkpoint(tmp_path / "c.pt")
    plant, _ = plant_and_net(ckpt, batch=4)
    fnet = plant_forward_net(ckpt, plant)
    theta = plant.sense()[0]
    with torch.no_grad():
        torch.testing.assert_close(fnet(theta), trainer.forward_net(theta))
        gain = ForwardModelController(fnet)(theta)  # (4, 1, U, 3): a right inverse of A up to the damping
        product = fnet(theta) @ gain
    torch.testing.assert_close(product, torch.eye(3, dtype=product.dtype).expand_as(product), atol=0.05, rtol=0)


def test_a_run_with_a_forward_model_resumes_bit_for_bit_from_its_two_files(tmp_path):
    """The forward model is part of the model (checkpoint.pt); its learner's normal equations are resume state."""
    cfg = BabbleConfig(movements=800, eval_points=4, batch=100, n_basis=16, seed=3, forward_model=True, eval_batch=1)
    reference = Trainer(cfg)
    reference.run()
    path = tmp_path / "checkpoint.pt"

    def save_at_400(tr):
        if tr.movements == 400:
            save_checkpoint(path, tr)

    Trainer(cfg).run(on_checkpoint=save_at_400)
    model_only = load_checkpoint(path)
    assert "forward_net" in model_only and "forward_learner" not in model_only
    resumed = Trainer.from_checkpoint(load_checkpoint(path, resume_state=True))
    assert resumed.movements == 400
    resumed.run()
    for (name, p), q in zip(resumed.forward_net.named_parameters(), reference.forward_net.parameters(), strict=True):
        assert torch.equal(p, q), name
    for (name, p), q in zip(resumed.net.named_parameters(), reference.net.parameters(), strict=True):
        assert torch.equal(p, q), name


def test_planning_with_the_forward_model_uses_it_at_every_evaluation_and_resumes(tmp_path):
    """``limit_model="forward"`` turns the forward model on (its own K), solves it at each evaluation and plans the
    limit-aware reaches with it: G and the babbling are unchanged, the reaches differ where a joint is blocked, and
    the run resumes bit for bit."""
    import pytest

    base = dict(urdf="robots/shadow_hand.urdf", movements=600, eval_points=3, n_basis=16, probe_size=16, seed=2,
                limit_method="replan", eval_batch=1)  # each at its point: on_eval reads the forward model then
    plain = Trainer(BabbleConfig(**base, limit_model="map"))
    plain.run()
    assert plain.forward_net is None
    cfg = BabbleConfig(**base, limit_model="forward", forward_basis=8)
    planned = Trainer(cfg)
    assert planned.forward_net is not None and planned.forward_net.n_basis == 8
    history = []
    planned.run(on_eval=lambda rec: history.append(planned.forward_net.w.detach().clone()))
    assert float(history[0].abs().max()) == 0  # nothing babbled yet at the first evaluation (G is 0 too)
    assert float(history[1].abs().max()) > 0 and not torch.equal(history[1], history[2])  # solved at each one
    for name, p in plain.net.named_parameters():
        assert torch.equal(p, dict(planned.net.named_parameters())[name]), name
    differs = [not torch.equal(a["reach_error_mm"], b["reach_error_mm"])
               for a, b in zip(plain.history, planned.history, strict=True)]
    assert any(differs)  # the little finger starts on its LFJ5 limit: its plan uses A there
    path = tmp_path / "checkpoint.pt"
    Trainer(cfg).run(on_checkpoint=lambda tr: save_checkpoint(path, tr) if tr.movements == 200 else None)
    resumed = Trainer.from_checkpoint(load_checkpoint(path, resume_state=True))
    resumed.run()
    for a, b in zip(resumed.history, planned.history, strict=True):
        assert torch.equal(a["reach_error_mm"], b["reach_error_mm"])
    with pytest.raises(ValueError, match="^limit_model: expected one of map, forward, got 'exact'"):
        BabbleConfig(limit_model="exact").validate()
    with pytest.raises(ValueError, match="^limit_model: 'forward' plans with the babbled forward model, but "
                                         "forward_model is False"):
        BabbleConfig(limit_model="forward", forward_model=False).validate()
    with pytest.raises(ValueError, match="^forward_basis: expected a positive integer, got 0"):
        BabbleConfig(forward_basis=0).validate()


def test_a_hand_plans_with_a_position_model_by_default_and_a_finger_as_the_paper():
    """The plant-dependent defaults: a URDF hand of several fingers re-plans with a forward model of where the
    fingertip is (--n-basis units; a displacement model babbled only to plan with has 16), one finger (the paper)
    and command plants project with G's own; --forward-model keeps --n-basis units; a saved config from before
    these fields resumes as it was trained."""
    from dataclasses import asdict

    from cortex_ik.direct import FourierPositionModel, PositionModel
    from cortex_ik.training import FORWARD_PLAN_BASIS

    hand = Trainer(BabbleConfig(urdf="robots/shadow_hand.urdf", movements=100, eval_points=1, n_basis=8,
                                probe_size=8))
    cfg = hand.config
    assert (cfg.limit_method, cfg.limit_model, cfg.forward_basis, cfg.forward_kind, cfg.position_basis) == (
        "replan", "forward", None, "position", "fourier")  # the Shadow hand has no mimic joints
    assert isinstance(hand.forward_net, FourierPositionModel)
    assert hand.evaluator.settings.limit_method == "replan"
    gaussian = Trainer(BabbleConfig(urdf="robots/shadow_hand.urdf", movements=100, eval_points=1, n_basis=8,
                                    probe_size=8, position_basis="gaussian"))
    assert gaussian.config.forward_basis == 8  # --n-basis units
    assert isinstance(gaussian.forward_net, PositionModel) and gaussian.forward_net.n_basis == 8
    small = BabbleConfig(urdf="robots/shadow_hand.urdf", n_basis=8, forward_kind="displacement").resolved(5)
    assert small.forward_basis == FORWARD_PLAN_BASIS
    finger = Trainer(BabbleConfig(movements=100, eval_points=1, n_basis=8, probe_size=8)).config
    assert (finger.limit_method, finger.limit_model, finger.forward_basis) == ("project", "map", None)
    measured = BabbleConfig(urdf="robots/shadow_hand.urdf", n_basis=8, forward_model=True,
                            position_basis="gaussian").resolved(5)
    assert (measured.limit_model, measured.forward_basis) == ("forward", 8)
    off = BabbleConfig(urdf="robots/shadow_hand.urdf", forward_model=False).resolved(5)
    assert (off.limit_method, off.limit_model, off.forward_basis) == ("replan", "map", None)
    old = {k: v for k, v in asdict(cfg).items()
           if k not in ("limit_method", "limit_model", "forward_basis", "forward_ridge", "forward_kind",
                        "position_basis", "fourier_order")}
    restored = BabbleConfig.from_dict(old)
    assert (restored.limit_method, restored.limit_model) == ("project", "map")
    assert restored.forward_ridge == restored.ridge  # its forward model was babbled with G's ridge
    assert restored.forward_kind == "displacement"  # and learned displacements


def test_the_forward_model_has_its_own_ridge():
    """The forward model is solved with ``forward_ridge``, G with ``ridge``; left out, it is G's (every run before
    it existed, and every default); the value is saved resolved; a bad one is refused by name."""
    import pytest

    from cortex_ik.training import POSITION_RIDGE

    base = dict(urdf="robots/shadow_hand.urdf", movements=100, eval_points=1, n_basis=8, probe_size=8,
                forward_kind="displacement")
    default = Trainer(BabbleConfig(**base, forward_model=True))
    assert default.forward_learner.ridge == default.config.forward_ridge == default.config.ridge == 1e-3
    given = Trainer(BabbleConfig(**base, forward_model=True, forward_ridge=1e-4))
    assert given.forward_learner.ridge == 1e-4 and given.learner.ridge == 1e-3
    assert BabbleConfig.from_dict(asdict(given.config)).forward_ridge == 1e-4
    default.run()
    given.run()
    for (name, p), q in zip(default.net.named_parameters(), given.net.parameters(), strict=True):
        assert torch.equal(p, q), name  # G and its babbling are untouched
    assert not torch.equal(default.forward_net.w, given.forward_net.w)
    position = Trainer(BabbleConfig(**{**base, "forward_kind": "position"}, forward_model=True))
    assert position.forward_learner.ridge == position.config.forward_ridge == POSITION_RIDGE["float64"]
    with pytest.raises(ValueError, match="^forward_ridge: expected a finite positive number, got -1"):
        BabbleConfig(forward_ridge=-1.0).validate()


def test_a_hand_checkpoint_gives_back_its_plan_and_eval_reach_plans_as_training_did(tmp_path):
    import argparse
    from pathlib import Path

    from conftest import load_script
    from cortex_ik.checkpoint import hand_and_net, hand_forward_net, limit_plan

    trainer = Trainer(BabbleConfig(urdf="robots/shadow_hand.urdf", movements=300, eval_points=1, n_basis=8,
                                   probe_size=8))
    trainer.run()
    save_checkpoint(tmp_path / "c.pt", trainer)
    ckpt = load_checkpoint(tmp_path / "c.pt")
    assert limit_plan(ckpt) == {"limit_method": "replan", "limit_model": "forward"}
    hand, _, q0 = hand_and_net(ckpt)
    fnet = hand_forward_net(ckpt, hand)
    with torch.no_grad():
        torch.testing.assert_close(fnet(q0[None]), trainer.forward_net(q0[None]), rtol=0, atol=0)
    old = {**ckpt, "config": {k: v for k, v in ckpt["config"].items() if k not in ("limit_method", "limit_model")}}
    assert limit_plan(old) == {"limit_method": "project", "limit_model": "map"}
    reach_script = load_script(Path(__file__).resolve().parent.parent / "eval" / "reach.py", "_fwd_reach")
    args = argparse.Namespace(checkpoint=tmp_path / "c.pt", controller="direct", urdf=None, tip=None, base=None)
    _, controller, _ = reach_script.load_plant_and_controller(args, ckpt)
    assert controller.forward_net is not None
    with torch.no_grad():
        torch.testing.assert_close(controller.forward_model(q0[None]), fnet(q0[None]), rtol=0, atol=0)
