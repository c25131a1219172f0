"""The Fourier position model: P(θ) over products of (1, cos hθ, sin hθ). Its Jacobian is its derivative, babbling
learns a revolute chain's fingertip exactly over the whole joint box (where the Gaussian model's error grows towards
the limits), and a run babbles, measures, stacks, checkpoints and resumes it."""

from __future__ import annotations

from dataclasses import asdict

import pytest
import torch

from cortex_ik.babbling import LeastSquaresLearner
from cortex_ik.checkpoint import hand_and_net, hand_forward_net, load_checkpoint, save_checkpoint
from cortex_ik.direct import FourierPositionModel, PositionModel, stack_networks
from cortex_ik.hand import Hand
from cortex_ik.kinematics import Finger
from cortex_ik.reach import reach
from cortex_ik.training import POSITION_RIDGE, BabbleConfig, Trainer

F64 = torch.float64


def _random(lower, upper, mask=None, order=1) -> FourierPositionModel:
    model = FourierPositionModel(lower, upper, joint_mask=mask, order=order, dtype=F64)
    with torch.no_grad():
        model.w.copy_(torch.randn(model.w.shape, generator=torch.Generator().manual_seed(2), dtype=F64)
                      * model.feature_mask()[..., None, :])
    return model


def test_the_jacobian_is_the_derivative_of_the_position_for_a_finger_and_a_padded_hand():
    finger = _random(torch.tensor([-0.3, 0.0, 0.0, 0.0], dtype=F64), torch.tensor([0.3, 1.5, 1.5, 1.5], dtype=F64),
                     order=2)
    assert finger.n_features == 5 ** 4
    q = torch.rand(5, 4, dtype=F64, generator=torch.Generator().manual_seed(3)) * 1.2
    jac = torch.autograd.functional.jacobian(lambda x: finger.position(x).sum(0), q)  # (3, 5, 4)
    torch.testing.assert_close(finger(q), jac.permute(1, 0, 2), rtol=0, atol=1e-10)
    assert finger(q).shape == (5, 3, 4) and finger.position(q).shape == (5, 3)

    lower = torch.tensor([[-0.3, 0.0, 0.0], [-1.0, 0.0, 0.0]], dtype=F64)
    upper = torch.tensor([[0.3, 1.5, 0.0], [1.0, 1.0, 2.0]], dtype=F64)
    mask = torch.tensor([[True, True, False], [True, True, True]])
    hand = _random(lower, upper, mask)
    assert hand.feature_mask().sum(-1).tolist() == [9, 27]  # 3^2 real features for two joints, 3^3 for three
    qh = lower + torch.rand(4, 2, 3, dtype=F64, generator=torch.Generator().manual_seed(4)) * (upper - lower)
    jac = torch.autograd.functional.jacobian(lambda x: hand.position(x).sum(0), qh)  # (F, 3, B, F, W)
    ref = torch.stack([jac[f, :, :, f, :] for f in range(2)], 1).permute(2, 1, 0, 3)  # (B, F, 3, W)
    torch.testing.assert_close(hand(qh), ref, rtol=0, atol=1e-12)
    assert bool((hand(qh)[:, 0, :, 2] == 0).all())  # a padded joint moves no fingertip
    for picked in ([1], [1, 0]):
        fingers = torch.tensor(picked)
        torch.testing.assert_close(hand.fingers_forward(qh[:, fingers], fingers), hand(qh)[:, fingers],
                                   rtol=0, atol=1e-15)
    own = hand.finger(0)  # its real joints only, the same map
    assert isinstance(own, FourierPositionModel) and own.n_joints == 2 and own.n_features == 9
    torch.testing.assert_close(own(qh[:, 0, :2]), hand(qh)[:, 0, :, :2], rtol=0, atol=1e-12)
    torch.testing.assert_close(own.position(qh[:, 0, :2]), hand.position(qh)[:, 0], rtol=0, atol=1e-12)
    both = stack_networks([hand, own_hand := _random(lower, upper, mask, order=1)])
    torch.testing.assert_close(both(torch.cat([qh, qh], 1)), torch.cat([hand(qh), own_hand(qh)], 1), rtol=0, atol=0)


def test_the_jacobian_passes_gradcheck_in_the_posture_and_the_weights():
    model = _random(torch.tensor([-0.3, 0.0, 0.0], dtype=F64), torch.tensor([0.3, 1.5, 1.2], dtype=F64), order=2)
    q = torch.tensor([[0.1, 0.7, 0.3], [-0.2, 1.1, 0.9]], dtype=F64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda x: model(x), (q,))
    assert torch.autograd.gradcheck(lambda x: model.position(x), (q,))
    w = model.w.detach().clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda weights: torch.func.functional_call(model, {"w": weights}, (q.detach(),)),
                                    (w,))


