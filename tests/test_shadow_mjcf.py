"""robots/shadow_hand.xml, the Shadow hand as a MuJoCo plant, against robots/shadow_hand.urdf; and its test variant.

The kinematics must be the URDF's (tip sites checked against the library's URDF forward kinematics in the palm
frame), the actuation Shadow's (position servos, J1 + J2 on one tendon servo per finger), the physics sane (joint
damping, armature and friction, gravity, capsules, a still hand at rest) and the ``home`` keyframe the paper's
start posture. ``tests/data/shadow_hand_variant.xml`` is another plant with the same names and a wrist.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from conftest import DATA
from cortex_ik.hand import SHADOW_HAND_URDF, SHADOW_TIPS, Hand
from cortex_ik.kinematics import RobotModel, robot_file
from cortex_ik.protocol import START_DEG

mujoco = pytest.importorskip("mujoco")

SHADOW_MJCF = robot_file("shadow_hand.xml")
VARIANT_MJCF = DATA / "shadow_hand_variant.xml"
FINGERS = ("FF", "MF", "RF", "LF")
CONTROL_PERIOD = 0.005  # s, cortex_ik's command hold (DESIGN.md "Plants")
TIP_TOL = 1e-6  # m


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(SHADOW_MJCF))


@pytest.fixture(scope="module")
def variant():
    return mujoco.MjModel.from_xml_path(str(VARIANT_MJCF))


@pytest.fixture(scope="module")
def urdf() -> RobotModel:
    return RobotModel(SHADOW_HAND_URDF)


@pytest.fixture(scope="module")
def hand() -> Hand:
    return Hand(dtype=torch.float64)


def names(m, kind: str, count: int) -> list[str]:
    """The names of a model's ``count`` objects of ``kind`` (``"joint"``, ``"actuator"``, ...), in id order."""
    return [getattr(m, kind)(i).name for i in range(count)]


def tips_in_palm(m, d) -> np.ndarray:
    """(5, 3) the tip sites, :data:`SHADOW_TIPS` order, in the rh_palm body's frame, metres."""
    palm = m.body("rh_palm").id
    rot, origin = d.xmat[palm].reshape(3, 3), d.xpos[palm]
    return np.stack([rot.T @ (d.site_xpos[m.site(t).id] - origin) for t in SHADOW_TIPS])


def model_qpos(m, joint: str) -> int:
    """The qpos address of a hinge joint."""
    return int(m.jnt_qposadr[m.joint(joint).id])


def home_data(m):
    """A fresh MjData at the ``home`` keyframe, its ctrl the keyframe's, forward dynamics done."""
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    return d


# ------------------------------------------------------------------------------------------------- kinematics
def test_every_urdf_joint_is_a_hinge_of_the_same_name_links_and_range(model, urdf):
    moving = {n: j for n, j in urdf.joints.items() if j.type != "fixed"}
    assert sorted(names(model, "joint", model.njnt)) == sorted(moving)
    bodies = set(names(model, "body", model.nbody))
    for name, j in moving.items():
        jid = model.joint(name).id
        assert model.jnt_type[jid] == mujoco.mjtJoint.mjJNT_HINGE, name
        assert model.jnt_limited[jid], name
        np.testing.assert_allclose(model.jnt_range[jid], (j.lower, j.upper), rtol=0, atol=1e-12, err_msg=name)
        body = model.jnt_bodyid[jid]
        assert model.body(body).name == j.child, name
        assert model.body(model.body_parentid[body]).name == j.parent, name
    # Fixed tip links are merged into their distal body; every other link is a body of the same name.
    assert {link for link in urdf.links if link not in SHADOW_TIPS} <= bodies


@pytest.mark.parametrize("path", [SHADOW_MJCF, VARIANT_MJCF], ids=["shadow_hand", "variant"])
def test_tip_sites_match_the_urdf_fk_in_the_palm_frame(path, hand):
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    g = torch.Generator().manual_seed(7)
    u = torch.rand(64, hand.n_fingers, hand.width, generator=g, dtype=torch.float64)
    home = torch.zeros(1, hand.n_fingers, hand.width, dtype=torch.float64)
    for i, joints in enumerate(hand.finger_joint_names):
        home[0, i, : len(joints)] = torch.tensor([math.radians(START_DEG[n]) for n in joints])
    q = torch.cat([home, hand.lower + u * (hand.upper - hand.lower)])  # home first, then 64 random postures
    expected = hand.fk(q).numpy()
    worst = 0.0
    for b in range(q.shape[0]):
        d.qpos[:] = 0.0  # a wrist, if any, straight: it is above the palm and moves no palm-frame position
        for i, joints in enumerate(hand.finger_joint_names):
            for k, name in enumerate(joints):
                d.qpos[model_qpos(m, name)] = q[b, i, k].item()
        mujoco.mj_kinematics(m, d)
        worst = max(worst, float(np.abs(tips_in_palm(m, d) - expected[b]).max()))
    assert worst < TIP_TOL


