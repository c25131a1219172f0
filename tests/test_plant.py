"""Plants at library level (DESIGN.md, "Plants"): the output-masked DIRECT network, the torch-side :class:`Plant` on
the kinematic hand, the user plant (babbling, training, resume), bad user plant files, and reaching in a MuJoCo plant
with perturbations, from sensing alone.

Physics tests take the ``mujoco`` fixture (skipped only when mujoco is not installed); the user plant
(examples/user_plant_finger.py, pure numpy) and the kinematic plant need no mujoco.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from cortex_ik import protocol
from cortex_ik.babbling import LeastSquaresLearner, PlantBabbler
from cortex_ik.direct import DirectNet
from cortex_ik.hand import Hand
from cortex_ik.plant import KinematicPlant, Plant, make_plant
from cortex_ik.plant_reach import reach_plant, simulator_controller, urdf_controller
from cortex_ik.reach import DirectController, ReachSettings
from cortex_ik.training import BabbleConfig, Trainer

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data"
SHADOW_HAND = ROOT / "robots" / "shadow_hand.urdf"
USER_PLANT = ROOT / "examples" / "user_plant_finger.py"
TOY_FINGER = DATA / "toy_finger.xml"


@pytest.fixture(scope="module")
def mujoco():
    return pytest.importorskip("mujoco")


# ------------------------------------------------------------------------------ DirectNet with an output mask
def _masked_net(*, seed: int = 0, n_basis: int = 5, dtype=torch.float64) -> DirectNet:
    """A two-finger network, sensed joints (2, W=4) (finger 1 has 3), commands (2, U=3) (finger 1 has 2), with
    random weights on the real rows and columns only (padding stays 0, as every learner keeps it)."""
    g = torch.Generator().manual_seed(seed)
    joint_mask = torch.tensor([[True, True, True, True], [True, True, True, False]])
    output_mask = torch.tensor([[True, True, True], [True, True, False]])
    lower = torch.tensor([[-0.3, -0.2, 0.0, 0.0], [-0.4, 0.0, -0.1, 0.0]], dtype=dtype)
    upper = torch.tensor([[0.3, 1.5, 1.5, 1.5], [0.4, 1.2, 1.0, 0.0]], dtype=dtype)
    net = DirectNet(lower, upper, joint_mask=joint_mask, output_mask=output_mask, n_basis=n_basis, generator=g,
                    dtype=dtype)
    with torch.no_grad():
        real = output_mask[..., None, None] & torch.ones(1, 1, 3, n_basis, dtype=torch.bool)  # (F, U, 3, K)
        net.w.copy_(torch.randn(net.w.shape, generator=g, dtype=dtype) * real)
        net.z.copy_(torch.randn(net.z.shape, generator=g, dtype=dtype) * (real[..., None] & joint_mask[:, None, None,
                                                                                                     None, :]))
        net.mu.add_(0.05 * torch.randn(net.mu.shape, generator=g, dtype=dtype) * joint_mask[:, None, :])
    return net


def _postures(net: DirectNet, b: int, seed: int = 1) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    u = torch.rand(b, *net.lower.shape, generator=g, dtype=net.lower.dtype)
    return (net.lower + u * (net.upper - net.lower)) * net.joint_mask  # (B, F, W), padding 0


def test_output_masked_network_maps_sensed_joints_to_commands():
    net = _masked_net()
    assert net.n_joints == 4 and net.n_outputs == 3 and net.chain_shape == (2,)
    q = _postures(net, 7)
    assert net(q).shape == (7, 2, 3, 3)  # (B, F, U, 3), U = 3 commands != W = 4 sensed joints
    single = DirectNet(torch.zeros(4), torch.ones(4), output_mask=torch.ones(3, dtype=torch.bool), n_basis=4,
                       dtype=torch.float64)
    assert single.n_outputs == 3 and single(torch.full((5, 4), 0.5)).shape == (5, 3, 3)
    with pytest.raises(ValueError, match="output_mask"):
        DirectNet(torch.zeros(2, 4), torch.ones(2, 4), output_mask=torch.ones(3, 3, dtype=torch.bool))


def test_output_masked_factored_form_equals_equation_3_as_written():
    net = _masked_net()
    q = _postures(net, 9)
    with torch.no_grad():
        factored, direct = net._g_factored(q), net._g_direct(q)
    assert factored.abs().max() > 0.1  # not a trivially zero comparison
    torch.testing.assert_close(factored, direct, rtol=0, atol=1e-12)
    torch.testing.assert_close(factored[:, 1, 2], torch.zeros(9, 3, dtype=torch.float64), rtol=0, atol=0)


def test_padded_output_row_stays_zero_after_a_least_squares_step():
    net = _masked_net()
    with torch.no_grad():
        net.w.zero_()
        net.z.zero_()
    learner = LeastSquaresLearner(net)
    g = torch.Generator().manual_seed(3)
    q = _postures(net, 64, seed=4)
    dx = 0.003 * torch.randn(64, 2, 3, generator=g, dtype=torch.float64)
    du = torch.randn(64, 2, 3, generator=g, dtype=torch.float64) * net.output_mask  # the babbler pads with 0
    learner.step(q, du, dx)
    assert net.w[0].abs().max() > 0 and net.w[1, :2].abs().max() > 0  # the real rows learned
    assert net.w[1, 2].abs().max() == 0 and net.z[1, 2].abs().max() == 0  # the padded command row did not
    assert net.z[1, ..., 3].abs().max() == 0  # nor the padded sensed joint's column


def test_finger_of_an_output_masked_network_is_that_fingers_own_network():
    net = _masked_net()
    q = _postures(net, 6)
    with torch.no_grad():
        g = net(q)  # (B, F, U, 3)
        for f, (n, u) in enumerate([(4, 3), (3, 2)]):
            own = net.finger(f)
            assert own.chain_shape == () and own.n_joints == n and own.n_outputs == u
            torch.testing.assert_close(own(q[:, f, :n]), g[:, f, :u], rtol=0, atol=1e-12)


def test_gradcheck_of_an_output_masked_network_wrt_input_and_w():
    net = _masked_net(n_basis=3)
    q = _postures(net, 2, seed=5).requires_grad_(True)
    w = net.w.detach().clone().requires_grad_(True)

    def f(q_, w_):
        return torch.func.functional_call(net, {"w": w_}, (q_,))

    assert torch.autograd.gradcheck(f, (q, w))


# ---------------------------------------------------------------------------------- Plant on the URDF hand
@pytest.fixture(scope="module")
def ff_th():
    """The Shadow FF (4 joints) and TH (5 joints) as a kinematic plant: W = 5, FF padded."""
    hand = Hand(SHADOW_HAND, ["rh_fftip", "rh_thtip"], dtype=torch.float64)
    return hand, Plant(KinematicPlant(hand, 3), "urdf")


def test_kinematic_plant_layout_is_the_hands(ff_th):
    hand, plant = ff_th
    assert plant.tips == hand.tips and plant.command_names == hand.joint_names == plant.proprio_names
    torch.testing.assert_close(plant.command_mask, hand.joint_mask)
    torch.testing.assert_close(plant.proprio_mask, hand.joint_mask)
    g = torch.Generator().manual_seed(0)
    flat = torch.randn(3, len(hand.joint_names), generator=g, dtype=torch.float64)
    padded = plant.pack_commands(flat)  # (B, F, W)
    assert padded.shape == (3, 2, 5) and padded[:, 0, 4].abs().max() == 0
    torch.testing.assert_close(padded, hand.unpack(flat), rtol=0, atol=0)
    torch.testing.assert_close(plant.unpack_commands(padded), flat, rtol=0, atol=0)
    torch.testing.assert_close(plant.unpack_proprio(plant.pack_proprio(flat)), flat, rtol=0, atol=0)
    torch.testing.assert_close(plant.pack_proprio(plant.unpack_proprio(padded)), padded, rtol=0, atol=0)


def test_kinematic_plant_senses_joints_and_fk(ff_th):
    hand, plant = ff_th
    lo, hi = plant.command_lower, plant.command_upper
    u = torch.rand(3, *lo.shape, generator=torch.Generator().manual_seed(1), dtype=lo.dtype)
    c = (lo + u * (hi - lo)) * plant.command_mask
    plant.apply(c, 0.005)  # instantaneous: the joints are the commands
    theta, x = plant.sense()
    assert theta.shape == (3, 2, 5) and x.shape == (3, 2, 3)
    torch.testing.assert_close(theta, c, rtol=0, atol=1e-15)
    torch.testing.assert_close(x, hand.fk(c), rtol=0, atol=1e-15)
    plant.reset()
    torch.testing.assert_close(plant.sense()[0], plant.start.expand(3, -1, -1))


def test_pack_jacobian_keeps_each_fingers_own_columns_and_the_command_map_is_the_identity(ff_th):
    hand, plant = ff_th
    theta, _ = plant.sense()
    jac = hand.jacobian(theta)  # (B, F, 3, W)
    p = len(plant.proprio_names)
    flat = torch.randn(3, 2, 3, p, generator=torch.Generator().manual_seed(2), dtype=torch.float64)  # other
    for f in range(2):  # fingers' columns hold garbage, which pack_jacobian must drop
        own = torch.zeros(3, 3, 2, 5, dtype=torch.float64)
        own[:, :, f] = jac[:, f]
        mine = torch.as_tensor(plant.proprio_finger == f)
        flat[:, f][..., mine] = plant.unpack_proprio(own)[..., mine]
    torch.testing.assert_close(plant.pack_jacobian(flat), jac, rtol=0, atol=0)
    m = plant.command_map()  # (F, U, W)
    assert m.shape == (2, 5, 5)
    torch.testing.assert_close(m, torch.diag_embed(hand.joint_mask.double()), rtol=0, atol=0)


def test_reach_in_the_kinematic_plant_with_the_urdf_pinv_reaches_the_paper_targets():
    hand = Hand(SHADOW_HAND, ["rh_fftip"], dtype=torch.float64)
    plant = Plant(KinematicPlant(hand, 18), "urdf")
    _, x0 = plant.sense()
    torch.testing.assert_close(x0[0, 0], torch.tensor([0.033, -0.05691, 0.14335], dtype=torch.float64), rtol=0,
                               atol=1e-5)
    targets = protocol.targets(x0[0, 0])[:, None]  # (18, 1, 3)
    result = reach_plant(plant, urdf_controller(plant, SHADOW_HAND, "pinv"), targets, lead_s=0.0)
    assert result.error_mm.shape == (18, 1)
    assert float(result.error_mm.max()) < 0.01
    assert bool(result.reached.all())


def test_baselines_are_a_jacobian_inverse_mapped_onto_the_actuators(mujoco):
    """On the Shadow-named first finger of toy_two_fingers.xml (the URDF's kinematics, a J0 tendon servo on J2 + J1):
    the URDF pinv and DLS, and MuJoCo's own site Jacobian, are M·J⁺ and M·Jᵀ(JJᵀ + λ²I)⁻¹ with M the transmission."""
    from cortex_ik.controllers import DLS_DAMPING_M
    from cortex_ik.mujoco_plant import MujocoPlant

    plant = Plant(MujocoPlant(DATA / "toy_two_fingers.xml", 3, tips=["rh_fftip"], base="palm"), "mujoco")
    assert plant.command_names == ["rh_A_FFJ4", "rh_A_FFJ3", "rh_A_FFJ0"]
    lo, hi = plant.command_lower, plant.command_upper
    u = torch.rand(3, *lo.shape, generator=torch.Generator().manual_seed(4), dtype=lo.dtype)
    plant.apply(lo + (0.2 + 0.6 * u) * (hi - lo), 0.2)
    theta, _ = plant.sense()  # (B, 1, 4), mid-movement
    jac = Hand(ROOT / "robots" / "shadow_ff.urdf", dtype=torch.float64).jacobian(theta)  # (B, 1, 3, 4)
    m = torch.tensor([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 1]], dtype=torch.float64)
    torch.testing.assert_close(plant.command_map()[0], m, rtol=0, atol=0)
    pinv = m @ torch.linalg.pinv(jac)
    dls = m @ jac.mT @ torch.linalg.inv(jac @ jac.mT + DLS_DAMPING_M**2 * torch.eye(3, dtype=torch.float64))
    torch.testing.assert_close(urdf_controller(plant, ROOT / "robots" / "shadow_ff.urdf", "pinv")(theta), pinv)
    torch.testing.assert_close(urdf_controller(plant, ROOT / "robots" / "shadow_ff.urdf", "dls")(theta), dls)
    torch.testing.assert_close(simulator_controller(plant)(theta), pinv, rtol=1e-9, atol=1e-9)  # measured 1e-13


