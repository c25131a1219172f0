"""A forward model of where the fingertip is (PositionModel): its Jacobian is its derivative, fitted to the fingertip
it is the kinematics' Jacobian, and a run babbles, measures and checkpoints it without touching G."""

from __future__ import annotations

from dataclasses import asdict

import pytest
import torch

from cortex_ik.babbling import LeastSquaresLearner
from cortex_ik.checkpoint import hand_and_net, hand_forward_net, load_checkpoint, save_checkpoint
from cortex_ik.controllers import ForwardModelController, damped_inverse
from cortex_ik.direct import PositionModel
from cortex_ik.kinematics import Finger
from cortex_ik.training import POSITION_RIDGE, BabbleConfig, Trainer

F64 = torch.float64


def _random_model(lower, upper, mask=None) -> PositionModel:
    model = PositionModel(lower, upper, joint_mask=mask, n_basis=6, dtype=F64,
                          generator=torch.Generator().manual_seed(1))
    gen = torch.Generator().manual_seed(2)
    with torch.no_grad():
        model.w.copy_(torch.randn(model.w.shape, generator=gen, dtype=F64))
        model.z.copy_(torch.randn(model.z.shape, generator=gen, dtype=F64) * model.joint_mask[..., None, None, None, :])
    return model


def test_the_jacobian_is_the_derivative_of_the_position_for_a_finger_and_a_padded_hand():
    finger = _random_model(torch.tensor([-0.3, 0.0, 0.0, 0.0], dtype=F64),
                           torch.tensor([0.3, 1.5, 1.5, 1.5], dtype=F64))
    q = torch.rand(5, 4, dtype=F64, generator=torch.Generator().manual_seed(3)) * 1.2
    jac = torch.autograd.functional.jacobian(lambda x: finger.position(x).sum(0), q)  # (3, 5, 4)
    torch.testing.assert_close(finger(q), jac.permute(1, 0, 2), rtol=0, atol=1e-12)
    torch.testing.assert_close(finger(q), finger._jacobian_direct(q), rtol=0, atol=1e-12)  # factored = as written
    assert finger(q).shape == (5, 3, 4) and finger.position(q).shape == (5, 3)

    lower = torch.tensor([[-0.3, 0.0, 0.0], [-1.0, 0.0, 0.0]], dtype=F64)
    upper = torch.tensor([[0.3, 1.5, 0.0], [1.0, 1.0, 2.0]], dtype=F64)
    mask = torch.tensor([[True, True, False], [True, True, True]])
    hand = _random_model(lower, upper, mask)
    qh = (lower + torch.rand(4, 2, 3, dtype=F64, generator=torch.Generator().manual_seed(4)) * (upper - lower))
    jac = torch.autograd.functional.jacobian(lambda x: hand.position(x).sum(0), qh)  # (F, 3, B, F, W)
    ref = torch.stack([jac[f, :, :, f, :] for f in range(2)], 1).permute(2, 1, 0, 3)  # (B, F, 3, W)
    torch.testing.assert_close(hand(qh), ref, rtol=0, atol=1e-12)
    torch.testing.assert_close(hand(qh[:, None]), hand._jacobian_direct(qh[:, None]), rtol=0, atol=1e-12)
    assert bool((hand(qh)[:, 0, :, 2] == 0).all())  # a padded joint moves no fingertip
    own = hand.finger(0)  # a finger's own model: its real joints only, the same map
    assert isinstance(own, PositionModel) and own.n_joints == 2
    torch.testing.assert_close(own(qh[:, 0, :2]), hand(qh)[:, 0, :, :2], rtol=0, atol=1e-12)
    torch.testing.assert_close(own.position(qh[:, 0, :2]), hand.position(qh)[:, 0], rtol=0, atol=1e-12)


def test_some_fingers_forward_model_is_the_whole_hands_at_those_fingers():
    """fingers_forward gives forward(q)[:, fingers] from those fingers' products alone; a finger's model and a
    posture of the wrong finger count are one-line errors."""
    lower = torch.tensor([[-0.3, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, -0.5, 0.0]], dtype=F64)
    upper = torch.tensor([[0.3, 1.5, 0.0], [1.0, 1.0, 2.0], [1.0, 0.5, 1.5]], dtype=F64)
    hand = _random_model(lower, upper, torch.tensor([[True, True, False], [True] * 3, [True] * 3]))
    q = lower + torch.rand(7, 3, 3, dtype=F64, generator=torch.Generator().manual_seed(5)) * (upper - lower)
    with torch.no_grad():
        for picked in ([1], [0, 2], [2, 0]):
            fingers = torch.tensor(picked)
            torch.testing.assert_close(hand.fingers_forward(q[:, fingers], fingers), hand(q)[:, fingers],
                                       rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match=r"^q: expected shape \(\.\.\., 2, 3\)"):
        hand.fingers_forward(q[:, :1], torch.tensor([0, 2]))
    with pytest.raises(ValueError, match="^fingers_forward: expected a hand's model"):
        hand.finger(0).fingers_forward(q[:, 0, :2], torch.tensor([0]))


def test_the_jacobian_passes_gradcheck_in_the_posture_and_the_parameters():
    model = _random_model(torch.tensor([-0.3, 0.0, 0.0], dtype=F64), torch.tensor([0.3, 1.5, 1.2], dtype=F64))
    q = torch.tensor([[0.1, 0.7, 0.3], [-0.2, 1.1, 0.9]], dtype=F64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda x: model(x), (q,))
    w = model.w.detach().clone().requires_grad_(True)

    def of_w(weights):
        return torch.func.functional_call(model, {"w": weights}, (q.detach(),))

    assert torch.autograd.gradcheck(of_w, (w,))


