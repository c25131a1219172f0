"""GO-gated reaching in a plant known only through its commands and its senses.

The loop of :mod:`cortex_ik.reach` carried onto a :class:`~cortex_ik.plant.Plant`: at every control period dt,

    θ, x ← sense()                                           (sensed joints, sensed fingertips)
    Δu  = g(t) · G(θ) (x_T − x̂) · dt                         (closed loop; open loop: G(θ) · d · ṡ(t) dt)
    u   ← clip(u + Δu),   apply(u, dt)                       (commands held for one control period)

where x̂ is the fingertip seen :data:`LEAD_S` ahead along its sensed velocity (x̂ = x + lead·ẋ, so the loop does
not hunt around the target against the servos' lag and friction); with delayed or noisy vision it is instead the
efference-copy estimate of :class:`cortex_ik.perturb.Vision`, whose forward model is the controller's own (G⁺ for
the learned map), and which leads the fingertip by itself. The loop never asks the plant for a model; the
baselines (:class:`MappedJacobianController`) do, and only they.

On a plant with dynamics the command is an integral of the seen error, so weak servos, friction and gravity are
overcome by the loop itself: it keeps moving the command while the fingertip is off the target; once the movement
is made, its gain rises to :data:`HOLD_GAIN` times the GO signal (:func:`holding_factor`), which winds the command up
against friction four times faster where the error left is small (not under delayed or noisy vision). A movement runs
``settings.max_duration`` (no finger is frozen early: a fingertip at rest may still be held off the target by
friction while its command creeps on), then optionally ``after_s`` more with the loop still on, which measures
whether it stays there. With ``submovements`` (by default where a posture memory is given, e.g. a run's babbled one,
:class:`PostureMemory`), the fingers that missed make corrective submovements in between, from that memory of command
vectors or one the plant senses once (:func:`plant_posture_memory`). The open loop plans once,
runs ``settings.open_loop_duration``, then holds its last command for ``settle_s`` so that a lagging servo arrives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import torch

from cortex_ik._validate import check_int
from cortex_ik.controllers import LEARNED_DAMPING_M, damped_inverse, learned_forward_model
from cortex_ik.perturb import Perturbation
from cortex_ik.reach import ReachSettings, _check_position_model, _nearest_postures, _planned_speed, _vision, go_signal

__all__ = ["PlantReach", "reach_plant", "MappedJacobianController", "urdf_controller", "simulator_controller",
           "learned_joint_response", "JointResponseLearner", "PostureMemory", "PositionController",
           "position_controller", "PathTarget", "measure_lag", "plant_posture_memory", "holding_factor",
           "OPEN_LOOP_SETTLE_S", "LEAD_S", "HOLD_GAIN", "HOLD_FROM_S", "HOLD_RAMP_S", "PLANT_MEMORY", "MEMORY_HOLD_S"]

#: Seconds an open-loop movement holds its last command before its error is read (servo lag).
OPEN_LOOP_SETTLE_S = 0.5
#: Seconds ahead the closed loop sees the fingertip, extrapolated from its sensed velocity (x̂ = x + lead·ẋ).
#: A plant with dynamics lags its commands (weak servos, friction); seeing where the fingertip is going instead
#: of where it is damps the loop, which otherwise hunts around the target in stick–slip. Measured on
#: robots/shadow_hand.xml (18 targets × 5 fingers, 10,000 babbling movements, g0 = 40/s): the learned map's mean
#: error at 3 s falls from 0.053 mm (no lead) to 0.0015 mm (0.05 s), the URDF pseudoinverse's from 0.040 to 0.0018.
LEAD_S = 0.05
#: The holding gain: once the movement is made, the closed loop's gain rises from the GO signal's g(t) to this many
#: times it, linearly from :data:`HOLD_FROM_S` over :data:`HOLD_RAMP_S` (the movement's speed profile, over by then,
#: is unchanged). Near the target the command moves at a rate proportional to the error, so against the servos'
#: friction a small error took seconds to wind the command up; the holding gain winds it four times faster.
#: Measured on robots/shadow_hand.xml (runs/physics, eval/plant_suite.py's 200 hidden targets, all five fingers,
#: 2026-12-24): within 0.01 mm at 3 s, A's inverse 82.0 → 91.9 %, the URDF pseudoinverse 81.2 → 92.0 %, G 74.7 →
#: 87.1 %, the peak speed the same (0.22 m/s). It is off under delayed or noisy vision (a 100 ms delay leaves no
#: margin for it: every reach of the 18 targets ended beyond 0.1 mm in a scratch run at ×4) and while tracking a path.
#: ×8 did a little more on the MuJoCo hand (93.1 % for A's inverse) but made examples/user_plant_finger.py's loop,
#: with its 4 rad/s rate limit, hunt (G 94.5 → 71.5 % within 0.01 mm; ×4: 97.5 %).
HOLD_GAIN = 4.0
#: Seconds into a movement (or a corrective submovement) at which the holding gain starts to rise.
HOLD_FROM_S = 1.0
#: Seconds the holding gain takes to rise from 1 to :data:`HOLD_GAIN` times the GO signal.
HOLD_RAMP_S = 1.0
#: Command vectors in a plant's posture memory (:func:`plant_posture_memory`, and at most in a run's babbled one,
#: :class:`PostureMemory`), the starts of its corrective submovements (``reach_plant(..., submovements=N)``).
PLANT_MEMORY = 1024
#: Seconds each remembered command vector is held before its fingertips are sensed (as eval/plant_suite.py's
#: hidden targets are made).
MEMORY_HOLD_S = 2.0
_PLANT_MEMORY_SEED = 2011


@dataclass
class PlantReach:
    """Trajectories and outcome of a batch of reaches in a plant (``C`` = (F,), one reach per finger and item).

    Attributes:
        t: (T,) times, s. theta: (T, B, F, W) sensed joints, rad. x: (T, B, F, 3) sensed fingertips, metres.
        commands: (T, B, F, U) the commands held from each time on (the last row repeats the final command).
        target: (B, F, 3) the last target, metres.
        error_mm: (B, F) fingertip–target distance at the end of the movement, mm (with submovements, at each
            item's own end, ``end_rows``).
        error_after_mm: (B, F) the same ``after_s`` later with the loop still on (None without; with submovements,
            ``after_s`` after each item's own end).
        reached: (B, F) ``error_mm <= tol_mm``.
        steps: (B, F) control steps until the fingertip last moved faster than ``settle_speed``.
        peak_speed: (B, F) largest fingertip speed, m/s.
        end_index: the row of ``t`` at the end of the movement (after the batch's last corrective submovement, if
            any).
        submovements: (B, F) corrective submovements each finger made (``reach_plant(..., submovements=N)``: at most
            N, and one more for a finger that went back to where it was best; None without them).
        end_rows: (B,) with submovements, the row of each item's own end: the end of the last submovement one of its
            fingers made, or of the movement if none did (the batch runs on for the others, and a finger held on
            meanwhile may drift); None without submovements (every item ends at ``end_index``).
    """

    t: torch.Tensor
    theta: torch.Tensor
    x: torch.Tensor
    commands: torch.Tensor
    target: torch.Tensor
    error_mm: torch.Tensor
    error_after_mm: torch.Tensor | None
    reached: torch.Tensor
    steps: torch.Tensor
    peak_speed: torch.Tensor
    end_index: int
    submovements: torch.Tensor | None = None
    end_rows: torch.Tensor | None = None

    def _at_end(self, rows: torch.Tensor) -> torch.Tensor:
        if self.end_rows is None:
            return rows[self.end_index]
        return rows[self.end_rows.to(rows.device), torch.arange(rows.shape[1], device=rows.device)]

    @property
    def final_x(self) -> torch.Tensor:
        """(B, F, 3) the fingertips at each item's end."""
        return self._at_end(self.x)

    @property
    def final_commands(self) -> torch.Tensor:
        """(B, F, U) the commands held at each item's end."""
        return self._at_end(self.commands)


class MappedJacobianController:
    """A URDF or simulator Jacobian mapped onto the actuators: G(θ) = M·J(θ)⁺ (or M·DLS), the baselines.

    What a roboticist holding only the model would do: solve for joint rotations with the Jacobian J (3 × P_f per
    finger, from the URDF at the sensed joints, or the simulator's own site Jacobian), then turn them into command
    changes through the transmission M (U × P_f: 1 for a joint actuator, the tendon's coefficients for a tendon, so
    a J0 command moves by Δq1 + Δq2).

    Args:
        jacobian: θ (B, F, W) → (B, F, 3, W) Jacobian, m/rad (zero columns on padding).
        command_map: (F, U, W) transmission M per finger.
        name: ``"pinv"``, ``"dls"``, ``"mujoco-pinv"``...
        damping: λ, metres: 0 for the pseudoinverse, > 0 for damped least squares Jᵀ(JJᵀ + λ²I)⁻¹.
    """

    def __init__(self, jacobian, command_map: torch.Tensor, *, name: str = "pinv", damping: float = 0.0):
        self.jacobian, self.command_map, self.name, self.damping = jacobian, command_map, name, float(damping)

    def __call__(self, theta: torch.Tensor) -> torch.Tensor:
        jac = self.jacobian(theta)  # (B, F, 3, W)
        inv = damped_inverse(jac, self.damping) if self.damping > 0 else torch.linalg.pinv(jac)  # (B, F, W, 3)
        return self.command_map.to(inv) @ inv  # (B, F, U, 3)

    def forward_model(self, theta: torch.Tensor, gain: torch.Tensor | None = None) -> torch.Tensor:
        """Δx ≈ A Δu with A = (M J⁺)⁺, (B, F, 3, U)."""
        return learned_forward_model(self(theta) if gain is None else gain)


def urdf_controller(plant, urdf, kind: str = "pinv") -> MappedJacobianController:
    """The URDF's pseudoinverse (``"pinv"``) or damped least squares (``"dls"``) mapped onto the plant's actuators.

    The URDF's joints are matched to the plant's sensed joints by name and its fingers to the plant's tips (the
    shipped robots/shadow_hand.urdf names them as robots/shadow_hand.xml does). The Jacobian is the URDF's at the
    *sensed* joint angles; the transmission is the plant's ``command_map``.

    Raises:
        ValueError: a tip or a sensed joint that the URDF does not have, or a plant without a command map.
    """
    from cortex_ik.controllers import DLS_DAMPING_M
    from cortex_ik.hand import Hand

    if kind not in ("pinv", "dls"):
        raise ValueError(f"controller: expected 'pinv' or 'dls' for a URDF baseline, got {kind!r}")
    hand = Hand(urdf, list(plant.tips), dtype=plant.dtype, device=plant.device)
    missing = [n for n in plant.proprio_names if n not in hand.joint_names]
    if missing:
        raise ValueError(f"urdf: {Path(urdf).name} has no joint {missing[0]!r} of this plant; the URDF baselines "
                         "need the plant's joints by name")
    command_map = plant.command_map()
    urdf_index = torch.tensor([hand.joint_names.index(n) for n in plant.proprio_names], device=plant.device)  # (P,)
    slot_in_finger = hand._slots.to(plant.device)[urdf_index] % hand.width  # (P,) each joint's column in its finger
    own = [torch.nonzero(torch.as_tensor(plant.proprio_finger == f, device=plant.device)).reshape(-1)
           for f in range(plant.n_fingers)]  # per finger, its sensed joints (indices into P)

    def jacobian(theta: torch.Tensor) -> torch.Tensor:
        flat = plant.unpack_proprio(theta)  # (B, P)
        q_urdf = flat.new_zeros(flat.shape[0], hand.n_joints)
        q_urdf[:, urdf_index] = flat
        jac = hand._jacobian(hand.clamp(hand.unpack(q_urdf)))  # (B, F, 3, W_urdf)
        flat_jac = flat.new_zeros(*jac.shape[:-1], len(plant.proprio_names))  # (B, F, 3, P)
        for f, mine in enumerate(own):
            flat_jac[:, f, :, mine] = jac[:, f, :, slot_in_finger[mine]]
        return plant.pack_jacobian(flat_jac)

    damping = DLS_DAMPING_M if kind == "dls" else 0.0
    return MappedJacobianController(jacobian, command_map, name=f"urdf-{kind}", damping=damping)


def simulator_controller(plant) -> MappedJacobianController:
    """MuJoCo's own site Jacobian at the current state, mapped onto the actuators: the model-based ideal.

    Raises:
        ValueError: a plant that has no simulator Jacobian (``site_jacobian``).
    """
    if not hasattr(plant.raw, "site_jacobian"):
        raise ValueError(f"controller: a {plant.kind} plant has no simulator Jacobian (site_jacobian)")
    command_map = plant.command_map()

    def jacobian(theta: torch.Tensor) -> torch.Tensor:
        return plant.pack_jacobian(plant._t(plant.raw.site_jacobian()))  # (B, F, 3, W)

    return MappedJacobianController(jacobian, command_map, name="mujoco-pinv")


_RESPONSE_RIDGE = 1e-10  # relative to the Gram matrix's mean diagonal (:class:`JointResponseLearner`)


class JointResponseLearner:
    """The least squares of how each finger's sensed joints follow its commands, θ ≈ S u + b, accumulated from
    (commands, sensed joints) pairs as they come: a (U + 1)² Gram matrix and a (U + 1) × W cross product per finger,
    whatever the number of pairs. A command plant's run feeds it every babbling movement's held command and the
    joints sensed after the hold (:class:`~cortex_ik.training.Trainer`), so the run's S (:meth:`solve`, saved in its
    checkpoint as ``joint_response``) costs no sensing of its own; :func:`learned_joint_response` feeds it a posture
    memory instead.

    Args:
        command_mask: (F, U) the plant's real commands (``plant.command_mask``).
        proprio_mask: (F, W) its real sensed joints (``plant.proprio_mask``).
    """

    def __init__(self, command_mask: torch.Tensor, proprio_mask: torch.Tensor):
        self.command_mask, self.proprio_mask = command_mask.bool(), proprio_mask.bool()
        (n_fingers, n_commands), width = command_mask.shape, proprio_mask.shape[-1]
        if proprio_mask.shape[0] != n_fingers:
            raise ValueError(f"proprio_mask: expected {n_fingers} fingers, got shape {tuple(proprio_mask.shape)}")
        kw = {"dtype": torch.float64, "device": command_mask.device}
        self.gram = torch.zeros(n_fingers, n_commands + 1, n_commands + 1, **kw)
        self.cross = torch.zeros(n_fingers, n_commands + 1, width, **kw)
        self.count = 0

    @torch.no_grad()
    def step(self, commands: torch.Tensor, theta: torch.Tensor) -> None:
        """Add (B, F, U) commands held and the (B, F, W) joints sensed at them."""
        want_u, want_w = (*self.command_mask.shape,), (*self.proprio_mask.shape,)
        if commands.ndim != 3 or tuple(commands.shape[1:]) != want_u:
            raise ValueError(f"commands: expected shape (B, {', '.join(map(str, want_u))}), got "
                             f"{tuple(commands.shape)}")
        if tuple(theta.shape) != (commands.shape[0], *want_w):
            raise ValueError(f"theta: expected shape ({commands.shape[0]}, {', '.join(map(str, want_w))}), got "
                             f"{tuple(theta.shape)}")
        u = torch.where(self.command_mask, commands, 0).to(self.gram)
        a = torch.cat([u, torch.ones_like(u[..., :1])], -1)  # (B, F, U + 1)
        self.gram += torch.einsum("bfi,bfj->fij", a, a)
        self.cross += torch.einsum("bfi,bfw->fiw", a, torch.where(self.proprio_mask, theta, 0).to(self.gram))
        self.count += int(commands.shape[0])

    def solve(self) -> torch.Tensor:
        """(F, W, U) S, float64, zero on padding.

        Raises:
            ValueError: no pairs yet.
        """
        if self.count == 0:
            raise ValueError("joint response: no (commands, sensed joints) pairs to fit yet")
        n_fingers, n_commands = self.command_mask.shape
        out = self.gram.new_zeros(n_fingers, self.proprio_mask.shape[-1], n_commands)
        for f in range(n_fingers):
            joints = torch.nonzero(self.proprio_mask[f]).reshape(-1)
            rows = torch.nonzero(self.command_mask[f]).reshape(-1)
            idx = torch.cat([rows, rows.new_tensor([n_commands])])  # the finger's commands and the constant
            gram, cross = self.gram[f][idx[:, None], idx[None, :]], self.cross[f][idx[:, None], joints[None, :]]
            # a vanishing ridge keeps a command that never moved solvable; a plain solve, unlike lstsq on the CPU,
            # gives the same digits every call
            ridge = _RESPONSE_RIDGE * gram.diagonal().mean() * torch.eye(len(idx), dtype=gram.dtype, device=gram.device)
            solution = torch.linalg.solve(gram + ridge, cross).to(out)  # (u + 1, w)
            out[f, joints[:, None], rows[None, :]] = solution[:-1].T
        return out

    def state_dict(self) -> dict:
        return {"gram": self.gram.clone(), "cross": self.cross.clone(), "count": self.count}

    def load_state_dict(self, state: dict) -> None:
        """Raises: ValueError: a state of another plant's shape."""
        gram, cross = state["gram"], state["cross"]
        if tuple(gram.shape) != tuple(self.gram.shape) or tuple(cross.shape) != tuple(self.cross.shape):
            raise ValueError(f"joint response: a state of shape {tuple(gram.shape)} / {tuple(cross.shape)}, expected "
                             f"{tuple(self.gram.shape)} / {tuple(self.cross.shape)} for this plant")
        self.gram, self.cross = gram.to(self.gram).clone(), cross.to(self.cross).clone()
        self.count = int(state["count"])


class PostureMemory:
    """A uniform sample of at most ``size`` (commands, sensed joints, sensed fingertips) triples out of all that
    come, kept by reservoir sampling (Vitter's algorithm R) with a generator of its own, so the stream itself is
    untouched. A command plant's run feeds it every babbling movement's held command and what it sensed at the end
    of the hold (:class:`~cortex_ik.training.Trainer`) and saves it in its checkpoint (``posture_memory``,
    :func:`cortex_ik.checkpoint.babbled_posture_memory`): the memory the corrective submovements of
    :func:`reach_plant` start from, at no sensing of its own, where :func:`plant_posture_memory` holds
    :data:`PLANT_MEMORY` command vectors 2 s each (about 34 minutes on a robot that holds one at a time).

    Args:
        command_mask: (F, U) the plant's real commands. proprio_mask: (F, W) its real sensed joints.
        size: the most triples kept (:data:`PLANT_MEMORY`). seed: the reservoir's generator's seed.
    """

    def __init__(self, command_mask: torch.Tensor, proprio_mask: torch.Tensor, *, size: int = PLANT_MEMORY,
                 seed: int = _PLANT_MEMORY_SEED):
        check_int("size", size, minimum=1)
        (n_fingers, n_commands), width = command_mask.shape, proprio_mask.shape[-1]
        if proprio_mask.shape[0] != n_fingers:
            raise ValueError(f"proprio_mask: expected {n_fingers} fingers, got shape {tuple(proprio_mask.shape)}")
        kw = {"dtype": torch.float64, "device": command_mask.device}
        self.commands = torch.zeros(size, n_fingers, n_commands, **kw)
        self.joints = torch.zeros(size, n_fingers, width, **kw)
        self.tips = torch.zeros(size, n_fingers, 3, **kw)
        self.size, self.seen = int(size), 0
        self.generator = torch.Generator().manual_seed(int(seed))

    @torch.no_grad()
    def step(self, commands: torch.Tensor, theta: torch.Tensor, x: torch.Tensor) -> None:
        """Offer (B, F, U) commands held, the (B, F, W) joints and (B, F, 3) fingertips sensed at them."""
        want = {"commands": (commands, self.commands), "theta": (theta, self.joints), "x": (x, self.tips)}
        for name, (got, kept) in want.items():
            if got.ndim != 3 or tuple(got.shape[1:]) != tuple(kept.shape[1:]) or got.shape[0] != commands.shape[0]:
                raise ValueError(f"{name}: expected shape ({commands.shape[0] if commands.ndim else 'B'}, "
                                 f"{', '.join(map(str, kept.shape[1:]))}), got {tuple(got.shape)}")
        n = int(commands.shape[0])
        index = torch.arange(self.seen, self.seen + n, dtype=torch.float64)
        # algorithm R: the t-th item (from 0) replaces a uniform slot of [0, t] if that slot is one of the kept
        slot = (torch.rand(n, generator=self.generator, dtype=torch.float64) * (index + 1)).floor().long()
        slot = torch.where(index < self.size, index.long(), slot)
        slots: dict[int, int] = {}
        for i, j in enumerate(slot.tolist()):  # in order: a later item that draws the same slot replaces it
            if j < self.size:
                slots[j] = i
        if slots:
            rows = torch.tensor(list(slots.values()), device=self.commands.device)
            to = torch.tensor(list(slots.keys()), device=self.commands.device)
            self.commands[to] = commands[rows].to(self.commands)
            self.joints[to] = theta[rows].to(self.joints)
            self.tips[to] = x[rows].to(self.tips)
        self.seen += n

    def memory(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None:
        """``(commands (M, F, U), sensed joints (M, F, W), sensed fingertips (M, F, 3))``, M = min(seen, size), as
        :func:`plant_posture_memory` gives them; None before the first triple."""
        m = min(self.seen, self.size)
        return (self.commands[:m], self.joints[:m], self.tips[:m]) if m else None

    def state_dict(self) -> dict:
        m = min(self.seen, self.size)
        return {"commands": self.commands[:m].clone(), "joints": self.joints[:m].clone(),
                "tips": self.tips[:m].clone(), "seen": self.seen, "size": self.size,
                "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict) -> None:
        """Raises: ValueError: a state of another plant's shape or size."""
        m = min(int(state["seen"]), self.size)
        shapes = [tuple(state[k].shape) for k in ("commands", "joints", "tips")]
        want = [(m, *t.shape[1:]) for t in (self.commands, self.joints, self.tips)]
        if int(state.get("size", self.size)) != self.size or shapes != want:
            raise ValueError(f"posture memory: a state of shapes {shapes} (size {state.get('size')}), expected "
                             f"{want} (size {self.size}) for this plant")
        for kept, k in ((self.commands, "commands"), (self.joints, "joints"), (self.tips, "tips")):
            kept.zero_()
            kept[:m] = state[k].to(kept)
        self.seen = int(state["seen"])
        self.generator.set_state(state["generator"])


def learned_joint_response(plant, size: int = PLANT_MEMORY) -> torch.Tensor:
    """(F, W, U) S ≈ ∂θ/∂u, how each finger's sensed joints follow its commands, learned from what the plant senses.

    Every sensed joint of a finger is fitted, by least squares, as an affine function of that finger's commands
    over the plant's posture memory (:func:`plant_posture_memory`: ``size`` command vectors drawn over every
    command's range, held 2 s each, sensed once per plant): θ ≈ S u + b (:class:`JointResponseLearner`). A joint
    servo's column picks out its joint, a tendon's column holds the average split it makes between its joints, and
    a passive joint coupled to a driven one gets the coupling's slope; what gravity and friction add is averaged in.
    Zero on padding. It reads nothing of the actuators' own transmission (``command_map``), so a user plant needs
    none. On robots/shadow_hand.xml (1,024 postures, about 6 s of sensing) it splits every J0 command 0.49 /
    0.50–0.51 between J2 and J1, and gives each joint servo's own joint 0.87–1.00. A run's checkpoint carries the S
    its babbling fitted (:func:`cortex_ik.checkpoint.plant_joint_response`), which needs no sensing."""
    commands, theta, _ = plant_posture_memory(plant, size)
    learner = JointResponseLearner(plant.command_mask, plant.proprio_mask)
    learner.step(commands.to(theta), theta)
    return learner.solve().to(theta)


class PositionController:
    """The run's position model carried onto the commands: G(θ) = A(θ)⁺ with A(θ) = ∂P/∂θ(θ) · S.

    P is the position model x ≈ P(θ) of the sensed joints that a command plant's run babbles
    (:func:`cortex_ik.checkpoint.plant_position_net`; calling it gives ∂P/∂θ, (B, F, 3, W)) and S the joints'
    response to the commands (:func:`learned_joint_response`, (F, W, U)), so A is the fingertip's Jacobian in
    the commands, both factors learned from sensing; G is its pseudoinverse, as the baselines'
    (:class:`MappedJacobianController`) is of the URDF's or the simulator's Jacobian.

    Args:
        position_net: the position model. response: S, (F, W, U). name: the controller's name in reports.
    """

    #: λ, metres, of its re-plans over fewer commands (a command on its limit, a clamp): a learned map's
    #: (:data:`~cortex_ik.controllers.LEARNED_DAMPING_M`); G itself is the undamped pseudoinverse. On
    #: robots/shadow_hand.xml's hidden targets (eval/plant_suite.py, one movement) λ = 0 there gave 93.9 % within 0.01
    #: mm against 94.7 %.
    damping = LEARNED_DAMPING_M

    def __init__(self, position_net, response: torch.Tensor, *, name: str = "position"):
        self.position_net, self.response, self.name = position_net, response, name

    def forward_model(self, theta: torch.Tensor, gain: torch.Tensor | None = None) -> torch.Tensor:
        """A(θ) = ∂P/∂θ(θ) · S, (B, F, 3, U) m per command unit."""
        return self.position_net(theta) @ self.response.to(theta)

    def __call__(self, theta: torch.Tensor) -> torch.Tensor:
        return torch.linalg.pinv(self.forward_model(theta))  # (B, F, U, 3)


def position_controller(plant, position_net, response: torch.Tensor | None = None) -> PositionController:
    """:class:`PositionController` on ``plant``: its position model and the joint response
    :func:`learned_joint_response` fits (or ``response``, (F, W, U), e.g. one fitted once for several plants).

    Raises:
        ValueError: a position model that is not of this plant's sensed joints, or a response of another shape.
    """
    _check_position_model(position_net, (plant.n_fingers, plant.proprio_mask.shape[-1]), "sensed joints",
                          plant.dtype, joint_mask=plant.proprio_mask, kind="of the sensed joints (a learned x ≈ P(θ))")
    s = learned_joint_response(plant) if response is None else torch.as_tensor(response)
    want = (plant.n_fingers, plant.proprio_mask.shape[-1], plant.command_mask.shape[-1])
    if tuple(s.shape) != want:
        raise ValueError(f"response: expected shape {want}, got {tuple(s.shape)}")
    return PositionController(position_net, s.to(dtype=plant.dtype, device=plant.device))


class PathTarget(Perturbation):
    """A target schedule that follows a path in time, fed forward (tracking in a plant, eval/track.py).

    At each control step the target is where the path will be at the end of the step, and the path's velocity is
    added to the spatial command (the loop then only corrects the error, rather than lagging the path by its speed
    over g0).

    Args:
        times: (M,) seconds, increasing from 0. points: (M, 3) metres. finger: the finger that follows it.
        rest: (B, F, 3) the targets of every finger (the others hold theirs).
    """

    kind = "target"
    on_plant = True

    def __init__(self, times: torch.Tensor, points: torch.Tensor, finger: int, rest: torch.Tensor):
        self.times, self.points, self.finger, self.rest = times, points, int(finger), rest

    def _at(self, t: float) -> torch.Tensor:
        from cortex_ik.tracking import interpolate

        return interpolate(self.times, self.points, torch.tensor([t], dtype=self.times.dtype))[0]  # (3,)

    def target(self, state) -> torch.Tensor:
        out = self.rest.to(state.target).clone()
        out[:, self.finger] = self._at(state.t + state.dt).to(out)
        return out

    def feedforward(self, state) -> torch.Tensor:
        """(B, F, 3) the path's velocity over the coming step, m/s (0 for the other fingers)."""
        out = torch.zeros_like(state.x)
        out[:, self.finger] = ((self._at(state.t + state.dt) - self._at(state.t)) / state.dt).to(out)
        return out

    def describe(self) -> str:
        return "path"


@torch.no_grad()
def measure_lag(plant, *, step: float = 0.05, seconds: float = 0.5) -> torch.Tensor:
    """(F,) each finger's servo time constant, seconds, from sensing alone: the time its fingertip takes to cover
    1 − 1/e of the way after a step of every command by ``step`` from rest at the start (a first-order fit).

    Uses a one-instance copy of the plant (its own state; the caller's plant is not moved).
    """
    probe = plant.with_batch(1) if plant.batch != 1 else plant
    probe.reset()
    dt = float(getattr(probe.raw, "control_period", 0.005))
    x0 = probe.sense()[1][0]  # (F, 3)
    c = torch.minimum(probe.start + step * probe.command_mask, probe.command_upper)
    xs = []
    for _ in range(max(2, round(seconds / dt))):
        probe.apply(c, dt)
        xs.append(probe.sense()[1][0])
    xs = torch.stack(xs)  # (T, F, 3)
    final = xs[-1] - x0
    share = ((xs - x0) * final).sum(-1) / (final * final).sum(-1).clamp_min(1e-18)  # (T, F), 0 → 1
    reached = share >= 1.0 - math.exp(-1.0)
    first = torch.where(reached.any(0), reached.double().argmax(0), torch.full_like(reached[0], len(xs) - 1,
                                                                                    dtype=torch.long))
    return (first.to(torch.float64) + 1.0) * dt


def holding_factor(t, hold_gain: float = HOLD_GAIN):
    """The factor on the GO signal at time ``t`` (seconds, a float or a tensor) of a movement: 1 until
    :data:`HOLD_FROM_S`, rising linearly to ``hold_gain`` over :data:`HOLD_RAMP_S` (:data:`HOLD_GAIN`)."""
    if hold_gain == 1.0:
        return 1.0
    if isinstance(t, torch.Tensor):
        return 1.0 + (hold_gain - 1.0) * ((t - HOLD_FROM_S) / HOLD_RAMP_S).clamp(0.0, 1.0)
    return 1.0 + (hold_gain - 1.0) * min(max((t - HOLD_FROM_S) / HOLD_RAMP_S, 0.0), 1.0)


def _command_bounds(plant, perturbations, commands: torch.Tensor):
    """(B, F, U) per-item command bounds: the ranges, narrowed by each perturbation's
    :meth:`~cortex_ik.perturb.Perturbation.command_bounds` (a clamped command locked, the start moved there)."""
    lower = plant.command_lower.expand_as(commands).clone()
    upper = plant.command_upper.expand_as(commands).clone()
    commands = commands.clone()
    for p in perturbations:
        p.command_bounds(plant, commands, lower, upper)
    return commands, lower, upper


def _replan(controller, theta: torch.Tensor, gain: torch.Tensor, step: torch.Tensor, free: torch.Tensor):
    """The command step over the free commands that best makes the spatial step, through the controller's own
    forward model A (G⁺, or the forward model babbled alongside): Δu = A_fᵀ(A_f A_fᵀ + λ²I)⁻¹ Δx, with A_f the
    columns of the free commands and λ the controller's re-plan damping. (B, F, U)."""
    from cortex_ik.controllers import damped_step, forward_model, replan_damping

    a = forward_model(controller, theta, gain) * free[..., None, :].to(gain.dtype)  # (B, F, 3, U)
    return damped_step(a, step, replan_damping(controller))


@torch.no_grad()
def reach_plant(plant, controller, target: torch.Tensor, *, settings: ReachSettings | None = None,
                start_state=None, start_commands: torch.Tensor | None = None, open_loop: bool = False,
                after_s: float = 0.0, settle_s: float = OPEN_LOOP_SETTLE_S, lead_s: float = LEAD_S,
                lag_s=None, perturbations=(), on_command=None, internal_model=None,
                submovements: int | None = None, memory=None, tol_mm: float | None = None,
                hold_gain: float = HOLD_GAIN) -> PlantReach:
    """Reach (B, F, 3) targets in ``plant`` (see the module docstring).

    Args:
        plant: a :class:`~cortex_ik.plant.Plant` of batch B.
        controller: θ (B, F, W) → G (B, F, U, 3): :class:`~cortex_ik.controllers.DirectController` on a plant
            network, or :class:`MappedJacobianController`.
        target: (B, F, 3) or (F, 3) targets, metres, in the plant's base frame.
        settings: the loop's parameters (``dt`` is replaced by the plant's control period where it has one). With
            ``limit_aware`` (the default), a finger whose step pushes a command that is on its limit further has the
            step re-planned over its other commands through the controller's forward model, as a clamped command's
            (closed loop, not under delayed or noisy vision, where it took the learned map's mean error from 0.018
            to 0.33 mm at 50 ms on robots/shadow_hand.xml; since 2026-12-24; ``ReachSettings(limit_aware=False)``: the
            step clipped, as before).
        start_state: (B, S) captured plant state to start from (default: where the plant is).
        start_commands: (B, F, U) or (F, U) the commands held at the start (default the plant's start).
        open_loop: plan once, no visual feedback.
        after_s: seconds to go on with the loop after the movement (``error_after_mm``).
        settle_s: seconds an open-loop movement holds its last command before its error is read.
        lead_s: the closed loop's look-ahead, seconds (:data:`LEAD_S`; 0: the fingertip as sensed). Off under a
            delay or noise, whose efference-copy estimate already leads the fingertip.
        lag_s: the servos' time constant, seconds (scalar or (F,); :func:`measure_lag`), for the efference copy
            under a delay or noise: it then predicts the fingertip as the servos deliver the commands.
        perturbations: :class:`~cortex_ik.perturb.Clamp` (a command locked: its finger's step is re-planned over
            the free commands through the controller's forward model), ``Delay``, ``Noise``, ``Rotate``,
            ``TargetJump`` and :class:`PathTarget`: those whose ``on_plant`` says they have a meaning here (the loop
            asks them through their hooks: ``command_bounds``, ``target``, ``sensing``, ``difference``,
            ``feedforward``); others are refused.
        on_command: called with (step, time, flat commands (B, n)) before each command is applied (traces).
        internal_model: reach without vision: a learned position model x ≈ P(θ) of the sensed joints
            (:class:`~cortex_ik.direct.PositionModel` over the plant's proprioception, e.g. the one a command
            plant's run babbles, :func:`cortex_ik.checkpoint.plant_position_net`). The closed loop sees each
            fingertip where P puts it at the sensed joints (proprioception) and leads it as it leads vision;
            ``x``, ``error_mm`` and ``error_after_mm`` are the sensed fingertips (closed loop only, without
            perturbations; default None: the loop sees the fingertip).
        submovements: corrective submovements (closed loop only, without perturbations). Default None: up to
            :data:`~cortex_ik.reach.DEFAULT_SUBMOVEMENTS` (as :func:`cortex_ik.reach.reach`) where a ``memory`` is given
            and the reach is a closed loop without perturbations, else none: a memory left to sense is
            :data:`PLANT_MEMORY` command vectors held :data:`MEMORY_HOLD_S` each, a batch in simulation but about 34
            minutes on a robot that holds one at a time. After the movement, a finger seen farther than ``tol_mm`` from
            its target moves its commands, GO-gated, to those of the remembered command vector whose fingertip lay
            nearest the target (without vision, where its position model puts it), then closes the loop again for
            ``max_duration``; the next submovement uses the next nearest. A finger the submovements left seen more than
            ``tol_mm`` farther from its target than it was at its best then makes one more, back to the commands it
            held there (a remembered seed can lead the loop astray). The other fingers' loops stay closed meanwhile
            (under a held command a plant with dynamics drifts). ``error_mm`` is read at each item's own end, after the
            last submovement one of its fingers made (at the movement's end if none did: the batch runs on for the other
            items, and on robots/shadow_hand.xml a finger held on that long lets its J1/J2 split creep towards a limit),
            and ``error_after_mm`` ``after_s`` after that.
        memory: the remembered ``(commands (M, F, U), sensed joints (M, F, W), sensed fingertips (M, F, 3))`` the
            submovements start from: a run's babbled one (:func:`cortex_ik.checkpoint.babbled_posture_memory`,
            :class:`PostureMemory`, no sensing) or None: :func:`plant_posture_memory`, sensed once per plant when a
            finger first misses.
        tol_mm: the distance, mm, beyond which a finger makes a submovement (default ``settings.tol_mm``).
        hold_gain: the closed loop's gain once the movement is made, in times the GO signal (:data:`HOLD_GAIN`,
            :func:`holding_factor`; 1: the GO signal alone, as before 2026-12-24). Off (1) under delayed or noisy
            vision and while tracking a path (:class:`PathTarget`). On a plant with a sensing delay of its own,
            pass 1.

    Raises:
        ValueError: a wrong shape, a perturbation that has no meaning on a plant, a non-finite plan.
    """
    from cortex_ik.perturb import LoopState

    settings = settings or ReachSettings()
    dt = float(getattr(plant.raw, "control_period", settings.dt))
    perturbations = list(perturbations)
    for p in perturbations:
        if not getattr(p, "on_plant", False):
            raise ValueError(f"perturbation: {p.describe()} has no meaning on a {plant.kind} plant (clamp, delay, "
                             "noise, rotation and target jumps do)")
    if memory is not None:
        memory = _check_memory(memory, plant)
    if submovements is None:
        from cortex_ik.reach import DEFAULT_SUBMOVEMENTS

        submovements = DEFAULT_SUBMOVEMENTS if memory is not None and not open_loop and not perturbations else 0
    if isinstance(submovements, bool) or not isinstance(submovements, int) or submovements < 0:
        raise ValueError(f"submovements: expected an integer >= 0 or None, got {submovements!r}")
    if submovements and (open_loop or perturbations):
        why = "an open-loop reach senses nothing to correct" if open_loop else "perturbations change the plant"
        raise ValueError(f"submovements: expected 0 here ({why}), got {submovements}")
    if tol_mm is not None and (isinstance(tol_mm, bool) or not isinstance(tol_mm, (int, float))
                               or not 0 < tol_mm < math.inf):
        raise ValueError(f"tol_mm: expected a finite number > 0, got {tol_mm!r}")
    if isinstance(hold_gain, bool) or not isinstance(hold_gain, (int, float)) or not 1 <= hold_gain < math.inf:
        raise ValueError(f"hold_gain: expected a finite number >= 1, got {hold_gain!r}")
    if internal_model is not None:
        if open_loop or perturbations:
            why = "an open-loop reach senses nothing" if open_loop else "the model is of the unperturbed plant"
            raise ValueError(f"internal_model: expected None here ({why})")
        _check_position_model(internal_model, (plant.n_fingers, plant.proprio_mask.shape[-1]), "sensed joints",
                              plant.dtype, joint_mask=plant.proprio_mask,
                              kind="of the sensed joints (a learned x ≈ P(θ))")
    dtype, device = plant.dtype, plant.device
    target = torch.as_tensor(target, dtype=dtype, device=device)
    if target.ndim == 2:
        target = target.expand(plant.batch, *target.shape)
    if tuple(target.shape) != (plant.batch, plant.n_fingers, 3):
        raise ValueError(f"target: expected shape ({plant.batch}, {plant.n_fingers}, 3), got {tuple(target.shape)}")
    if start_state is not None:
        plant.set_state(start_state)
    c = plant.start if start_commands is None else torch.as_tensor(start_commands, dtype=dtype, device=device)
    c = c.expand(plant.batch, *plant.command_mask.shape).clone()
    c, lower, upper = _command_bounds(plant, perturbations, c)
    locked = (upper <= lower) & plant.command_mask  # (B, F, U) commands a clamp holds
    if bool(locked.any()):
        free = plant.command_mask & ~locked
        locked_fingers = locked.any(-1, keepdim=True)  # (B, F, 1)
    else:
        locked = None
    theta, x = plant.sense()
    vision, rotation = _vision(perturbations, controller, x, dt, lag_s=lag_s)
    # Delayed or noisy vision is filtered through the efference copy, whose forward model moves with the command
    # at once: that estimate already runs ahead of the lagging fingertip, and its velocity would only add noise.
    lead = float(lead_s) if vision is None else 0.0
    state = LoopState(q=theta, x=x, lower=lower, upper=upper, target=target, plant=plant, dt=dt)
    tracking = any(p.feedforward(state) is not None for p in perturbations)  # a path fed forward
    hold = float(hold_gain) if vision is None and not tracking and not open_loop else 1.0
    plan_limits = settings.limit_aware and vision is None and not open_loop  # as the hold, off when vision lags
    n_move = max(1, round((settings.open_loop_duration if open_loop else settings.max_duration) / dt))
    n_extra = max(0, round((settle_s if open_loop else after_s) / dt))
    if open_loop:
        times = torch.arange(n_move, dtype=dtype, device=device) * dt
        rate = go_signal(times, g0=settings.g0, beta=settings.beta)
        rate = rate / (rate.sum() * dt)
        direction = target - x
    ts, thetas, xs, cs = [0.0], [theta], [x], [c]
    peak = torch.zeros(x.shape[:-1], dtype=dtype, device=device)
    last_moving = torch.zeros(x.shape[:-1], dtype=torch.long, device=device)
    blind = internal_model is not None
    loop = {"c": c, "theta": theta, "x": x, "seen_prev": internal_model.position(theta) if blind else x,
            "peak": peak, "last_moving": last_moving, "target": target}

    def step(k: int, t: float, go_t=None, goal: torch.Tensor | None = None, moving: torch.Tensor | None = None,
             continuing: bool = False) -> None:
        """Control step ``k`` (the trajectory's row k + 1) at time ``t`` of its movement: the closed (or open) loop's
        command change, its GO signal at ``go_t`` if given (a (B, F, 1) time per finger) else at ``t``; the fingers
        ``moving`` (B, F, 1) take the commands ``goal`` instead. The row's time is t + dt, or with ``continuing``
        (the steps after a corrective submovement began) the last row's + dt."""
        c, theta, x, target = loop["c"], loop["theta"], loop["x"], loop["target"]
        state.k, state.t, state.q, state.x, state.target = k, t, theta, x, target
        for p in perturbations:
            new = p.target(state)
            if new is not None:
                loop["target"] = target = new
        if open_loop:
            command = direction * rate[k] if k < n_move else torch.zeros_like(x)
        else:
            seen = internal_model.position(theta) if blind else x if vision is None else vision.estimate
            ahead = seen + (lead / dt) * (seen - loop["seen_prev"])  # (B, F, 3) the fingertip lead_s ahead: x + lead·ẋ
            loop["seen_prev"] = seen
            error = target - ahead
            if rotation is not None:
                error = error @ rotation.T
            at = t if go_t is None else go_t
            command = go_signal(at, g0=settings.g0, beta=settings.beta) * holding_factor(at, hold) * error
            for p in perturbations:
                velocity = p.feedforward(state)
                if velocity is not None:
                    command = command + velocity
        gain = controller(theta)  # (B, F, U, 3)
        dc = (gain @ command[..., None])[..., 0] * dt
        if locked is not None:  # re-plan the locked fingers' step over the commands they still have
            dc = torch.where(locked_fingers, _replan(controller, theta, gain, command * dt, free), dc)
        if plan_limits:  # a command on its limit that the step pushes on: re-plan over the commands still free
            pushed = plant.command_mask & (((c >= upper) & (dc > 0)) | ((c <= lower) & (dc < 0)))  # (B, F, U)
            rows = pushed.any(-1, keepdim=True)
            if bool(rows.any()):
                still = plant.command_mask & ~pushed & (upper > lower)
                dc = torch.where(rows, _replan(controller, theta, gain, command * dt, still), dc)
        c_next = torch.maximum(torch.minimum(c + dc, upper), lower)
        if goal is not None:
            c_next = torch.where(moving, goal, c_next)
        if not bool(torch.isfinite(c_next).all()):
            name = getattr(controller, "name", type(controller).__name__)
            raise ValueError(f"controller: {name!r} produced NaN/inf command changes")
        if on_command is not None:
            on_command(k, t, plant.unpack_commands(c_next))
        plant.apply(c_next, dt)
        theta_next, x_next = plant.sense()
        if vision is not None:
            vision.update(theta, c_next - c, x_next)
        speed = (x_next - x).norm(dim=-1) / dt  # (B, F)
        loop["peak"] = torch.maximum(loop["peak"], speed)
        loop["last_moving"] = torch.where(speed >= settings.settle_speed, torch.full_like(loop["last_moving"], k + 1),
                                          loop["last_moving"])
        loop["c"], loop["theta"], loop["x"] = c_next, theta_next, x_next
        ts.append(ts[-1] + dt if continuing else t + dt)
        thetas.append(theta_next)
        xs.append(x_next)
        cs.append(c_next)

    for k in range(n_move):
        step(k, k * dt)
    made = end_rows = None
    if submovements:
        made, error_end, end_rows = _corrective_plant(plant, step, loop, n_move, dt, settings, submovements,
                                                      settings.tol_mm if tol_mm is None else tol_mm, internal_model,
                                                      len(ts) - 1, memory)
    else:
        error_end = (loop["target"] - loop["x"]).norm(dim=-1) * 1000.0
    end_index = len(ts) - 1
    base = end_index - n_move  # the steps the corrective submovements added (0 without them)
    for j in range(n_extra):
        step(base + n_move + j, (n_move + j) * dt, continuing=base > 0)
    x_rows = torch.stack(xs)  # (T, B, F, 3)
    error_last = (loop["target"] - loop["x"]).norm(dim=-1) * 1000.0
    if end_rows is not None and n_extra:  # after_s after each item's own end (the loop went on for it meanwhile)
        later = x_rows[end_rows + n_extra, torch.arange(x_rows.shape[1], device=x_rows.device)]  # (B, F, 3)
        error_last = (loop["target"] - later).norm(dim=-1) * 1000.0
    if open_loop:
        error_end, end_index = error_last, len(ts) - 1
    return PlantReach(
        t=torch.tensor(ts, dtype=dtype), theta=torch.stack(thetas), x=x_rows, commands=torch.stack(cs),
        target=loop["target"], error_mm=error_end,
        error_after_mm=None if open_loop or n_extra == 0 else error_last, reached=error_end <= settings.tol_mm,
        steps=loop["last_moving"], peak_speed=loop["peak"], end_index=end_index, submovements=made, end_rows=end_rows,
    )


def _check_memory(memory, plant) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``reach_plant``'s ``memory`` as three tensors in the plant's dtype and device, or a one-line ValueError."""
    if not isinstance(memory, (tuple, list)) or len(memory) != 3:
        size = f" of {len(memory)}" if isinstance(memory, (tuple, list)) else ""
        raise ValueError(f"memory: expected (commands, sensed joints, sensed fingertips), got {type(memory).__name__}"
                         f"{size}")
    commands, theta, x = (torch.as_tensor(t) for t in memory)
    n_f, n_u = plant.command_mask.shape
    want = {"commands": (commands, n_u), "sensed joints": (theta, plant.proprio_mask.shape[-1]), "fingertips": (x, 3)}
    m = commands.shape[0] if commands.ndim else 0
    for name, (t, width) in want.items():
        if t.ndim != 3 or tuple(t.shape) != (m, n_f, width) or m == 0:
            raise ValueError(f"memory: expected {name} of shape (M >= 1, {n_f}, {width}), got {tuple(t.shape)}")
        if not bool(torch.isfinite(t).all()):
            raise ValueError(f"memory: its {name} hold NaN or inf")
    return tuple(t.to(dtype=plant.dtype, device=plant.device) for t in (commands, theta, x))


def plant_posture_memory(plant, size: int = PLANT_MEMORY, *, seed: int = _PLANT_MEMORY_SEED):
    """What the plant senses at ``size`` command vectors spread over every command's range (a scrambled Sobol sample,
    seeded), each held :data:`MEMORY_HOLD_S` from its start state, all at once in a batch of ``size``:
    ``(commands (M, F, U), sensed joints (M, F, W), sensed fingertips (M, F, 3))``. The memory corrective
    submovements start from (``reach_plant(..., submovements=N)``) and the joint response is fitted to
    (:func:`learned_joint_response`), sensed once per plant and kept in its ``memo``, which the plant's
    ``with_batch`` copies share (about 6 s of wall time for robots/shadow_hand.xml at 1,024)."""
    check_int("size", size)
    cache = plant.memo.setdefault("posture_memory", {})
    if (size, seed) not in cache:
        p = plant.with_batch(size)
        p.reset()
        lo, hi = p.command_lower, p.command_upper  # (F, U)
        u = torch.quasirandom.SobolEngine(lo.numel(), scramble=True, seed=seed).draw(size, dtype=torch.float64)
        commands = (lo + u.to(lo).reshape(size, *lo.shape) * (hi - lo)) * p.command_mask
        p.apply(commands, MEMORY_HOLD_S)
        theta, x = p.sense()
        cache[(size, seed)] = (commands, theta, x)
    return cache[(size, seed)]


def _corrective_plant(plant, step, loop, n_move: int, dt: float, settings: ReachSettings, submovements: int,
                      tol_mm: float, internal_model, k: int, memory=None):
    """Up to ``submovements`` corrective submovements of each finger seen farther than ``tol_mm`` from its target
    (:func:`reach_plant`), through its ``step`` from control step ``k`` on, and then, for a finger they left seen
    more than ``tol_mm`` farther from it than it was at its best, one more back to the commands it held there: the
    (B, F) count each finger made (at most ``submovements`` + 1), the (B, F) errors, mm, and the (B,) rows at the end of
    each item's own reach (the end of the last submovement it took part in; the movement's end for an item that made
    none, however long the batch ran on for the others)."""
    made = torch.zeros(loop["x"].shape[:-1], dtype=torch.long, device=loop["x"].device)
    error_end = (loop["target"] - loop["x"]).norm(dim=-1) * 1000.0  # (B, F) each item's, at the end of its own reach
    end_rows = torch.full(made.shape[:1], k, dtype=torch.long, device=made.device)  # (B,)
    s = torch.cumsum(_planned_speed(replace(settings, dt=dt), loop["x"]), 0) * dt  # (T,) rising to 1, bell-shaped

    def seen_mm() -> torch.Tensor:  # (B, F) how far each finger sees itself from its target (without vision: P's)
        seen = internal_model.position(loop["theta"]) if internal_model is not None else loop["x"]
        return (loop["target"] - seen).norm(dim=-1) * 1000.0

    def correct(miss: torch.Tensor, goal: torch.Tensor) -> None:
        """The fingers ``miss`` (B, F) move their commands, GO-gated, to ``goal`` (B, F, U) and close the loop again."""
        nonlocal k, made, going, error_end, end_rows
        m = miss[..., None]  # (B, F, 1)
        c_from = loop["c"]
        c_goal = torch.where(m, goal.to(c_from), c_from)
        # the others' loops stay closed (a plant with dynamics drifts under a held command), their GO signal risen
        settled = torch.full(m.shape, settings.max_duration, dtype=c_from.dtype, device=c_from.device)
        for j in range(s.shape[0]):  # the move in command space
            step(k, j * dt, go_t=settled, goal=c_goal if j == s.shape[0] - 1 else c_from + (c_goal - c_from) * s[j],
                 moving=m, continuing=True)
            k += 1
        for j in range(n_move):  # and the loop closed again from there
            step(k, j * dt, go_t=torch.where(m, torch.full_like(settled, j * dt), settled), continuing=True)
            k += 1
        made = made + miss.to(made.dtype)
        going = miss.any(-1)  # (B,) the items that took part: their reach ends here, the others' had ended before
        error_end = torch.where(going[:, None], (loop["target"] - loop["x"]).norm(dim=-1) * 1000.0, error_end)
        end_rows = torch.where(going, torch.full_like(end_rows, k), end_rows)

    seeds = None
    going = torch.ones_like(end_rows, dtype=torch.bool)  # (B,) the items whose reach goes on
    error = seen_mm()
    best_mm, best_c = error, loop["c"].clone()  # each finger's best seen error so far and the commands held there
    for sub in range(submovements):
        miss = (error > tol_mm) & going[:, None]  # (B, F)
        if not bool(miss.any()):
            break
        if seeds is None:  # the remembered commands nearest each target, the k-th for the k-th submovement
            commands, theta, x = plant_posture_memory(plant) if memory is None else memory
            if internal_model is not None:  # without vision, where the model puts the remembered fingertips
                with torch.no_grad():
                    x = internal_model.position(theta)
            seeds = _nearest_postures((commands, x), loop["target"], submovements)  # (k, B, F, U)
        if sub >= seeds.shape[0]:
            break
        correct(miss, seeds[sub])
        error = seen_mm()
        better = error < best_mm
        best_mm, best_c = torch.where(better, error, best_mm), torch.where(better[..., None], loop["c"], best_c)
    # a seed can lead the loop somewhere worse (on robots/shadow_hand.xml 15-20 of 1,000 hidden-target reaches ended
    # 0.1-5 mm farther than their movement had): such a finger goes back to where it saw itself nearest
    back = (error > tol_mm) & (error > best_mm + tol_mm) & (made > 0) & going[:, None]
    if bool(back.any()):
        correct(back, best_c)
    return made, error_end, end_rows