# ------------------------------------------------------------------------------------------- the user plant
def test_plant_babbler_on_the_user_plant_gives_consistent_shapes():
    plant = make_plant("user", USER_PLANT, 8)
    assert plant.kind == "user" and plant.batch == 8
    assert plant.command_mask.shape == (1, 3) and plant.proprio_mask.shape == (1, 4)
    babbler = PlantBabbler(plant, step=0.1, hold_s=0.05, generator=torch.Generator().manual_seed(0))
    before_c, before_x = babbler.c.clone(), babbler.x.clone()
    theta, du, dx = babbler.cycle()
    assert theta.shape == (8, 1, 4) and du.shape == (8, 1, 3) and dx.shape == (8, 1, 3)
    assert babbler.movements == 8 and float(du.abs().max()) <= 0.1 + 1e-12 and float(du.abs().max()) > 0
    torch.testing.assert_close(babbler.c, before_c + du, rtol=0, atol=1e-15)
    assert bool(((babbler.c >= plant.command_lower) & (babbler.c <= plant.command_upper)).all())
    _, x_now = plant.sense()
    torch.testing.assert_close(dx, x_now - before_x, rtol=0, atol=0)
    assert float(dx.norm(dim=-1).min()) > 0  # every instance moved


def test_a_short_user_plant_run_reaches_its_targets_closed_loop():
    trainer = Trainer(BabbleConfig(plant="user", model=str(USER_PLANT), movements=1000, eval_points=1))
    summary = trainer.run()
    untrained, trained = trainer.history[0], trainer.history[-1]
    assert trained["movements"] == 1000 and summary["plant"] == "user"
    assert float(untrained["reach_error_mm"].mean()) > 5.0  # G = 0 does not move: the targets' distance
    assert float(trained["reach_error_mm"].mean()) < 0.1  # measured 0.017 mm
    assert summary["fingers"]["tip"]["joints"] == ["abduction", "mcp", "pip"]


