"""Hands: one URDF parse, several tips, base link, mimic joints, stacked kinematics against independent computations."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from conftest import DATA
from cortex_ik.direct import DirectNet
from cortex_ik.hand import SHADOW_HAND_URDF, SHADOW_TIPS, Hand
from cortex_ik.kinematics import DEFAULT_URDF, Finger, RobotModel

TOY = DATA / "toy_hand.urdf"


# ---------------------------------------------------------------------------------------------- an independent FK
def _rpy(r, p, y):
    """URDF fixed-axis roll-pitch-yaw, R = Rz(y) Ry(p) Rx(r)."""
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _axis_angle(axis, angle):
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def chain_tip(chain, angles):
    """Tip of a chain given as [(xyz, rpy, axis or None)], fixed joints with axis None; angles for the movable ones."""
    rot, pos, it = np.eye(3), np.zeros(3), iter(angles)
    for xyz, rpy, axis in chain:
        pos = pos + rot @ np.asarray(xyz, dtype=float)
        rot = rot @ _rpy(*rpy)
        if axis is not None:
            rot = rot @ _axis_angle(axis, next(it))
    return pos


# The published numbers (Shadow's sr_description, 2022; DESIGN.md for FF), written out independently of the URDF file.
Z3 = (0.0, 0.0, 0.0)
SHADOW_CHAINS = {
    "rh_fftip": [((0.033, 0, 0.095), Z3, (0, -1, 0)), (Z3, Z3, (1, 0, 0)), ((0, 0, 0.045), Z3, (1, 0, 0)),
                 ((0, 0, 0.025), Z3, (1, 0, 0)), ((0, 0, 0.026), Z3, None)],
    "rh_mftip": [((0.011, 0, 0.099), Z3, (0, -1, 0)), (Z3, Z3, (1, 0, 0)), ((0, 0, 0.045), Z3, (1, 0, 0)),
                 ((0, 0, 0.025), Z3, (1, 0, 0)), ((0, 0, 0.026), Z3, None)],
    "rh_rftip": [((-0.011, 0, 0.095), Z3, (0, 1, 0)), (Z3, Z3, (1, 0, 0)), ((0, 0, 0.045), Z3, (1, 0, 0)),
                 ((0, 0, 0.025), Z3, (1, 0, 0)), ((0, 0, 0.026), Z3, None)],
    "rh_lftip": [((-0.033, 0, 0.02071), Z3, (0.573576436, 0, 0.819152044)), ((0, 0, 0.06579), Z3, (0, 1, 0)),
                 (Z3, Z3, (1, 0, 0)), ((0, 0, 0.045), Z3, (1, 0, 0)), ((0, 0, 0.025), Z3, (1, 0, 0)),
                 ((0, 0, 0.026), Z3, None)],
    "rh_thtip": [((0.034, -0.00858, 0.029), (0, math.pi / 4, 0), (0, 0, -1)), (Z3, Z3, (1, 0, 0)),
                 ((0, 0, 0.038), Z3, (1, 0, 0)), (Z3, Z3, (0, -1, 0)), ((0, 0, 0.032), (0, 0, -math.pi / 2), (1, 0, 0)),
                 ((0, 0, 0.0275), Z3, None)],
}


def toy_tip(tip: str, q: np.ndarray) -> np.ndarray:
    """The toy hand's fingertips written out from its file's numbers, mimic applied by hand (a3 = 0.8 a2 + 0.05)."""
    if tip == "a_tip":
        a1, a2 = q
        chain = [((0.02, 0, 0.08), (0, 0, 0.2), None), ((0, 0, 0.005), Z3, (0, -1, 0)), ((0, 0, 0.04), Z3, (1, 0, 0)),
                 ((0, 0, 0.03), Z3, (1, 0, 0)), ((0, 0, 0.02), Z3, None)]
        return chain_tip(chain, [a1, a2, 0.8 * a2 + 0.05])
    chain = [((-0.03, -0.01, 0.03), (0.3, -0.5, 0.7), None), (Z3, Z3, (0.2, 0.3, 0.9)), ((0, 0, 0.035), Z3, (1, 0, 0)),
             ((0, 0.005, 0.03), (0.1, 0, 0), (1, 0, 0)), ((0, 0, 0.022), Z3, None)]
    return chain_tip(chain, list(q))


def random_hand_q(hand: Hand, n: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    u = torch.rand(n, hand.n_fingers, hand.width, generator=g, dtype=hand.lower.dtype)
    return hand.lower + u * (hand.upper - hand.lower)


@pytest.fixture(scope="module")
def toy() -> Hand:
    return Hand(TOY, ["a_tip", "b_tip"], dtype=torch.float64)


@pytest.fixture(scope="module")
def shadow() -> Hand:
    return Hand(dtype=torch.float64)


# ------------------------------------------------------------------------------------------------------ structure
def test_toy_hand_base_joints_mimic_and_narrowed_range(toy):
    assert toy.base == "palm"  # the deepest common ancestor of the tips
    assert toy.joint_names == ["a1", "a2", "0", "1", "2"]  # a3 follows a2; the sensor branch is on no path
    assert toy.finger_joint_names == [["a1", "a2"], ["0", "1", "2"]]
    assert toy.fingers[0].path_joint_names == ["a1", "a2", "a3"]
    # a3 = 0.8 a2 + 0.05 must stay in [0, 1.0]: a2 ∈ [-0.0625, 1.1875] ∩ [0, 1.5]
    torch.testing.assert_close(toy.fingers[0].upper, torch.tensor([0.4, 1.1875], dtype=torch.float64))
    assert toy.width == 3 and toy.joint_mask.tolist() == [[True, True, False], [True, True, True]]
    assert float(toy.lower[0, 2]) == float(toy.upper[0, 2]) == 0.0  # the padding slot is held at 0


def test_shadow_hand_structure(shadow):
    assert shadow.tips == list(SHADOW_TIPS) and shadow.base == "rh_palm"
    assert [len(j) for j in shadow.finger_joint_names] == [4, 4, 4, 5, 5]
    assert shadow.finger_joint_names[3][0] == "rh_LFJ5" and shadow.finger_joint_names[4] == [
        "rh_THJ5", "rh_THJ4", "rh_THJ3", "rh_THJ2", "rh_THJ1"]


def test_shadow_hand_ff_chain_is_shadow_ff_urdf(shadow):
    ff, ref = shadow.fingers[0], Finger(DEFAULT_URDF, dtype=torch.float64)
    assert ff.joint_names == ref.joint_names
    torch.testing.assert_close(ff.lower, ref.lower, rtol=0, atol=0)
    torch.testing.assert_close(ff.upper, ref.upper, rtol=0, atol=0)
    g = torch.Generator().manual_seed(1)
    q = ref.lower + torch.rand(2000, 4, generator=g, dtype=torch.float64) * (ref.upper - ref.lower)
    torch.testing.assert_close(ff.fk(q), ref.fk(q), rtol=0, atol=1e-15)
    torch.testing.assert_close(ff.jacobian(q), ref.jacobian(q), rtol=0, atol=1e-15)


@pytest.mark.parametrize("tip", SHADOW_TIPS)
def test_every_shadow_fingertip_matches_the_published_kinematics(shadow, tip):
    f = shadow.tips.index(tip)
    q = random_hand_q(shadow, 50, seed=f)
    x = shadow.fk(q)[:, f]
    n = shadow.fingers[f].n_joints
    expected = np.stack([chain_tip(SHADOW_CHAINS[tip], row[:n]) for row in q[:, f].numpy()])
    np.testing.assert_allclose(x.numpy(), expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("tip", ["a_tip", "b_tip"])
def test_toy_fingertips_match_an_independent_computation(toy, tip):
    f = toy.tips.index(tip)
    q = random_hand_q(toy, 50, seed=3)
    n = toy.fingers[f].n_joints
    expected = np.stack([toy_tip(tip, row[:n]) for row in q[:, f].numpy()])
    np.testing.assert_allclose(toy.fk(q)[:, f].numpy(), expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("hand_name", ["toy", "shadow"])
def test_stacked_hand_equals_each_finger_and_the_pk_reference(hand_name, request):
    hand = request.getfixturevalue(hand_name)
    q = random_hand_q(hand, 64, seed=7)
    x, jac = hand.fk_and_jacobian(q)
    torch.testing.assert_close(hand.fk(q), x, rtol=0, atol=1e-15)
    for f, finger in enumerate(hand.fingers):
        n = finger.n_joints
        reference = Finger(hand.urdf_path, finger.tip, base=hand.base, fast=False, dtype=torch.float64)
        xr, jr = reference.fk_and_jacobian(q[:, f, :n])
        torch.testing.assert_close(x[:, f], xr, rtol=0, atol=1e-12)
        torch.testing.assert_close(jac[:, f, :, :n], jr, rtol=0, atol=1e-12)
        assert bool((jac[:, f, :, n:] == 0).all())  # padding slots move nothing
        torch.testing.assert_close(finger.fk(q[:, f, :n]), xr, rtol=0, atol=1e-12)


def test_mimic_jacobian_is_the_derivative_of_fk(toy):
    finger = toy.fingers[0]
    q = torch.tensor([0.1, 0.6], dtype=torch.float64, requires_grad=True)
    auto = torch.autograd.functional.jacobian(finger.fk, q)
    torch.testing.assert_close(finger.jacobian(q.detach()), auto, rtol=0, atol=1e-14)
    assert torch.autograd.gradcheck(finger.fk, (q,))


def test_pack_unpack_round_trip(shadow):
    q = random_hand_q(shadow, 5)
    flat = shadow.pack(q)
    assert flat.shape == (5, 22)
    torch.testing.assert_close(shadow.unpack(flat), q * shadow.joint_mask, rtol=0, atol=0)
    torch.testing.assert_close(shadow.pack(shadow.unpack(flat)), flat, rtol=0, atol=0)


def test_a_single_tip_is_a_one_finger_hand_rooted_at_the_urdf_root():
    hand = Hand(DEFAULT_URDF, ["rh_fftip"], dtype=torch.float64)
    assert hand.base == "rh_palm" and hand.n_fingers == 1 and hand.width == 4
    q = torch.tensor([[[0.1, 0.2, 0.3, 0.4]]], dtype=torch.float64)
    torch.testing.assert_close(hand.fk(q)[:, 0], Finger(DEFAULT_URDF, dtype=torch.float64).fk(q[:, 0]))


def test_a_lower_base_puts_targets_in_its_frame(shadow):
    """With --base rh_lfmetacarpal the little finger's chain starts below LFJ5, in that link's frame."""
    hand = Hand(SHADOW_HAND_URDF, ["rh_lftip"], base="rh_lfmetacarpal", dtype=torch.float64)
    assert hand.joint_names == ["rh_LFJ4", "rh_LFJ3", "rh_LFJ2", "rh_LFJ1"]
    x = hand.fk(torch.zeros(1, 1, 4, dtype=torch.float64))[0, 0]
    torch.testing.assert_close(x, torch.tensor([0.0, 0.0, 0.06579 + 0.096], dtype=torch.float64))


# ------------------------------------------------------------------------------------------------------ bad input
def _urdf(body: str) -> str:
    links = sorted({w.split('"')[1] for w in body.split() if w.startswith('link="')})
    return "<robot name='r'>" + "".join(f"<link name='{n}'/>" for n in links) + body + "</robot>"


def _joint(name, parent, child, *, mimic=None, xyz="0 0 0.1"):
    tag = f'<mimic joint="{mimic}" multiplier="1"/>' if mimic else ""
    return (f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/>'
            f"{tag}</joint>")


@pytest.mark.parametrize(
    "body, tips, base, fragment",
    [
        (None, ["a_tpi"], None, "tip: link 'a_tpi' is not in toy_hand.urdf (did you mean 'a_tip'"),
        (None, ["a_tip", "a_tip"], None, "tips: a_tip given more than once"),
        (None, ["a_tip", "a_dist"], None, "tips: 'a_dist' is above the other tips; a tip must end a finger"),
        (_joint("j1", "a", "b") + _joint("j2", "b", "c") + _joint("j3", "b", "d"), ["c", "d"], "a",
         "tips: 'c' and 'd' share the actuated joint 'j1' below the base 'a'"),
        (None, ["a_tip"], "b_mount", "base: link 'b_mount' is not above tip 'a_tip'"),
        (None, ["a_mount"], None, "tip: the chain from 'palm' to 'a_mount' has no movable joint"),
        (_joint("j1", "a", "b") + _joint("j2", "b", "c", mimic="ghost"), ["c"], None,
         "joint 'j2' mimics 'ghost', which is not a joint"),
        (_joint("j1", "a", "b", mimic="j2") + _joint("j2", "b", "c", mimic="j1"), ["c"], None,
         "mimic cycle through joints j1 -> j2 -> j1"),
        (_joint("j1", "a", "b") + _joint("j2", "b", "c") + _joint("j3", "a", "d", mimic="j1"), ["c", "d"],
         None, "share the actuated joint 'j1'"),
    ],
    ids=["unknown tip", "duplicate", "tip above tip", "shared joint", "base not above", "no actuated joint",
         "mimic of missing", "mimic cycle", "mimic across fingers"],
)
def test_bad_hands_are_one_line_value_errors(body, tips, base, fragment, tmp_path):
    path = TOY
    if body is not None:
        path = tmp_path / "robot.urdf"
        path.write_text(_urdf(body))
    with pytest.raises(ValueError) as info:
        Hand(path, tips, base=base, dtype=torch.float64)
    assert fragment in str(info.value) and "\n" not in str(info.value)


def test_meshes_are_never_loaded(toy):
    """The toy hand's visuals name mesh files that do not exist; parsing never touches them."""
    assert "no_such_package" in TOY.read_text()
    assert RobotModel(TOY).root == "palm"