def test_babbling_learns_a_revolute_chain_exactly_where_the_gaussian_model_cannot_reach():
    """Fitted by the same learner to the Shadow finger's fingertip, the Fourier model is within a micrometre over
    the whole joint box, postures on the limits included; the Gaussian model of about as many features is a hundred
    times further off, most of all at the limits."""
    finger = Finger(dtype=F64)
    gen = torch.Generator().manual_seed(0)
    span = finger.upper - finger.lower
    q = finger.lower + torch.rand(4000, 4, generator=gen, dtype=F64) * span
    x = finger.fk(q)
    fourier = FourierPositionModel(finger.lower, finger.upper, dtype=F64)
    gaussian = PositionModel(finger.lower, finger.upper, n_basis=16, dtype=F64,
                             generator=torch.Generator().manual_seed(1))  # 16·5 = 80 features against 81
    for model in (fourier, gaussian):
        learner = LeastSquaresLearner(model, ridge=POSITION_RIDGE["float64"])
        for chunk in range(0, 4000, 500):
            learner.step(q[chunk:chunk + 500], x[chunk:chunk + 500], torch.ones(500, 1, dtype=F64), solve=False)
        learner.sync()
    corners = finger.lower + torch.randint(0, 2, (200, 4), generator=gen).to(F64) * span  # every joint on a limit
    inside = finger.lower + torch.rand(200, 4, generator=gen, dtype=F64) * span
    with torch.no_grad():
        for probe in (inside, corners):
            err = (fourier.position(probe) - finger.fk(probe)).norm(dim=-1)
            assert float(err.max()) < 1e-6  # metres
            gauss = (gaussian.position(probe) - finger.fk(probe)).norm(dim=-1)
            assert float(gauss.mean()) > 100 * float(err.mean())
        torch.testing.assert_close(fourier(corners), finger.jacobian(corners), rtol=0, atol=1e-5)


def _config(**kw) -> BabbleConfig:
    return BabbleConfig(urdf="robots/shadow_hand.urdf", movements=2000, eval_points=1, n_basis=8, probe_size=16, **kw)


def test_a_run_babbles_it_measures_it_and_checkpoints_it_without_touching_g(tmp_path):
    fourier = Trainer(_config(position_basis="fourier"))
    gaussian = Trainer(_config(position_basis="gaussian"))
    assert isinstance(fourier.forward_net, FourierPositionModel) and isinstance(gaussian.forward_net, PositionModel)
    assert fourier.forward_net.n_features == 3 ** 5  # the widest finger's five joints
    fourier.run()
    gaussian.run()
    for (name, p), p2 in zip(fourier.net.named_parameters(), gaussian.net.parameters(), strict=True):
        assert torch.equal(p, p2), name  # G and its babbling do not depend on the position model's basis
    rows, gauss_rows = fourier.summary()["fingers"], gaussian.summary()["fingers"]
    for tip, row in rows.items():
        forward, gauss = row["final"]["forward"], gauss_rows[tip]["final"]["forward"]
        # without vision the loop closed on P ends where P is right, whatever babbling covered: 2,000 movements
        assert forward["blind_error_mm_max"] < 0.01 < gauss["blind_error_mm_max"], tip
        assert forward["reach_error_mm_max"] < 0.01, tip
    save_checkpoint(tmp_path / "c.pt", fourier)
    ckpt = load_checkpoint(tmp_path / "c.pt")
    hand, _, q0 = hand_and_net(ckpt)
    fnet = hand_forward_net(ckpt, hand)
    assert isinstance(fnet, FourierPositionModel) and "mu" not in ckpt["forward_net"]
    with torch.no_grad():
        torch.testing.assert_close(fnet(q0[None]), fourier.forward_net(q0[None]), rtol=0, atol=0)
        torch.testing.assert_close(fnet.position(q0[None]), hand.fk(q0[None]), rtol=0, atol=1e-6)  # a micrometre
        blind = reach(hand, lambda q: torch.linalg.pinv(hand.jacobian(q)), hand.fk(q0[None]) + 0.004, q0[None],
                      internal_model=fnet)
    assert float(blind.error_mm.max()) < 0.01
    resumed = Trainer.from_checkpoint(load_checkpoint(tmp_path / "c.pt", resume_state=True))
    assert isinstance(resumed.forward_net, FourierPositionModel)
    torch.testing.assert_close(resumed.forward_net.w, fourier.forward_net.w, rtol=0, atol=0)


def test_a_command_plants_position_model_can_be_fourier_too():
    trainer = Trainer(BabbleConfig(plant="user", model="examples/user_plant_finger.py", movements=200, eval_points=1,
                                   n_basis=8, probe_size=16, position_basis="fourier", after_s=0.1))
    assert isinstance(trainer.position_net, FourierPositionModel)
    assert trainer.position_net.n_joints == trainer.plant.proprio_mask.shape[-1]