def _snapshot_resume(cfg: BabbleConfig) -> None:
    """An uninterrupted run and a run resumed from its Trainer.state_dict() at an evaluation: the same history."""
    snapshots = []

    def keep(trainer):
        snapshots.append(copy.deepcopy(trainer.state_dict()))

    full = Trainer(cfg)
    full.run(on_checkpoint=keep)
    assert [s["movements"] for s in snapshots] == [0, cfg.movements // 2, cfg.movements]
    resumed = Trainer.from_checkpoint(snapshots[1])
    assert resumed.movements == cfg.movements // 2
    resumed.run()
    assert len(resumed.history) == len(full.history) == 3
    for a, b in zip(full.history, resumed.history, strict=True):
        assert a.keys() == b.keys()
        for key in a:
            if isinstance(a[key], torch.Tensor):
                torch.testing.assert_close(a[key], b[key], rtol=0, atol=0, equal_nan=True, msg=key)
            elif isinstance(a[key], float) and math.isnan(a[key]):
                assert math.isnan(b[key]), key
            else:
                assert a[key] == b[key], key
    assert torch.equal(full.net.w, resumed.net.w) and torch.equal(full.babbler.c, resumed.babbler.c)
    assert torch.equal(full.response_learner.solve(), resumed.response_learner.solve())  # the babbled S too
    for a, b in zip(full.posture_memory.memory(), resumed.posture_memory.memory(), strict=True):  # and its memory
        assert torch.equal(a, b)
    assert "position_reach_error_mm" in full.history[-1]  # measured at the end, resumed or not (compared above)


def test_resuming_a_user_plant_run_repeats_it_bit_for_bit():
    _snapshot_resume(BabbleConfig(plant="user", model=str(USER_PLANT), movements=400, batch=50, eval_points=2))


def test_a_run_saved_before_the_joint_response_resumes_and_fits_it_from_then_on():
    """A command-plant checkpoint without ``joint_response`` and ``posture_memory`` (saved before 2026-12-24) still
    resumes: S is fitted and the memory sampled from the movements after the resumption, and the end of the run
    measures the position controller with that S."""
    cfg = BabbleConfig(plant="user", model=str(USER_PLANT), movements=400, batch=50, eval_points=2)
    snapshots = []
    Trainer(cfg).run(on_checkpoint=lambda t: snapshots.append(copy.deepcopy(t.state_dict())))
    old = {k: v for k, v in snapshots[1].items() if k not in ("joint_response", "posture_memory")}
    resumed = Trainer.from_checkpoint(old)
    assert resumed.response_learner.count == 0 and resumed.posture_memory.seen == 0
    resumed.run()
    assert resumed.response_learner.count == resumed.posture_memory.seen == cfg.movements // 2
    assert "position_reach_error_mm" in resumed.history[-1]


def test_resuming_a_mujoco_run_repeats_it_bit_for_bit(mujoco):
    _snapshot_resume(BabbleConfig(plant="mujoco", model=str(TOY_FINGER), movements=200, batch=50, eval_points=2,
                                  after_s=0.0))


# ------------------------------------------------------------------------------------------ bad user plants
_GOOD_PLANT = '''
import numpy as np


class P:
    command_names = ["a"]
    command_lower = [-1.0]
    command_upper = [1.0]
    start = [0.0]
    tips = ["tip"]

    def __init__(self, batch):
        self.batch = batch
        self.u = np.zeros((batch, 1))

    def reset(self, commands):
        self.u = np.array(commands, dtype=float)

    def apply(self, commands, seconds):
        self.u = np.array(commands, dtype=float)

    def sense(self):
        return {sense}


def make_plant(batch):
    return P(batch)
'''
_GOOD_SENSE = "self.u.copy(), np.stack([self.u, self.u, self.u], axis=-1)"


def _user_plant(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / f"{name}.py"
    path.write_text(text)
    return path


def test_the_bad_plant_template_itself_loads(tmp_path):
    plant = make_plant("user", _user_plant(tmp_path, "good", _GOOD_PLANT.format(sense=_GOOD_SENSE)), 2)
    assert plant.sense()[1].shape == (2, 1, 3)


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        ("no_make", "import numpy as np\n\nBATCH = 2\n", r"defines no make_plant\(batch\) function"),
        ("bad_shape", _GOOD_PLANT.format(sense="self.u.copy(), np.zeros((self.batch, 2, 3))"),
         r"sense\(\) must return shapes \(2, P\) and \(2, 1, 3\), got \(2, 1\) and \(2, 2, 3\)"),
        ("nan", _GOOD_PLANT.format(sense="self.u + np.nan, np.zeros((self.batch, 1, 3))"),
         r"sense\(\) returned NaN or inf"),
        ("raises", "raise RuntimeError('the robot is not connected')\n",
         r"failed to import \(RuntimeError: the robot is not connected\)"),
    ],
    ids=["no-make_plant", "wrong-shapes", "nan", "import-error"],
)
def test_bad_user_plant_files_are_one_line_value_errors(tmp_path, name, text, message):
    path = _user_plant(tmp_path, name, text)
    with pytest.raises(ValueError, match=message) as info:
        make_plant("user", path, 2)
    assert "\n" not in str(info.value)