# ----------------------------------------------------------------------------------------------- hand networks
def test_a_hand_network_is_one_network_per_finger(toy):
    gen = torch.Generator().manual_seed(0)
    net = DirectNet(toy.lower, toy.upper, joint_mask=toy.joint_mask, n_basis=8, generator=gen, dtype=torch.float64)
    with torch.no_grad():
        net.w.normal_(generator=gen)
        net.z.normal_(generator=gen)
        net.w.mul_(toy.joint_mask[..., None, None])  # a learner keeps the padding rows at 0
        net.z.mul_(toy.joint_mask[..., None, None, None] * toy.joint_mask[:, None, None, None, :])
    q = random_hand_q(toy, 9, seed=2)
    g = net(q)  # (9, F, W, 3)
    for f, finger in enumerate(toy.fingers):
        n = finger.n_joints
        own = net.finger(f)
        assert own.n_joints == n and own.chain_shape == ()
        torch.testing.assert_close(g[:, f, :n], own(q[:, f, :n]), rtol=0, atol=1e-13)
        torch.testing.assert_close(g[:, f, :n], own._g_direct(q[:, f, :n]), rtol=0, atol=1e-13)
    torch.testing.assert_close(g, net._g_direct(q), rtol=0, atol=1e-13)
    assert bool((g[:, 0, 2:] == 0).all())


def test_hand_least_squares_equals_each_finger_fitted_alone(toy):
    from cortex_ik.babbling import Babbler, LeastSquaresLearner

    gen = torch.Generator().manual_seed(4)
    net = DirectNet(toy.lower, toy.upper, joint_mask=toy.joint_mask, n_basis=8, generator=gen, dtype=torch.float64)
    alone = [net.finger(f) for f in range(toy.n_fingers)]
    babbler = Babbler(toy, 50, generator=gen)
    hand_learner = LeastSquaresLearner(net)
    learners = [LeastSquaresLearner(a) for a in alone]
    for _ in range(6):
        q, dq, dx = babbler.cycle()
        hand_learner.step(q, dq, dx)
        for f, (a, learner) in enumerate(zip(alone, learners, strict=True)):
            n = toy.fingers[f].n_joints
            learner.step(q[:, f, :n], dq[:, f, :n], dx[:, f])
            torch.testing.assert_close(net.finger(f).w, a.w, rtol=1e-9, atol=1e-9)
            torch.testing.assert_close(net.finger(f).z, a.z, rtol=1e-9, atol=1e-9)
    assert bool((dq[:, 0, 2] == 0).all())  # the padding slot never babbles