def test_bad_values_are_one_line_errors():
    with pytest.raises(ValueError, match="^position_basis: expected one of gaussian, fourier, got 'cubic'$"):
        BabbleConfig(position_basis="cubic").validate()
    with pytest.raises(ValueError, match="^fourier_order: "):
        BabbleConfig(position_basis="fourier", fourier_order=0).validate()
    with pytest.raises(ValueError, match="^position_basis: 'fourier' is the basis of a position model, and this run"):
        BabbleConfig(position_basis="fourier", forward_kind="displacement").validate()
    with pytest.raises(ValueError, match=r"^order: 4 gives \(2·4 \+ 1\)\^6 = 531441 features per finger"):
        FourierPositionModel(torch.zeros(6), torch.ones(6), order=4)
    with pytest.raises(ValueError, match="^adapt_lr: a FourierPositionModel has no centres or widths to adapt"):
        LeastSquaresLearner(FourierPositionModel(torch.zeros(2), torch.ones(2)), adapt_lr=0.1)
    saved = {k: v for k, v in asdict(BabbleConfig()).items() if k not in ("position_basis", "fourier_order")}
    assert BabbleConfig.from_dict(saved).position_basis == "gaussian"  # saved before it existed
    hand = Hand("robots/shadow_hand.urdf", dtype=F64)
    model = FourierPositionModel(hand.lower, hand.upper, joint_mask=hand.joint_mask, dtype=F64)
    with pytest.raises(ValueError, match=r"^q: expected shape \(\.\.\., 5, 5\)"):
        model(torch.zeros(3, 5))


def test_the_default_basis_is_fourier_on_a_revolute_hand_and_gaussian_where_it_cannot_be_exact():
    assert BabbleConfig().resolved(5).position_basis == "fourier"
    assert BabbleConfig().resolved(5, mimic=True).position_basis == "gaussian"  # a mimic needs higher harmonics
    assert BabbleConfig(forward_basis=32).resolved(5).position_basis == "gaussian"  # K Gaussian units asked for
    assert BabbleConfig(forward_kind="displacement").resolved(5).position_basis == "gaussian"
    command = BabbleConfig(plant="user", model="examples/user_plant_finger.py").resolved(1)
    assert command.position_basis == "gaussian"  # a user's plant: its sensed joints may be anything
    with pytest.raises(ValueError, match="^forward_basis: the Fourier position model has no Gaussian units"):
        BabbleConfig(position_basis="fourier", forward_basis=32).validate()
    inspire = Trainer(BabbleConfig(urdf="robots/makers/inspire_right.urdf", tips=("thumb_tip", "index_tip"),
                                   movements=200, eval_points=1, probe_size=16, n_basis=8))
    assert isinstance(inspire.forward_net, PositionModel) and inspire.config.position_basis == "gaussian"


def test_a_mujoco_plant_of_hinges_babbles_a_fourier_position_model_and_a_users_plant_a_gaussian_one():
    assert BabbleConfig(plant="mujoco", model="robots/shadow_hand.xml").resolved(1, revolute=True).position_basis \
        == "fourier"
    assert BabbleConfig(plant="mujoco", model="robots/shadow_hand.xml").resolved(1).position_basis == "gaussian"
    pytest.importorskip("mujoco")
    trainer = Trainer(BabbleConfig(plant="mujoco", model="robots/shadow_hand.xml", movements=200, eval_points=1,
                                   batch=10, n_basis=8, probe_size=16))
    assert trainer.plant.proprio_revolute and trainer.config.position_basis == "fourier"
    assert isinstance(trainer.position_net, FourierPositionModel)
    user = Trainer(BabbleConfig(plant="user", model="examples/user_plant_finger.py", movements=200, eval_points=1,
                                batch=10, n_basis=8, probe_size=16))
    assert not user.plant.proprio_revolute and isinstance(user.position_net, PositionModel)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_the_model_on_cuda_is_the_model_on_the_cpu():
    hand = Hand("robots/shadow_hand.urdf", dtype=F64)
    cpu = _random(hand.lower, hand.upper, hand.joint_mask)
    gpu = FourierPositionModel(hand.lower, hand.upper, joint_mask=hand.joint_mask, dtype=F64, device="cuda")
    gpu.load_state_dict(cpu.state_dict())
    q = hand.lower + torch.rand(7, *hand.lower.shape, dtype=F64) * (hand.upper - hand.lower)
    torch.testing.assert_close(gpu(q.cuda()).cpu(), cpu(q), rtol=0, atol=1e-12)
    torch.testing.assert_close(gpu.position(q.cuda()).cpu(), cpu.position(q), rtol=0, atol=1e-12)