# ------------------------------------------------------------------------------------ physics: the toy finger
@pytest.fixture(scope="module")
def toy_trainer(mujoco) -> Trainer:
    """The toy MuJoCo finger learned from 300 babbling movements."""
    trainer = Trainer(BabbleConfig(plant="mujoco", model=str(TOY_FINGER), movements=300, eval_points=1))
    trainer.run()
    assert float(trainer.history[-1]["reach_error_mm"].mean()) < 0.01
    return trainer


SHORT = ReachSettings(max_duration=0.6)


def _toy_reach(trainer: Trainer, perturbations=(), batch: int = 2, settings=SHORT):
    plant = trainer.plant.with_batch(batch)
    plant.reset()
    state = plant.get_state()
    _, x0 = plant.sense()
    target = x0 + torch.tensor([0.0, 0.005, 0.002], dtype=x0.dtype)  # (B, 1, 3)
    result = reach_plant(plant, DirectController(trainer.net), target, settings=settings, start_state=state,
                         perturbations=perturbations)
    return plant, result, x0


def test_an_unperturbed_short_reach_gets_close(toy_trainer):
    _, result, x0 = _toy_reach(toy_trainer)
    assert float(result.error_mm.max()) < 0.5  # from 5.4 mm, in 0.6 s
    assert result.commands.shape[0] == result.t.shape[0] == result.x.shape[0]