# -------------------------------------------------------------------------------------------------- actuation
def expected_actuators() -> list[str]:
    out = []
    for f in FINGERS:
        out += [f"rh_A_{f}J5"] if f == "LF" else []
        out += [f"rh_A_{f}J4", f"rh_A_{f}J3", f"rh_A_{f}J0"]
    return out + [f"rh_A_THJ{j}" for j in (5, 4, 3, 2, 1)]


def test_actuators_are_shadows_position_servos_limited_to_the_joint_ranges(model):
    assert names(model, "actuator", model.nu) == expected_actuators()
    for a in range(model.nu):
        name = model.actuator(a).name
        kp = model.actuator_gainprm[a, 0]
        assert model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED, name
        assert model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_AFFINE, name
        assert model.actuator_biasprm[a, 1] == -kp and model.actuator_biasprm[a, 0] == 0, name
        assert 0.3 <= kp <= 2.0, f"{name}: kp {kp} is not a weak Shadow servo"
        assert model.actuator_ctrllimited[a] and model.actuator_forcelimited[a], name
        lo, hi = model.actuator_forcerange[a]
        assert lo < 0 < hi, name
        target = model.actuator_trnid[a, 0]
        if name.endswith("J0"):
            assert model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_TENDON, name
            assert model.tendon(target).name == name.replace("_A_", "_T_"), name
            np.testing.assert_allclose(model.actuator_ctrlrange[a], (0.0, math.pi), atol=1e-12, err_msg=name)
        else:
            assert model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT, name
            assert model.joint(target).name == name.replace("_A_", "_"), name
            np.testing.assert_array_equal(model.actuator_ctrlrange[a], model.jnt_range[target], err_msg=name)


def test_each_j0_tendon_is_j1_plus_j2_with_no_equality_coupling(model):
    assert model.ntendon == len(FINGERS)
    assert model.neq == 0  # J1 and J2 split the tendon's motion through the dynamics only
    for f in FINGERS:
        t = model.tendon(f"rh_T_{f}J0").id
        adr, num = model.tendon_adr[t], model.tendon_num[t]
        wraps = {model.joint(model.wrap_objid[w]).name: model.wrap_prm[w] for w in range(adr, adr + num)}
        assert all(model.wrap_type[w] == mujoco.mjtWrap.mjWRAP_JOINT for w in range(adr, adr + num))
        assert wraps == {f"rh_{f}J1": 1.0, f"rh_{f}J2": 1.0}


# ---------------------------------------------------------------------------------------------------- physics
def test_every_joint_has_damping_armature_and_frictionloss_under_gravity(model):
    for jid in range(model.njnt):
        dof = model.jnt_dofadr[jid]
        name = model.joint(jid).name
        assert model.dof_damping[dof] > 0 and model.dof_armature[dof] > 0 and model.dof_frictionloss[dof] > 0, name
    assert np.linalg.norm(model.opt.gravity) > 9.0
    steps = CONTROL_PERIOD / model.opt.timestep
    assert round(steps) >= 1 and math.isclose(steps, round(steps), abs_tol=1e-9)  # it divides the control period


def test_phalanges_have_capsule_collision_geoms_and_finger_links_weigh_tens_of_grams(model):
    for f in ("ff", "mf", "rf", "lf", "th"):
        for link in ("proximal", "middle", "distal"):
            body = model.body(f"rh_{f}{link}").id
            capsules = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body
                        and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE and model.geom_contype[g]]
            assert capsules, f"rh_{f}{link} has no colliding capsule"
            assert all(0.007 <= model.geom_size[g, 0] <= 0.010 for g in capsules)
            assert 0.01 <= model.body_mass[body] <= 0.05, f"rh_{f}{link}: {model.body_mass[body]} kg"


def test_the_palm_is_welded_with_fingers_horizontal_and_palm_facing_down(model):
    d = home_data(model)
    palm = model.body("rh_palm").id
    assert model.body_jntnum[palm] == 0 and model.body_parentid[palm] == 0
    rot = d.xmat[palm].reshape(3, 3)  # columns: the palm's axes in the world
    np.testing.assert_allclose(rot[:, 2], (1, 0, 0), atol=1e-12)  # fingers along world +x
    np.testing.assert_allclose(-rot[:, 1], (0, 0, -1), atol=1e-12)  # palm side down


def test_home_keyframe_is_the_paper_start_posture_with_matching_commands(model):
    d = home_data(model)
    for name, deg in START_DEG.items():
        assert d.qpos[model_qpos(model, name)] == pytest.approx(math.radians(deg), abs=1e-12), name
    for a in range(model.nu):
        name = model.actuator(a).name
        if name.endswith("J0"):
            f = name[len("rh_A_"):-2]
            want = math.radians(START_DEG[f"rh_{f}J1"] + START_DEG[f"rh_{f}J2"])
            assert want == pytest.approx(math.pi / 2)
            assert d.ten_length[model.actuator_trnid[a, 0]] == pytest.approx(want, abs=1e-12), name
        else:
            want = math.radians(START_DEG[name.replace("_A_", "_")])
        assert d.ctrl[a] == pytest.approx(want, abs=1e-12), name