def test_a_position_model_fitted_to_the_fingertip_has_the_kinematics_jacobian():
    """Fitted by the same least-squares learner to where the fingertip is, its derivative is within a few percent
    of J, and its damped inverse within a few hundredths of the exact Jacobian's damped inverse in ‖JG − I‖."""
    finger = Finger(dtype=F64)
    gen = torch.Generator().manual_seed(0)
    q = finger.lower + torch.rand(3000, 4, generator=gen, dtype=F64) * (finger.upper - finger.lower)
    x = finger.fk(q)
    model = PositionModel(finger.lower, finger.upper, n_basis=32, dtype=F64, generator=torch.Generator().manual_seed(1))
    learner = LeastSquaresLearner(model, ridge=POSITION_RIDGE["float64"])
    for chunk in range(0, 3000, 500):
        learner.step(q[chunk:chunk + 500], x[chunk:chunk + 500], torch.ones(500, 1, dtype=F64), solve=False)
    learner.sync()
    span = finger.upper - finger.lower
    probe = finger.lower + 0.1 * span + torch.rand(200, 4, generator=gen, dtype=F64) * 0.8 * span
    with torch.no_grad():
        assert float((model.position(probe) - finger.fk(probe)).norm(dim=-1).mean()) < 2e-4  # metres
        a, j = model(probe), finger.jacobian(probe)
        assert float(((a - j).norm(dim=(-2, -1)) / j.norm(dim=(-2, -1))).mean()) < 0.03
        eye = torch.eye(3, dtype=F64)
        learned = (j @ ForwardModelController(model)(probe) - eye).norm(dim=(-2, -1)).mean()
        exact = (j @ damped_inverse(j, 2e-3) - eye).norm(dim=(-2, -1)).mean()
    assert float(learned) < float(exact) + 0.05


def _config(**kw) -> BabbleConfig:
    return BabbleConfig(urdf="robots/shadow_hand.urdf", movements=2000, eval_points=1, n_basis=8, probe_size=16, **kw)


def test_a_run_babbles_a_position_model_measures_and_checkpoints_it_and_leaves_g_alone(tmp_path):
    position = Trainer(_config(forward_model=True, forward_kind="position", forward_basis=32))
    displacement = Trainer(_config(forward_model=True, forward_basis=32, forward_kind="displacement"))
    assert isinstance(position.forward_net, PositionModel) and not isinstance(displacement.forward_net, PositionModel)
    assert position.config.forward_kind == "position" and displacement.config.forward_kind == "displacement"
    assert position.forward_learner.ridge == POSITION_RIDGE["float64"] and displacement.forward_learner.ridge == 1e-3
    position.run()
    displacement.run()
    for (name, p), p2 in zip(position.net.named_parameters(), displacement.net.parameters(), strict=True):
        assert torch.equal(p, p2), name  # G and its babbling do not depend on the forward model's kind
    final = position.summary()["fingers"]
    for tip, row in final.items():
        forward = row["final"]["forward"]
        assert forward["inverse_error"] < 0.5 * row["final"]["inverse_error"], tip
        # the loop closed on the model alone, without vision, measured against the true fingertip
        assert 0 < forward["blind_error_mm_mean"] <= forward["blind_error_mm_max"] < 5, tip
    assert "blind_error_mm_mean" not in displacement.summary()["fingers"]["rh_fftip"]["final"].get("forward", {})
    save_checkpoint(tmp_path / "c.pt", position)
    ckpt = load_checkpoint(tmp_path / "c.pt")
    hand, _, q0 = hand_and_net(ckpt)
    fnet = hand_forward_net(ckpt, hand)
    assert isinstance(fnet, PositionModel)
    with torch.no_grad():
        torch.testing.assert_close(fnet(q0[None]), position.forward_net(q0[None]), rtol=0, atol=0)
        torch.testing.assert_close(fnet.position(q0[None]), hand.fk(q0[None]), rtol=0, atol=5e-3)
    resumed = Trainer.from_checkpoint(load_checkpoint(tmp_path / "c.pt", resume_state=True))
    assert isinstance(resumed.forward_net, PositionModel) and resumed.config.forward_kind == "position"


def test_the_forward_kind_defaults_and_bad_values():
    assert BabbleConfig().resolved(1).forward_kind == "position"  # a URDF plant's default
    command = BabbleConfig(plant="user", model="examples/user_plant_finger.py").resolved(1)
    assert (command.forward_kind, command.forward_ridge) == ("displacement", command.ridge)
    assert BabbleConfig(forward_kind="position", dtype="float32").resolved(1).forward_ridge == POSITION_RIDGE["float32"]
    assert BabbleConfig(forward_kind="position", forward_ridge=1e-5).resolved(1).forward_ridge == 1e-5
    saved = {k: v for k, v in asdict(BabbleConfig()).items() if k != "forward_kind"}
    assert BabbleConfig.from_dict(saved).forward_kind == "displacement"  # saved before it existed
    with pytest.raises(ValueError, match="^forward_kind: expected one of displacement, position, got 'velocity'$"):
        BabbleConfig(forward_kind="velocity").validate()
    with pytest.raises(ValueError, match="^forward_kind: 'position' models the fingertip over the joints it commands"):
        BabbleConfig(forward_kind="position", plant="user", model="examples/user_plant_finger.py").validate()