def test_a_clamp_on_an_actuator_keeps_its_command_fixed(toy_trainer):
    from cortex_ik.perturb import Clamp

    plant, result, _ = _toy_reach(toy_trainer, [Clamp("A_J3"), Clamp("A_J4", 5.0)])
    i3, i4 = plant.command_names.index("A_J3"), plant.command_names.index("A_J4")
    flat = plant.unpack_commands(result.commands)  # (T, B, n)
    torch.testing.assert_close(flat[..., i3], plant.unpack_commands(plant.start)[i3].expand_as(flat[..., i3]),
                               rtol=0, atol=0)
    torch.testing.assert_close(flat[..., i4], torch.full_like(flat[..., i4], math.radians(5.0)), rtol=0, atol=0)
    i0 = plant.command_names.index("A_J0")
    assert float((flat[..., i0] - flat[0, :, i0]).abs().max()) > 1e-3  # the free command moved
    with pytest.raises(ValueError, match=r"clamp: A_J3 = 100° is outside its command range"):
        _toy_reach(toy_trainer, [Clamp("A_J3", 100.0)])
    with pytest.raises(ValueError, match=r"clamp: 'J9' is not a command of this plant"):
        _toy_reach(toy_trainer, [Clamp("J9")])


@pytest.mark.parametrize("kind", ["delay", "noise", "rotate", "jump"])
def test_sensing_and_target_perturbations_run_and_finish_finite(toy_trainer, kind):
    from cortex_ik.perturb import Delay, Noise, Rotate, TargetJump

    plant = toy_trainer.plant
    jump_to = (plant.sense()[1][0, 0] + torch.tensor([0.0, -0.004, 0.0], dtype=torch.float64)).tolist()
    perturbation = {"delay": Delay(30.0), "noise": Noise(0.05, seed=1), "rotate": Rotate(20.0),
                    "jump": TargetJump(jump_to, at_s=0.2)}[kind]
    _, result, _ = _toy_reach(toy_trainer, [perturbation])
    for name in ("theta", "x", "commands", "error_mm", "peak_speed"):
        assert bool(torch.isfinite(getattr(result, name)).all()), name
    if kind == "jump":
        torch.testing.assert_close(result.target[0, 0], torch.tensor(jump_to, dtype=torch.float64))