def test_hand_at_rest_at_home_stays_finite_free_of_contacts_and_nearly_still(model):
    d = home_data(model)
    assert d.ncon == 0
    start = tips_in_palm(model, d)
    for _ in range(round(2.0 / model.opt.timestep)):
        mujoco.mj_step(model, d)
        assert d.ncon == 0
    assert np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()
    sag = np.linalg.norm(tips_in_palm(model, d) - start, axis=1)
    assert sag[0] < 0.005  # FF: weak servos against gravity sag by a millimetre or two, no more
    assert sag.max() < 0.01


def test_a_step_on_ffj3_is_followed_without_blowing_up(model):
    d = home_data(model)
    a, j = model.actuator("rh_A_FFJ3").id, model_qpos(model, "rh_FFJ3")
    d.ctrl[a] += 0.3
    for _ in range(round(1.0 / model.opt.timestep)):
        mujoco.mj_step(model, d)
    assert np.isfinite(d.qpos).all() and np.abs(d.qvel).max() < 0.5
    assert d.qpos[j] == pytest.approx(d.ctrl[a], abs=0.05)


def test_a_j0_command_moves_both_j1_and_j2(model):
    d = home_data(model)
    d.ctrl[model.actuator("rh_A_FFJ0").id] = 2.5
    j2, j1 = model_qpos(model, "rh_FFJ2"), model_qpos(model, "rh_FFJ1")
    before = d.qpos[[j2, j1]].copy()
    for _ in range(round(1.0 / model.opt.timestep)):
        mujoco.mj_step(model, d)
    assert np.all(d.qpos[[j2, j1]] > before + 0.05)
    assert d.qpos[j2] + d.qpos[j1] == pytest.approx(2.5, abs=0.05)


# ---------------------------------------------------------------------------------------------------- variant
def test_variant_is_another_plant_with_a_wrist_and_the_same_names(model, variant):
    v_joints = names(variant, "joint", variant.njnt)
    assert set(v_joints) == set(names(model, "joint", model.njnt)) | {"rh_WRJ2", "rh_WRJ1"}
    assert variant.body(variant.jnt_bodyid[variant.joint("rh_WRJ2").id]).name == "rh_wrist"
    assert variant.body(variant.jnt_bodyid[variant.joint("rh_WRJ1").id]).name == "rh_palm"
    assert variant.body(variant.body_parentid[variant.body("rh_wrist").id]).name == "rh_forearm"
    assert set(names(variant, "site", variant.nsite)) >= set(SHADOW_TIPS)
    assert set(names(variant, "actuator", variant.nu)) == set(expected_actuators()) | {"rh_A_WRJ2", "rh_A_WRJ1"}
    assert variant.opt.timestep != model.opt.timestep
    kp = {variant.actuator(a).name: variant.actuator_gainprm[a, 0] for a in range(variant.nu)}
    assert all(kp[n] > model.actuator_gainprm[model.actuator(n).id, 0] for n in expected_actuators())
    assert variant.dof_frictionloss.min() > model.dof_frictionloss.max()
    d = home_data(variant)
    assert np.isfinite(d.qacc).all() and d.ncon == 0


def test_finger_contacts_name_the_fingers_that_touch_and_only_those():
    """Two fingers abducted into each other touch (FF's J4 towards MF, MF's towards FF); at the start posture no finger
    touches another; a finger does not touch itself (its own links' capsules are not counted)."""
    from cortex_ik.mujoco_plant import MujocoPlant

    plant = MujocoPlant(SHADOW_MJCF, batch=3)
    u = np.tile(plant.start, (3, 1))
    ff, mf = plant.command_names.index("rh_A_FFJ4"), plant.command_names.index("rh_A_MFJ4")
    u[0, ff], u[0, mf] = 0.349, -0.349  # FF and MF pressed together
    u[1, ff], u[1, mf] = -0.349, 0.349  # apart: MF against RF, RF against LF
    plant.apply(u, 1.0)
    touching = plant.finger_contacts()
    assert touching.dtype == bool and touching.shape == (3, 5)
    assert touching[0].tolist() == [True, True, False, False, False]
    assert touching[1, 1] and touching[1, 2] and not touching[1, 0] and not touching[1, 4]
    assert not touching[2].any()  # the start posture
    assert not plant.finger_contacts()[2].any()  # reading them changes nothing
    state = plant.get_state()
    plant.finger_contacts()
    assert np.array_equal(plant.get_state(), state)