def test_a_tool_has_no_meaning_on_a_plant_and_is_refused(toy_trainer):
    from cortex_ik.perturb import Tool

    with pytest.raises(ValueError, match=r"has no meaning on a mujoco plant"):
        _toy_reach(toy_trainer, [Tool([0.0, 0.0, 0.01])])


def test_a_new_plant_perturbation_is_just_a_class(toy_trainer):
    """The plant loop asks perturbations through hooks: one that says ``on_plant`` and answers ``command_bounds`` or
    ``feedforward`` acts without the loop knowing its class; one that does not say ``on_plant`` is refused."""
    from cortex_ik.perturb import Perturbation

    class HoldAll(Perturbation):  # every command locked where it starts, by the hook alone
        on_plant = True

        def command_bounds(self, plant, commands, lower, upper):
            lower.copy_(commands)
            upper.copy_(commands)

    class Drift(Perturbation):  # a spatial velocity fed forward, by the hook alone
        on_plant = True

        def feedforward(self, state):
            return torch.full_like(state.x, 0.01)

    plant, held, x0 = _toy_reach(toy_trainer, [HoldAll()])
    start = plant.start.expand_as(held.commands[0])
    torch.testing.assert_close(held.commands, start.expand_as(held.commands), rtol=0, atol=0)
    _, plain, _ = _toy_reach(toy_trainer)
    _, fed, _ = _toy_reach(toy_trainer, [Drift()])
    assert not torch.equal(fed.commands, plain.commands)
    assert float((fed.x[-1] - x0).sum()) > float((plain.x[-1] - x0).sum())  # pushed along +x, +y, +z meanwhile
    with pytest.raises(ValueError, match=r"perturbation: nothere has no meaning on a mujoco plant"):
        _toy_reach(toy_trainer, [type("NotHere", (Perturbation,), {})()])


def test_learned_evaluation_never_asks_mujoco_for_its_jacobian(toy_trainer, monkeypatch):
    from cortex_ik.mujoco_plant import MujocoPlant

    def forbidden(self):
        raise AssertionError("site_jacobian called by the learned controller's evaluation")

    monkeypatch.setattr(MujocoPlant, "site_jacobian", forbidden)
    evaluator = toy_trainer.evaluator
    rec = evaluator(toy_trainer.net)
    assert bool(torch.isfinite(rec["reach_error_mm"]).all()) and float(rec["reach_error_mm"].mean()) < 0.01
    with pytest.raises(AssertionError, match="site_jacobian called"):  # the guard is live: the ideal asks
        evaluator(toy_trainer.net, controller=simulator_controller(evaluator.plant))


def test_reach_plant_refuses_targets_of_the_wrong_shape():
    hand = Hand(SHADOW_HAND, ["rh_fftip"], dtype=torch.float64)
    plant = Plant(KinematicPlant(hand, 2), "urdf")
    with pytest.raises(ValueError, match=r"target: expected shape \(2, 1, 3\), got \(2, 2, 3\)"):
        reach_plant(plant, urdf_controller(plant, SHADOW_HAND), np.zeros((2, 2, 3)))


def test_the_servo_lag_measured_from_sensing_is_the_user_plants_time_constant():
    from cortex_ik.plant_reach import measure_lag

    plant = make_plant("user", USER_PLANT, 2)
    lag = measure_lag(plant)  # a first-order servo of τ = 40 ms behind a rate limit
    assert lag.shape == (1,) and 0.025 <= float(lag[0]) <= 0.07


def test_a_lag_aware_efference_copy_reaches_under_delayed_vision():
    from cortex_ik import perturb as P
    from cortex_ik.plant_reach import measure_lag

    trainer = Trainer(BabbleConfig(plant="user", model=str(USER_PLANT), movements=1500, eval_points=1))
    trainer.run()
    ev = trainer.evaluator
    ctrl = DirectController(trainer.net, forward_net=trainer.forward_net)
    lag = measure_lag(ev.plant)
    errors = {}
    for name, lag_s in (("plain", None), ("lag-aware", lag)):
        r = reach_plant(ev.plant, ctrl, ev.targets, start_state=ev.start_state, perturbations=[P.Delay(60)],
                        lag_s=lag_s)
        assert bool(torch.isfinite(r.error_mm).all())
        errors[name] = float(r.error_mm.median())
    assert errors["lag-aware"] < 0.1  # mm
    assert errors["lag-aware"] <= errors["plain"] * 1.05
