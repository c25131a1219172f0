"""Babbling training of the DIRECT networks of a hand (or a single finger), with evaluation along the way.

:class:`Trainer` wires the library's pieces together: a :class:`~cortex_ik.hand.Hand` (a single finger is a
one-tip hand), one :class:`~cortex_ik.direct.DirectNet` per finger (stacked along a finger axis, so every
finger babbles, learns and is evaluated in the same batched calls), the babbling
:class:`~cortex_ik.babbling.Babbler` and a learner. :class:`Evaluator` measures the networks on each finger's
centre-out targets (:func:`cortex_ik.protocol.finger_targets`): the closed-loop reach error, the open-loop reach
error (direction planned once, no visual feedback) and the inverse-model error mean ‖J(θ)G(θ) − I‖_F over a
fixed probe set spread over each finger's joint box. ``train/babble.py`` is the command-line front end; it adds
TensorBoard, checkpoints and figures.

Reliability: a run is a pure function of its config on the CPU (same seed, same history, bit for bit);
:meth:`Trainer.state_dict` / :meth:`Trainer.from_checkpoint` capture and restore everything the rest of
the run depends on (network, learner and optimiser state, babbling postures, RNG states, evaluation
history and the last loss), so a resumed run continues exactly where the checkpoint left it. A non-finite
loss or parameter raises :class:`DivergenceError` before anything bad is saved.
"""

from __future__ import annotations

import contextlib
import copy
import math
import os
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import torch

from cortex_ik import protocol
from cortex_ik._validate import check_bool, check_int, check_positive
from cortex_ik.babbling import LEARNERS, Babbler, LeastSquaresLearner, intra_op_threads, make_learner
from cortex_ik.direct import (
    POSITION_BASES,
    POSITION_MODELS,
    DirectNet,
    forward_model_net,
    position_model_net,
    stack_networks,
)
from cortex_ik.hand import Hand
from cortex_ik.kinematics import DEFAULT_URDF, RobotModel
from cortex_ik.reach import REACHED_TOL_MM, DirectController, ReachSettings, blind_errors, reach_errors

__all__ = ["BabbleConfig", "DivergenceError", "Evaluator", "Trainer", "phase_summary", "PAPER_PHASES_MM",
           "available_cores", "solver_threads"]

#: Gentili et al. (2011), Fig. 2: reach error mean ± SD (mm) in the early, middle and late phases.
PAPER_PHASES_MM = {"early": (4.17, 2.34), "middle": (0.40, 0.47), "late": (0.40, 0.39)}

_DTYPES = {"float32": torch.float32, "float64": torch.float64}
#: The forward models an evaluation's limit-aware plan can use (:attr:`BabbleConfig.limit_model`).
LIMIT_MODELS = ("map", "forward")
#: Gaussian units of a forward model babbled only for the limit-aware plan (:attr:`BabbleConfig.forward_basis`).
FORWARD_PLAN_BASIS = 16
#: What a babbled forward model learns (:attr:`BabbleConfig.forward_kind`): the fingertip's displacement per
#: movement, Δx ≈ A(θ)Δθ, or its position, x ≈ P(θ) with A = ∂P/∂θ (:class:`cortex_ik.direct.PositionModel`).
FORWARD_KINDS = ("displacement", "position")
#: A position model's relative Tikhonov weight, by dtype (:attr:`BabbleConfig.forward_ridge`): its fit is a smooth
#: function sampled without noise, so the ridge only keeps the solve well posed; float32 needs the larger one.
POSITION_RIDGE = {"float64": 1e-7, "float32": 1e-4}
#: The limit-aware plan of a run saved before :attr:`BabbleConfig.limit_method` and ``limit_model`` existed: G's own
#: forward model, by projection.
SAVED_BEFORE_LIMIT_PLAN = {"limit_method": "project", "limit_model": "map"}


@dataclass
class BabbleConfig:
    """Everything a babbling run depends on (saved in its checkpoint)."""

    movements: int = 10_000  # babbling movements in total (a hand's fingers all move in each)
    batch: int = 100  # babbling fingers (hands) in parallel (B); 1 = the paper's one movement at a time
    learner: str = "lstsq"  # "lstsq" (ridge regression of w, z), "adam" or "sgd" (all parameters), "lstsq-adam"
    lr: float | None = None  # gradient learners' step size (None: the learner's default)
    ridge: float = 1e-3  # lstsq: relative Tikhonov weight
    switch_after: int = 10_000  # lstsq-adam: movements fitted by least squares before Adam takes over
    n_basis: int = 64  # K Gaussian units per context field
    shared_context: bool = True  # one context field for every (i, j) instead of one per (i, j)
    width: float = 1.0  # initial σ relative to the centre spacing
    step_rad: float = 0.1  # babbling displacement per joint, uniform in ±step_rad
    seed: int = 0
    eval_points: int = 30  # evaluations after the start, evenly spaced in movements
    probe_size: int = 256  # configurations for the inverse-model error
    dtype: str = "float64"
    device: str = "cpu"
    urdf: str = str(DEFAULT_URDF)
    tips: tuple[str, ...] | None = None  # tip links (None: the Shadow fingertips the URDF has)
    base: str | None = None  # base link (None: the tips' deepest common ancestor; the root for one tip)
    start: dict[str, float] = field(default_factory=dict)  # start angles by joint name, degrees (others: default)
    checkpoint_every: int = 1  # checkpoint every this many evaluations (0: only at the end of the run)
    # URDF runs: evaluations run together, in one reaching loop, as blocks of this many (1: each at its own point).
    # Babbling does not read the evaluations, so only their timing changes (and the last bits of their errors, the
    # batched kernels' rounding: ~1e-14 mm in float64; in float32 a reach that ends ~3e-4 mm off can end up to ~5e-4
    # mm elsewhere); a checkpoint is written at the end of a block in which one was due.
    eval_batch: int = 16
    plant: str = "urdf"  # "urdf" (the kinematic hand of `urdf`), "mujoco" (the MJCF `model`), "user" (a plant file)
    model: str | None = None  # the MJCF or plant file of a "mujoco" or "user" plant
    hold_s: float = 0.3  # command plants: seconds each babbling command is held (servo lag, friction)
    # Babble a forward model Δx ≈ A(θ)Δu alongside G (controller "forward"); None: on command plants only.
    forward_model: bool | None = None
    after_s: float = 1.0  # command plants: seconds an evaluation's loop goes on after the movement
    # The evaluations' LimitAware plan around blocked joints: "project" or "replan" (None: "replan" for a URDF hand
    # of several fingers, "project", the paper's, otherwise).
    limit_method: str | None = None
    # The forward model that plan uses: "map" (G's own, G⁺) or "forward" (the babbled forward model, solved at every
    # evaluation; needs forward_model, which it turns on when None). None: "forward" for a URDF hand of several
    # fingers, "map" otherwise.
    limit_model: str | None = None
    # K of the forward model's context field (None: n_basis if forward_model is True or the model is a position
    # model, else 16: a displacement model babbled only to plan with)
    forward_basis: int | None = None
    # The forward model's relative Tikhonov weight (None: ridge, G's; a position model's POSITION_RIDGE). The ridge
    # is relative to the normal equations' mean diagonal, which grows with the data, so its bias does not shrink
    # with more movements: 1e-4 takes LEAP's displacement model's thumb open loop from 0.57 to 0.35 mm, at a cost
    # from random starts (docs/hands.md, "The forward model's ridge")
    forward_ridge: float | None = None
    # What the forward model learns (FORWARD_KINDS): "displacement", Δx ≈ A(θ)Δθ from each movement, or
    # "position", the fingertip where it is, x ≈ P(θ), with A = ∂P/∂θ (URDF plants: it needs the joints as the
    # commands). None: "position" on a URDF plant, "displacement" on a command plant (and in every config saved
    # before this field existed).
    forward_kind: str | None = None
    # Command plants: babble, alongside G, a model of where each fingertip is over the sensed joints, x ≈ P(θ)
    # (a PositionModel of n_basis units), for reaching without vision (reach_plant(..., internal_model=P)); it is
    # measured at the end of the run. None: on for a command plant (off in configs saved before this field). A URDF
    # run's forward model is such a model already, so True is refused there.
    position_model: bool | None = None
    # The basis of the position model x ≈ P(θ) (a URDF run's forward model, a command plant's position model):
    # "gaussian", a PositionModel of forward_basis units (the network of equations (3)-(4)), or "fourier", a
    # FourierPositionModel of every product of (1, cos hθ_m, sin hθ_m), h ≤ fourier_order, over the joints: exact
    # for a chain of revolute joints, (2·fourier_order + 1)^n features a finger (docs/hands.md, "The position
    # model's basis"). None: "fourier" on a URDF hand without mimic joints (a mimic turning with its driver needs
    # higher harmonics, which the Gaussian units do without) unless forward_basis asks for Gaussian units, and on a
    # command plant whose sensed joints are all hinges (a MuJoCo model's); else "gaussian" (a user's plant).
    # Configs saved before these fields: "gaussian".
    position_basis: str | None = None
    fourier_order: int = 1

    def resolved(self, n_fingers: int, *, mimic: bool = False, revolute: bool = False) -> BabbleConfig:
        """This config with the defaults that depend on the plant filled in (``n_fingers``: the tips trained;
        ``mimic``: whether some finger's chain has a mimic joint; ``revolute``: whether a command plant's sensed
        joints are all revolute)."""
        hand = self.plant == "urdf" and n_fingers > 1
        method = self.limit_method or ("replan" if hand else "project")
        model = self.limit_model or ("forward" if hand and self.forward_model is not False else "map")
        kind = self.forward_kind or ("position" if self.plant == "urdf" else "displacement")
        # the Fourier basis where it is exact: a URDF hand's position model without mimic joints (and without K
        # Gaussian units asked for), a command plant's whose sensed joints are all revolute
        exact = ((self.plant == "urdf" and kind == "position" and not mimic and self.forward_basis is None)
                 or (self.plant != "urdf" and revolute))
        position_basis = self.position_basis or ("fourier" if exact else "gaussian")
        basis = self.forward_basis
        fourier = self.plant == "urdf" and kind == "position" and position_basis == "fourier"  # no Gaussian units
        if basis is None and not fourier and (self.forward_model or model == "forward"):
            # a position model of n_basis units is cheaper to babble than a displacement model of 16
            basis = self.n_basis if self.forward_model or kind == "position" else FORWARD_PLAN_BASIS
        forward_ridge = self.forward_ridge
        if forward_ridge is None:
            forward_ridge = POSITION_RIDGE[self.dtype] if kind == "position" else self.ridge
        position = self.position_model if self.position_model is not None else self.plant != "urdf"
        return replace(self, limit_method=method, limit_model=model, forward_basis=basis, forward_ridge=forward_ridge,
                       forward_kind=kind, position_model=position, position_basis=position_basis)

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first field that is out of range."""
        for name in ("movements", "batch", "n_basis", "eval_points", "probe_size", "eval_batch"):
            check_int(name, getattr(self, name))
        check_int("seed", self.seed, minimum=0)
        if self.seed >= 2**63:
            raise ValueError(f"seed: expected an integer below 2**63, got {self.seed!r}")
        check_int("checkpoint_every", self.checkpoint_every, minimum=0)
        check_int("switch_after", self.switch_after, minimum=0)
        if self.forward_basis is not None:
            check_int("forward_basis", self.forward_basis)
        if self.forward_model is not None and not isinstance(self.forward_model, bool):
            raise ValueError(f"forward_model: expected True, False or None, got {self.forward_model!r}")
        if self.position_model is not None and not isinstance(self.position_model, bool):
            raise ValueError(f"position_model: expected True, False or None, got {self.position_model!r}")
        if self.position_model and self.plant == "urdf":
            raise ValueError("position_model: a URDF run's forward model is a position model already (forward_kind "
                             "'position'); position_model is for command plants")
        check_bool("shared_context", self.shared_context)
        if self.position_basis is not None and self.position_basis not in POSITION_BASES:
            raise ValueError(f"position_basis: expected one of {', '.join(POSITION_BASES)}, "
                             f"got {self.position_basis!r}")
        check_int("fourier_order", self.fourier_order)
        if (self.position_basis == "fourier" and self.plant == "urdf" and self.forward_kind != "displacement"
                and self.forward_basis is not None):
            raise ValueError("forward_basis: the Fourier position model has no Gaussian units; drop forward_basis or "
                             "use position_basis 'gaussian'")
        if self.position_basis == "fourier" and (
                (self.plant == "urdf" and self.forward_kind == "displacement")
                or (self.plant != "urdf" and self.position_model is False)):
            raise ValueError("position_basis: 'fourier' is the basis of a position model, and this run babbles none "
                             "(a URDF run's needs forward_kind 'position', a command plant's position_model)")
        for name in ("urdf", "device"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ValueError(f"{name}: expected a non-empty string, got {getattr(self, name)!r}")
        if self.tips is not None and (not isinstance(self.tips, (tuple, list)) or not self.tips
                                      or not all(isinstance(t, str) and t for t in self.tips)):
            raise ValueError(f"tips: expected a list of link names or None, got {self.tips!r}")
        if self.base is not None and (not isinstance(self.base, str) or not self.base):
            raise ValueError(f"base: expected a link name or None, got {self.base!r}")
        if not isinstance(self.start, dict) or not all(
                isinstance(k, str) and isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                for k, v in self.start.items()):
            raise ValueError(f"start: expected {{joint name: finite degrees}}, got {self.start!r}")
        if self.limit_method is not None:
            ReachSettings(limit_method=self.limit_method)  # its check: one of cortex_ik.limits.METHODS
        if self.limit_model is not None and self.limit_model not in LIMIT_MODELS:
            raise ValueError(f"limit_model: expected one of {', '.join(LIMIT_MODELS)}, got {self.limit_model!r}")
        if self.limit_model == "forward" and self.forward_model is False:
            raise ValueError("limit_model: 'forward' plans with the babbled forward model, but forward_model is False")
        if self.plant not in ("urdf", "mujoco", "user"):
            raise ValueError(f"plant: expected 'urdf', 'mujoco' or 'user', got {self.plant!r}")
        if self.forward_kind is not None and self.forward_kind not in FORWARD_KINDS:
            raise ValueError(f"forward_kind: expected one of {', '.join(FORWARD_KINDS)}, got {self.forward_kind!r}")
        if self.forward_kind == "position" and self.plant != "urdf":
            raise ValueError(f"forward_kind: 'position' models the fingertip over the joints it commands, which a "
                             f"{self.plant} plant's commands are not; use 'displacement'")
        if self.plant != "urdf" and (not isinstance(self.model, str) or not self.model):
            raise ValueError(f"model: a {self.plant} plant needs its file, got {self.model!r}")
        check_positive("hold_s", self.hold_s)
        check_positive("after_s", self.after_s, allow_zero=True)
        if self.learner not in LEARNERS:
            raise ValueError(f"learner: expected one of {', '.join(LEARNERS)}, got {self.learner!r}")
        optional = tuple(name for name in ("lr", "forward_ridge") if getattr(self, name) is not None)
        for name in ("ridge", "width", "step_rad") + optional:
            check_positive(name, getattr(self, name))
        if not isinstance(self.dtype, str) or self.dtype not in _DTYPES:
            raise ValueError(f"dtype: expected one of {', '.join(_DTYPES)}, got {self.dtype!r}")
        try:
            dev = torch.device(self.device)
        except (RuntimeError, TypeError) as exc:
            raise ValueError(f"device: {self.device!r} is not a torch device") from exc
        if dev.type == "cuda" and not torch.cuda.is_available():
            raise ValueError(f"device: {self.device!r} asked for, but CUDA is not available here")

    @property
    def torch_dtype(self) -> torch.dtype:
        return _DTYPES[self.dtype]

    @classmethod
    def from_dict(cls, data: dict) -> BabbleConfig:
        """A validated config from :func:`dataclasses.asdict` output (e.g. a checkpoint's ``config``).

        A version-1 config's single ``tip`` becomes ``tips``.

        Raises:
            ValueError: unknown or invalid fields.
        """
        if not isinstance(data, dict):
            raise ValueError(f"config: expected a dict, got {type(data).__name__}")
        data = dict(data)
        if "tip" in data:  # checkpoint format 1: one finger
            data["tips"] = [data.pop("tip")]
        known = {f for f in cls.__dataclass_fields__}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"config: unknown field(s) {', '.join(map(str, unknown))}")
        if isinstance(data.get("tips"), list):
            data["tips"] = tuple(data["tips"])
        data = {**SAVED_BEFORE_LIMIT_PLAN, **data}
        data.setdefault("forward_ridge", data.get("ridge", cls.ridge))  # saved before it existed: G's ridge
        data.setdefault("forward_kind", "displacement")
        data.setdefault("position_model", False)  # saved before it existed: no position model was babbled
        data.setdefault("eval_batch", 1)  # saved before it existed: each evaluation at its own point
        data.setdefault("position_basis", "gaussian")  # saved before it existed: the Gaussian units
        cfg = cls(**data)
        cfg.validate()
        return cfg


def available_cores() -> int:
    """The CPU cores this process may run on (the default of ``--solver-threads``)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def solver_threads(requested: int | None) -> int:
    """The scripts' ``--solver-threads``: ``requested`` (a positive integer), or every core if None."""
    n = available_cores() if requested is None else requested
    check_int("--solver-threads", n)
    return n


class DivergenceError(RuntimeError):
    """Training produced a non-finite loss or parameter; the run stopped before saving anything from it.

    Attributes:
        movements: babbling movements when it was detected.
    """

    def __init__(self, message: str, movements: int):
        super().__init__(message)
        self.movements = movements


class Evaluator:
    """Each finger's centre-out targets and the inverse-model probe, for a hand (a finger is a one-tip hand).

    Args:
        hand: the plant.
        q0: (F, W) start posture, rad (default :func:`cortex_ik.protocol.default_start`).
        probe_size: number of probe configurations per finger (a Sobol sample of the finger's joint box shrunk
            by 10% of each range at both ends, away from the limits where J loses rank).
        settings: the reaching loop's parameters (:class:`cortex_ik.reach.ReachSettings`; default its defaults).

    Attributes:
        targets: (18, F, 3) every finger's 18 targets (:func:`cortex_ik.protocol.finger_targets`), metres.
        planes: (F lists of 18) their labels: the paper's planes, or ``"posture"``.
    """

    def __init__(self, hand: Hand, *, q0=None, probe_size: int = 256, settings=None):
        self.hand = hand
        self.settings = settings or ReachSettings()
        dtype, device = hand.lower.dtype, hand.lower.device
        self.q0 = protocol.default_start(hand) if q0 is None else q0  # (F, W)
        per_finger = [protocol.finger_targets(f, self.q0[i, : f.n_joints]) for i, f in enumerate(hand.fingers)]
        self.targets = torch.stack([t for t, _ in per_finger], dim=1)  # (18, F, 3)
        self.planes = [p for _, p in per_finger]
        self.probe = torch.zeros(probe_size, hand.n_fingers, hand.width, dtype=dtype, device=device)  # (P, F, W)
        for i, f in enumerate(hand.fingers):
            lo, hi = f.lower, f.upper
            margin = 0.1 * (hi - lo)
            u = torch.quasirandom.SobolEngine(f.n_joints, scramble=True, seed=12345).draw(probe_size, dtype=dtype)
            self.probe[:, i, : f.n_joints] = lo + margin + u.to(device) * (hi - lo - 2 * margin)
        self.probe_jacobian = hand.jacobian(self.probe)  # (P, F, 3, W)
        # What J G should be: I, or for a finger of fewer than 3 joints the projection J J⁺ onto its range.
        eye = torch.eye(3, dtype=dtype, device=device).expand(probe_size, hand.n_fingers, 3, 3).clone()
        for i, f in enumerate(hand.fingers):
            if f.n_joints < 3:
                jac = self.probe_jacobian[:, i]
                eye[:, i] = jac @ torch.linalg.pinv(jac)
        self.probe_target = eye  # (P, F, 3, 3)

    @torch.no_grad()
    def inverse_errors(self, net: DirectNet, controller=None) -> torch.Tensor:
        """(F,) per finger, the mean over the probe set of ‖J(θ)G(θ) − I‖_F (0 for a perfect inverse; a finger
        of fewer than three joints is measured against J J⁺, the identity on the directions it can move). G is the
        network's, or ``controller``'s (e.g. a learned forward model's damped inverse)."""
        jg = self.probe_jacobian @ (net(self.probe) if controller is None else controller(self.probe))  # (P, F, 3, 3)
        return (jg - self.probe_target).norm(dim=(-2, -1)).mean(0)

    @torch.no_grad()
    def blind_errors(self, controller, model) -> torch.Tensor:
        """(18, F) the closed-loop reach errors without vision, mm: the loop sees each fingertip where the position
        model ``model`` puts it at the joint angles (``reach(..., internal_model=model)``, by
        :func:`~cortex_ik.reach.blind_errors`), the error is the true fingertip's."""
        return blind_errors(self.hand, controller, self.targets, self.q0, settings=self.settings,
                            internal_model=model).cpu()

    def inverse_error(self, net: DirectNet) -> float:
        """The mean of :meth:`inverse_errors` over the fingers."""
        return float(self.inverse_errors(net).mean())

    @torch.no_grad()
    def __call__(self, net: DirectNet, controller=None) -> dict:
        """Closed-loop and open-loop reach errors (mm, (18, F)) and the inverse-model errors, all fingers at once
        (of the network's :class:`DirectController`, or of ``controller``)."""
        ctrl = controller or DirectController(net)
        closed, open_ = reach_errors(self.hand, ctrl, self.targets, self.q0, settings=self.settings)
        inv = self.inverse_errors(net, controller).cpu()
        return {
            "reach_error_mm": closed.cpu(),
            "open_loop_error_mm": open_.cpu(),
            "inverse_error": float(inv.mean()),
            "inverse_error_fingers": inv,
        }

    @torch.no_grad()
    def evaluate_many(self, nets, forward_nets=None) -> list[dict]:
        """What ``self(net, DirectController(net, forward_net))`` gives, for several networks at once: their hands
        side by side in one reaching loop (:meth:`~cortex_ik.hand.Hand.repeated`,
        :func:`~cortex_ik.direct.stack_networks`), each as alone to the batched kernels' rounding (~1e-14 mm in
        float64; up to ~5e-4 mm in float32, where a converged reach ends ~3e-4 mm off; a reach that does not converge
        amplifies it, :func:`~cortex_ik.reach.reach_errors`), the loop's per-step cost
        paid once. A training run's evaluations do not steer its babbling, so it evaluates the networks of several
        evaluation points together (``BabbleConfig.eval_batch``).

        Args:
            nets: E hand networks of this evaluator's hand.
            forward_nets: None, or E forward models, one per network (the limit plan's, ``limit_model="forward"``).

        Returns:
            E records, as :meth:`__call__` returns them.
        """
        nets = list(nets)
        copies = len(nets)
        forward_nets = None if forward_nets is None else list(forward_nets)  # once: an iterator is read only once
        if forward_nets is not None and len(forward_nets) != copies:
            raise ValueError(f"forward_nets: expected {copies} models, one per network, got {len(forward_nets)}")
        ctrl = DirectController(stack_networks(nets), None if forward_nets is None else stack_networks(forward_nets))
        return self.evaluate_copies(ctrl, copies)

    @torch.no_grad()
    def evaluate_copies(self, controller, copies: int) -> list[dict]:
        """What :meth:`__call__` gives for ``copies`` controllers at once: ``controller`` steers this hand repeated
        ``copies`` times along the finger axis (:meth:`~cortex_ik.hand.Hand.repeated`; copy c's finger i is finger
        c·F + i), e.g. a :class:`~cortex_ik.reach.DirectController` of stacked networks; one record per copy."""
        n_f = self.hand.n_fingers
        hand = self._repeated(copies)
        closed, open_ = reach_errors(hand, controller, self.targets.repeat(1, copies, 1), self.q0.repeat(copies, 1),
                                     settings=self.settings)
        jg = self.probe_jacobian.repeat(1, copies, 1, 1) @ controller(self.probe.repeat(1, copies, 1))
        inv = (jg - self.probe_target.repeat(1, copies, 1, 1)).norm(dim=(-2, -1)).mean(0).cpu()  # (E·F,)
        closed, open_ = closed.cpu(), open_.cpu()
        out = []
        for c in range(copies):
            part = slice(c * n_f, (c + 1) * n_f)
            out.append({"reach_error_mm": closed[:, part].clone(), "open_loop_error_mm": open_[:, part].clone(),
                        "inverse_error": float(inv[part].mean()), "inverse_error_fingers": inv[part].clone()})
        return out

    def _repeated(self, copies: int) -> Hand:
        """:attr:`hand` ``copies`` times over (kept for the last count asked)."""
        cached = getattr(self, "_repeated_hand", None)
        if cached is None or cached[0] != copies:
            cached = self._repeated_hand = (copies, self.hand.repeated(copies))
        return cached[1]


class PlantEvaluator:
    """Each finger's 18 targets in a command plant, measured from sensing alone (closed loop, 1 s on, open loop).

    The evaluation plant (18 instances) is brought to rest at the start commands and its state captured, so every
    evaluation starts from the same state. Targets: the paper's construction around each finger's *sensed* start
    fingertip for the Shadow fingers (:data:`cortex_ik.protocol.PAPER_TARGET_TIPS`); for any other finger, the
    sensed fingertips of 18 seeded command offsets (±0.3 of each command, clipped; held 1.5 s), reachable by
    construction. No model is asked for anything; the sensed fingertips are the simulator's ground truth.

    Args:
        plant: the trainer's :class:`~cortex_ik.plant.Plant` (its batch does not matter).
        settings: the loop's parameters. after_s: seconds the closed loop goes on after the movement.
    """

    def __init__(self, plant, *, settings=None, after_s: float = 1.0):
        self.plant = plant.with_batch(18)
        self.settings = settings or ReachSettings()
        self.after_s = float(after_s)
        self.plant.reset()
        self.start_state = self.plant.get_state()
        _, x0 = self.plant.sense()  # (18, F, 3)
        self.x0 = x0[0]
        targets, planes = [], []
        posture = self._posture_targets()  # (18, F, 3)
        for i, tip in enumerate(self.plant.tips):
            if tip in protocol.PAPER_TARGET_TIPS:
                targets.append(protocol.targets(self.x0[i]))
                planes.append(protocol.target_planes())
            else:
                targets.append(posture[:, i])
                planes.append(["posture"] * 18)
        self.targets = torch.stack(targets, dim=1)  # (18, F, 3)
        self.planes = planes
        self.plant.set_state(self.start_state)

    def _posture_targets(self) -> torch.Tensor:
        gen = torch.Generator().manual_seed(protocol.POSTURE_SEED)
        start = self.plant.start
        u = torch.rand(18, *start.shape, generator=gen, dtype=torch.float64).to(start)
        c = self.plant.clamp(start + (2.0 * u - 1.0) * protocol.POSTURE_SPREAD_RAD)
        self.plant.set_state(self.start_state)
        self.plant.apply(c * self.plant.command_mask, 1.5)
        return self.plant.sense()[1]

    @torch.no_grad()
    def __call__(self, net: DirectNet, controller=None) -> dict:
        """Closed-loop (at the end and ``after_s`` later) and open-loop errors, mm (18, F); no inverse error."""
        from cortex_ik.plant_reach import reach_plant

        ctrl = controller or DirectController(net)
        closed = reach_plant(self.plant, ctrl, self.targets, settings=self.settings, start_state=self.start_state,
                             after_s=self.after_s)
        open_ = reach_plant(self.plant, ctrl, self.targets, settings=self.settings, start_state=self.start_state,
                            open_loop=True)
        f = self.plant.n_fingers
        return {
            "reach_error_mm": closed.error_mm.cpu(),
            "reach_error_after_mm": (closed.error_after_mm if closed.error_after_mm is not None
                                     else closed.error_mm).cpu(),
            "open_loop_error_mm": open_.error_mm.cpu(),
            "inverse_error": float("nan"),  # needs the true Jacobian of commands, which a plant does not have
            "inverse_error_fingers": torch.full((f,), float("nan")),
        }

    @torch.no_grad()
    def blind_errors(self, controller, model) -> torch.Tensor:
        """(18, F) the closed-loop errors without vision, mm, ``after_s`` after the movement: the loop sees each
        fingertip where the position model ``model`` puts it at the sensed joints
        (``reach_plant(..., internal_model=model)``); the errors are the sensed fingertips'."""
        from cortex_ik.plant_reach import reach_plant

        result = reach_plant(self.plant, controller, self.targets, settings=self.settings,
                             start_state=self.start_state, after_s=self.after_s, internal_model=model)
        return (result.error_after_mm if result.error_after_mm is not None else result.error_mm).cpu()


def phase_summary(history: list[dict], total_movements: int, key: str = "reach_error_mm",
                  finger: int | None = None) -> dict:
    """Early/middle/late mean ± SD of a per-target error over the evaluation points in each third.

    Args:
        history: evaluation records with ``movements`` and ``key`` ((T, F) errors per target and finger).
        total_movements: the run's length; thirds are (0, M/3], (M/3, 2M/3], (2M/3, M]. The evaluation
            before any babbling (movements = 0) belongs to no phase.
        key: the record's error.
        finger: one finger's column (default: pool every finger).

    Returns:
        ``{"early"|"middle"|"late": {"mean_mm", "sd_mm", "n"}}`` pooling targets × evaluation points.
    """
    out = {}
    bounds = {"early": (0, total_movements / 3), "middle": (total_movements / 3, 2 * total_movements / 3),
              "late": (2 * total_movements / 3, total_movements)}
    for phase, (a, b) in bounds.items():
        vals = [rec[key] if finger is None else torch.as_tensor(rec[key])[..., finger]
                for rec in history if a < rec["movements"] <= b]
        if vals:
            v = torch.cat([torch.as_tensor(x).reshape(-1) for x in vals]).double()
            sd = float(v.std(unbiased=False)) if v.numel() > 1 else 0.0
            out[phase] = {"mean_mm": float(v.mean()), "sd_mm": sd, "n": int(v.numel())}
        else:
            out[phase] = {"mean_mm": float("nan"), "sd_mm": float("nan"), "n": 0}
    return out


def _final_of(rec: dict, prefix: str, finger: int) -> dict:
    """One finger's final numbers of a controller measured at the end of a run (``<prefix>_reach_error_mm``, ...)."""
    err, ol = rec[f"{prefix}_reach_error_mm"][..., finger], rec[f"{prefix}_open_loop_error_mm"][..., finger]
    out = {"reach_error_mm_mean": float(err.mean()), "reach_error_mm_max": float(err.max()),
           "open_loop_error_mm_mean": float(ol.mean()),
           "inverse_error": float(rec[f"{prefix}_inverse_error_fingers"][finger])}
    if f"{prefix}_blind_error_mm" in rec:
        blind = rec[f"{prefix}_blind_error_mm"][..., finger]
        out.update(blind_error_mm_mean=float(blind.mean()), blind_error_mm_max=float(blind.max()))
    return out


@dataclass
class Trainer:
    """One babbling run: build everything from a config, then :meth:`run` it.

    Attributes:
        config: the run's :class:`BabbleConfig`.
        finger, net, babbler, learner: the pieces it trains.
        history: evaluation records ``{"movements", "loss", "reach_error_mm", "open_loop_error_mm",
            "inverse_error"}`` in order. ``loss`` is the babbling loss (mean ‖G(θ)Δx − θ^R‖², rad²) of the
            minibatch babbling draws next, under the network the record evaluates (:meth:`_next_loss`); on a
            command plant, whose movements cannot be rehearsed, that of the point's last minibatch under the
            network before it (NaN at the start).
        time_spent: ``{"babbling_s", "learning_s", "evaluation_s"}``, the seconds this process has spent on each
            (wall-clock; not saved, so a resumed run counts from its resumption).
    """

    config: BabbleConfig
    history: list = field(default_factory=list)

    def __post_init__(self):
        cfg = self.config
        if not isinstance(cfg, BabbleConfig):
            raise ValueError(f"config: expected a BabbleConfig, got {type(cfg).__name__}")
        cfg.validate()
        self.solver_threads: int | None = None  # the learners' and evaluation blocks' threads (set_solver_threads)
        # Seconds this process spent babbling (the plant's movements), learning (the learners' updates and solves)
        # and evaluating (the reaching loops and the end's measures); wall-clock, so never in a checkpoint.
        self.time_spent = {"babbling_s": 0.0, "learning_s": 0.0, "evaluation_s": 0.0}
        device, dtype = torch.device(cfg.device), cfg.torch_dtype
        self.generator = torch.Generator(device=device).manual_seed(cfg.seed)
        if cfg.plant != "urdf":
            self._init_plant(device, dtype)
            return
        model = RobotModel(Path(cfg.urdf))
        self.hand = Hand(model.path, cfg.tips, base=cfg.base, model=model, device=device, dtype=dtype)
        self.config = cfg = cfg.resolved(self.hand.n_fingers, mimic=self.hand.has_mimics)
        self.q0 = protocol.start_from_names(self.hand, cfg.start, name="start")  # (F, W)
        self.plant = None
        self.forward_net = self.forward_learner = None
        self.position_net = self.position_learner = None  # a URDF run's forward model is its position model
        self.response_learner = self.posture_memory = None  # a command plant's: how its sensed joints follow its
        # commands, and a sample of its babbled postures
        self.net = DirectNet(self.hand.lower, self.hand.upper, joint_mask=self.hand.joint_mask, n_basis=cfg.n_basis,
                             shared_context=cfg.shared_context, width=cfg.width,
                             generator=self.generator, device=device, dtype=dtype)
        self.babbler = Babbler(self.hand, cfg.batch, step_rad=cfg.step_rad, generator=self.generator)
        self.learner = self._make_learner()
        if cfg.forward_model or cfg.limit_model == "forward":
            self._init_forward(self.hand.lower, self.hand.upper, self.hand.joint_mask, self.hand.width, device, dtype)
        self.evaluator = Evaluator(self.hand, q0=self.q0, probe_size=cfg.probe_size,
                                   settings=ReachSettings(limit_method=cfg.limit_method))
        self._init_schedule()

    def _make_learner(self):
        """The config's learner for :attr:`net`."""
        cfg = self.config
        kwargs = {"lstsq": {"ridge": cfg.ridge}, "lstsq-adam": {"ridge": cfg.ridge, "switch_after": cfg.switch_after}}
        return make_learner(cfg.learner, self.net, lr=cfg.lr, **kwargs.get(cfg.learner, {}))

    def _init_schedule(self) -> None:
        m, p = self.config.movements, self.config.eval_points
        self.schedule = sorted({max(1, round(k * m / p)) for k in range(1, p + 1)})
        self.last_loss = float("nan")

    def _init_forward(self, lower, upper, mask, n_commands: int, device, dtype) -> None:
        """A forward model A(θ) (3 outputs, ``n_commands`` inputs) and its least-squares learner, with its own
        generator, so that babbling and G are the same with or without it."""
        cfg = self.config
        self.forward_net = forward_model_net(cfg.forward_kind, lower, upper, n_space=n_commands, joint_mask=mask,
                                             n_basis=cfg.forward_basis or cfg.n_basis, width=cfg.width,
                                             generator=torch.Generator().manual_seed(cfg.seed + 1), device=device,
                                             dtype=dtype, basis=cfg.position_basis, order=cfg.fourier_order)
        self.forward_learner = LeastSquaresLearner(self.forward_net, ridge=cfg.forward_ridge)

    def _init_plant(self, device, dtype) -> None:
        """A command plant's run: the plant, a network from sensed joints to commands, its babbler and evaluator."""
        from cortex_ik.babbling import PlantBabbler
        from cortex_ik.plant import make_plant
        from cortex_ik.plant_reach import JointResponseLearner, PostureMemory

        cfg = self.config
        self.plant = make_plant(cfg.plant, cfg.model, cfg.batch, tips=cfg.tips, base=cfg.base, start=cfg.start,
                                dtype=dtype, device=device)
        # a command plant keeps the paper's plan (or what was asked)
        self.config = cfg = cfg.resolved(1, revolute=self.plant.proprio_revolute)
        self.hand = self.plant
        self.forward_net = self.forward_learner = None
        self.position_net = self.position_learner = None
        if self.plant.proprio_lower is None:  # a user plant that gives no joint ranges: sense them
            self.plant.survey_proprio(generator=self.generator, hold_s=0.6)
        self.q0 = self.plant.start  # (F, U) start commands
        self.net = DirectNet(self.plant.proprio_lower, self.plant.proprio_upper, joint_mask=self.plant.proprio_mask,
                             output_mask=self.plant.command_mask, n_basis=cfg.n_basis,
                             shared_context=cfg.shared_context, width=cfg.width, generator=self.generator,
                             device=device, dtype=dtype)
        self.babbler = PlantBabbler(self.plant, step=cfg.step_rad, hold_s=cfg.hold_s, generator=self.generator)
        # θ ≈ S u + b over every babbling movement's held command and the joints sensed after it: the joint response
        # the position controller carries the position model onto the commands through (no sensing of its own)
        self.response_learner = JointResponseLearner(self.plant.command_mask, self.plant.proprio_mask)
        # and a uniform sample of those movements (held commands, sensed joints and fingertips), with a generator of
        # its own: the memory the corrective submovements of reach_plant start from, without sensing one
        self.posture_memory = PostureMemory(self.plant.command_mask, self.plant.proprio_mask, seed=cfg.seed + 3)
        self.learner = self._make_learner()
        if cfg.forward_model is not False:
            self._init_forward(self.plant.proprio_lower, self.plant.proprio_upper, self.plant.proprio_mask,
                               self.plant.command_mask.shape[-1], device, dtype)
        if cfg.position_model:  # where the fingertips are over the sensed joints, with its own generator
            self.position_net = position_model_net(
                cfg.position_basis, self.plant.proprio_lower, self.plant.proprio_upper,
                joint_mask=self.plant.proprio_mask, order=cfg.fourier_order, n_basis=cfg.n_basis, width=cfg.width,
                generator=torch.Generator().manual_seed(cfg.seed + 2), device=device, dtype=dtype)
            self.position_learner = LeastSquaresLearner(self.position_net, ridge=POSITION_RIDGE[cfg.dtype])
        self.evaluator = PlantEvaluator(self.plant, after_s=cfg.after_s)
        self._init_schedule()

    def controller(self) -> DirectController:
        """The evaluations' controller: :attr:`net`'s :class:`DirectController`; with ``limit_model="forward"`` its
        limit-aware plan uses the babbled forward model (solved into it now)."""
        if self.config.limit_model != "forward":
            return DirectController(self.net)
        self.forward_learner.sync()
        return DirectController(self.net, self.forward_net)

    def set_solver_threads(self, threads: int | None) -> None:
        """Torch intra-op threads for the least-squares learners' large products and factorisations (None: torch's
        setting), whatever the rest of the run uses (see :class:`~cortex_ik.babbling.LeastSquaresLearner`)."""
        if threads is not None:
            check_int("threads", threads)
        for learner in (self.learner, getattr(self.learner, "least_squares", None), self.forward_learner,
                        self.position_learner):
            if isinstance(learner, LeastSquaresLearner):
                learner.threads = threads
        self.solver_threads = threads  # and for a block of evaluations (config.eval_batch), as large a batch

    @property
    def finger(self):
        """The finger of a one-finger run (its :class:`~cortex_ik.kinematics.Finger`)."""
        if self.hand.n_fingers != 1:
            raise ValueError(f"finger: this run trains {self.hand.n_fingers} fingers; use trainer.hand")
        return self.hand.fingers[0]

    @classmethod
    def from_checkpoint(cls, ckpt: dict) -> Trainer:
        """Rebuild a run from a checkpoint dict (:func:`cortex_ik.checkpoint.load_checkpoint`) to resume it.

        The config is the checkpoint's; its URDF must still hash to the checkpoint's ``urdf_hash``.

        Raises:
            ValueError: the checkpoint lacks resume state, its config is invalid, or the URDF changed.
        """
        try:
            cfg = BabbleConfig.from_dict(dict(ckpt["config"]))
        except TypeError as exc:
            raise ValueError(f"checkpoint: config does not fit BabbleConfig ({exc})") from exc
        trainer = cls(cfg)
        trainer.load_state_dict(ckpt)
        return trainer

    #: Keys of :meth:`state_dict` that resuming needs.
    RESUME_KEYS = ("net", "learner", "babbler", "generator", "history", "last_loss", "movements")

    def state_dict(self) -> dict:
        """Everything the rest of the run depends on (tensors stay on their device; the caller copies)."""
        return {
            "config": asdict(self.config),
            "net": self.net.state_dict(),
            "learner": self.learner.state_dict(),
            "babbler": self.babbler.state_dict(),
            "babbler_x": self.babbler.x,
            "generator": self.generator.get_state(),
            "torch_rng_state": torch.get_rng_state(),
            "history": self.history,
            "last_loss": self.last_loss,
            "movements": self.movements,
            **({"forward_net": self.forward_net.state_dict(), "forward_learner": self.forward_learner.state_dict()}
               if self.forward_net is not None else {}),
            **({"position_net": self.position_net.state_dict(),
                "position_learner": self.position_learner.state_dict()} if self.position_net is not None else {}),
            **({"joint_response": self.response_learner.state_dict(),
                "posture_memory": self.posture_memory.state_dict()} if self.response_learner is not None else {}),
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` output (e.g. a loaded checkpoint) into this trainer.

        Raises:
            ValueError: a key is missing or a tensor does not fit this trainer's config or URDF.
        """
        missing = [k for k in self.RESUME_KEYS if k not in state]
        if missing and "resume" in state and set(missing) <= {"learner", "babbler", "generator"}:
            why = ("it was saved without its resume state" if not state["resume"] else
                   "its resume state is not loaded: load it with load_checkpoint(path, resume_state=True)")
            raise ValueError(f"checkpoint: cannot resume, {why}")
        if missing:
            raise ValueError(f"checkpoint: cannot resume, it lacks {', '.join(missing)}")
        if self.plant is None and "urdf_hash" in state and state["urdf_hash"] != self.hand.urdf_hash:
            raise ValueError(
                f"urdf: {self.config.urdf!r} (sha256 {self.hand.urdf_hash[:12]}…) is not the URDF this "
                f"checkpoint was trained on (sha256 {str(state['urdf_hash'])[:12]}…)"
            )
        if self.plant is not None:
            from cortex_ik.plant import check_plant_record

            check_plant_record(state.get("plant") or {}, self.plant, self.config.model)
        dev = self.net.w.device
        try:
            self.net.load_state_dict(state["net"])
            self.learner.load_state_dict(state["learner"])
            self.babbler.load_state_dict({k: v.to(dev) if isinstance(v, torch.Tensor) else v
                                          for k, v in state["babbler"].items()})
            if "babbler_x" in state:  # the exact perceived positions, not a recomputation
                self.babbler.x = state["babbler_x"].to(self.babbler.q)
            if self.forward_net is not None:
                if "forward_net" not in state:
                    raise KeyError("forward_net (a run without its forward model cannot resume with one)")
                self.forward_net.load_state_dict(state["forward_net"])
                self.forward_learner.load_state_dict(state["forward_learner"])
            if self.position_net is not None:
                if "position_net" not in state:
                    raise KeyError("position_net (a run without its position model cannot resume with one)")
                self.position_net.load_state_dict(state["position_net"])
                self.position_learner.load_state_dict(state["position_learner"])
            if self.response_learner is not None and "joint_response" in state:  # a run saved before it was babbled
                # (2026-12-24) fits S from the movements after the resumption (none: it is sensed when needed)
                self.response_learner.load_state_dict(state["joint_response"])
            if self.response_learner is not None and "posture_memory" in state:  # likewise (2026-12-24): a run saved
                # before it samples its memory from the movements after the resumption
                self.posture_memory.load_state_dict(state["posture_memory"])
            self.generator.set_state(state["generator"])
        except (RuntimeError, KeyError, TypeError, AttributeError) as exc:
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
            raise ValueError(f"checkpoint: its training state does not fit this run ({first})") from exc
        if "torch_rng_state" in state:
            torch.set_rng_state(state["torch_rng_state"])
        self.history = list(state["history"])
        self.last_loss = float(state["last_loss"])
        if int(state["movements"]) != self.movements:
            raise ValueError(
                f"checkpoint: inconsistent, {state['movements']} movements recorded, {self.movements} in the babbler"
            )
        for name, p in self.net.named_parameters():
            if not bool(torch.isfinite(p).all()):
                raise ValueError(f"checkpoint: network parameter {name} holds NaN/inf; it cannot be resumed")

    @property
    def movements(self) -> int:
        """Babbling movements so far."""
        return self.babbler.movements

    @contextlib.contextmanager
    def _timed(self, key: str):
        """Add the wall-clock time of the block to :attr:`time_spent` [key] (on a GPU, kernels still queued count
        where they are waited for)."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.time_spent[key] += time.perf_counter() - start

    def step(self, *, solve: bool = True) -> torch.Tensor:
        """One babbling cycle of every finger and one learner update; the loss (detached scalar).

        ``solve=False`` lets a least-squares learner only accumulate this minibatch (see
        :meth:`cortex_ik.babbling.LeastSquaresLearner.step`); :meth:`run` solves at every evaluation (on a command plant
        also at the step before it).
        """
        with self._timed("babbling_s"):
            q, dq, dx = self.babbler.cycle()
        with self._timed("learning_s"):
            loss = self.learner.step(q, dq, dx, solve=solve)
            if isinstance(self.forward_net, POSITION_MODELS):  # where the fingertip is seen: x ≈ P(θ) after the move
                q_seen, x_seen = self.babbler.q, self.babbler.x
                self.forward_learner.step(q_seen, x_seen, torch.ones_like(x_seen[..., :1]), solve=False)
            elif self.forward_learner is not None:  # the same movements, the other way round: Δx ≈ A(θ)Δu
                self.forward_learner.step(q, dx, dq, solve=False)
            if self.position_learner is not None:  # a command plant: the fingertips seen at the sensed joints
                self.position_learner.step(self.babbler.q, self.babbler.x, torch.ones_like(self.babbler.x[..., :1]),
                                           solve=False)
            if self.response_learner is not None:  # and the joints sensed at the command held
                self.response_learner.step(self.babbler.c, self.babbler.q)
                self.posture_memory.step(self.babbler.c, self.babbler.q, self.babbler.x)
        if not bool(torch.isfinite(loss)):  # the divergence guard: one scalar check per update
            raise DivergenceError(
                f"training diverged: the babbling loss is {float(loss)} after {self.movements} movements",
                self.movements,
            )
        return loss

    def check_parameters(self) -> None:
        """Raise :class:`DivergenceError` if any network parameter is NaN or inf."""
        bad = [name for name, p in self.net.named_parameters() if not bool(torch.isfinite(p).all())]
        if bad:
            raise DivergenceError(
                f"training diverged: parameter(s) {', '.join(bad)} hold NaN/inf after {self.movements} movements",
                self.movements,
            )

    def evaluate(self) -> dict:
        """Evaluate now and append the record to :attr:`history`.

        Raises:
            DivergenceError: a parameter is not finite (checked here, once per evaluation).
        """
        with self._timed("learning_s"):
            self.learner.sync()
            controller = self.controller()  # (solving the forward model the limit plan uses, if it does)
        self.check_parameters()
        with self._timed("evaluation_s"):
            rec = {"movements": self.movements, "loss": self.last_loss, **self.evaluator(self.net, controller)}
            self._measure_at_end(rec)
        self.history.append(rec)
        return rec

    def _measure_at_end(self, rec: dict) -> None:
        """Add to the record of the run's last evaluation what is measured only there (the forward model's
        inverse, G corrected by it, the loops without vision); nothing before the last movement."""
        cfg = self.config
        # measured unless it is a displacement model babbled only to plan with (a hand's 16 units with
        # forward_kind="displacement"): what --forward-model asks for, a command plant's, a hand's position model
        measured = cfg.forward_model or (cfg.forward_model is None
                                         and (cfg.plant != "urdf" or cfg.forward_kind == "position"))
        if self.forward_learner is not None and measured and self.movements >= cfg.movements:
            from cortex_ik.controllers import CorrectedController, ForwardModelController

            self.forward_learner.sync()  # the forward model is measured once, at the end of the run: its damped
            # inverse, and G corrected by it (the learned correction stage)
            inverse = ForwardModelController(self.forward_net)
            keys = ("reach_error_mm", "open_loop_error_mm", "reach_error_after_mm", "inverse_error_fingers")
            if self.plant is None:
                # both in one loop, side by side: A's damped inverse is G + A⁺(I − AG) with G = 0, exactly
                zero = copy.deepcopy(self.net)
                with torch.no_grad():
                    zero.w.zero_()
                    zero.z.zero_()
                both = CorrectedController(stack_networks([zero, self.net]),
                                           stack_networks([self.forward_net, self.forward_net]))
                results = zip(("forward", "corrected"), self.evaluator.evaluate_copies(both, 2), strict=True)
            else:
                results = ((prefix, self.evaluator(None, controller=ctrl)) for prefix, ctrl in
                           (("forward", inverse), ("corrected", CorrectedController(self.net, self.forward_net))))
            for prefix, res in results:
                rec.update({f"{prefix}_{k}": res[k] for k in keys if k in res})
            if isinstance(self.forward_net, POSITION_MODELS):  # and without vision: the loop closed on P alone (not
                # for the corrected map too, whose loop ends at P's own error as A's inverse's does: eval/starts.py)
                rec["forward_blind_error_mm"] = self.evaluator.blind_errors(inverse, self.forward_net)
        if self.position_learner is not None and self.movements >= cfg.movements:
            self.position_learner.sync()  # measured once, at the end: G's loop without vision, closed on P
            rec["blind_error_mm"] = self.evaluator.blind_errors(self.controller(), self.position_net)
            if self.response_learner is not None and self.response_learner.count:  # and P carried onto the
                # commands (eval/reach.py's default)
                from cortex_ik.plant_reach import position_controller

                ctrl = position_controller(self.plant, self.position_net, self.response_learner.solve())
                res = self.evaluator(None, controller=ctrl)
                keys = ("reach_error_mm", "open_loop_error_mm", "reach_error_after_mm", "inverse_error_fingers")
                rec.update({f"position_{k}": res[k] for k in keys if k in res})

    def _snapshot(self) -> dict:
        """What an evaluation now reads, kept for a later block (:meth:`_evaluate_block`): the movements, the loss
        and copies of the network and of the forward model the limit plan uses (solved now, as :meth:`evaluate`
        solves them)."""
        with self._timed("learning_s"):
            self.learner.sync()
            if self.config.limit_model == "forward":
                self.forward_learner.sync()
        self.check_parameters()
        forward = copy.deepcopy(self.forward_net) if self.config.limit_model == "forward" else None
        return {"movements": self.movements, "loss": self.last_loss, "net": copy.deepcopy(self.net),
                "forward": forward}

    def _evaluate_block(self, snapshots: list[dict], on_eval, on_checkpoint) -> None:
        """Evaluate the snapshots of a block in one loop (:meth:`Evaluator.evaluate_many`), append their records in
        order (the last one with :meth:`_measure_at_end`, taken now, at its point), report each, and checkpoint
        once if one was due in the block."""
        forward = None if snapshots[0]["forward"] is None else [s["forward"] for s in snapshots]
        with self._timed("evaluation_s"), intra_op_threads(self.solver_threads):
            results = self.evaluator.evaluate_many([s["net"] for s in snapshots], forward)
        every, due = self.config.checkpoint_every, False
        for i, (snap, res) in enumerate(zip(snapshots, results, strict=True)):
            rec = {"movements": snap["movements"], "loss": snap["loss"], **res}
            if i == len(snapshots) - 1:
                with self._timed("evaluation_s"):
                    self._measure_at_end(rec)
            self.history.append(rec)
            if on_eval:
                on_eval(rec)
            due = due or (every > 0 and (len(self.history) - 1) % every == 0)
        if on_checkpoint and due:
            on_checkpoint(self)

    def run(self, *, on_eval=None, on_step=None, on_checkpoint=None) -> dict:
        """Babble until ``config.movements``, evaluating at the start and at each scheduled point.

        A trainer restored with :meth:`from_checkpoint` continues from its checkpoint: the schedule, the
        history and the last loss carry on as if it had never stopped.

        A URDF run evaluates in blocks of ``config.eval_batch`` points (counted from the start's): at each point it
        keeps a copy of what the evaluation reads, and at a block's last point (or the run's) it evaluates them all
        in one reaching loop, several times cheaper than one loop each, since babbling never reads an evaluation.
        The records then arrive a block at a time, in order, so an ``on_eval`` that reads the trainer (its network,
        its forward model) sees it as at the block's last point; ``eval_batch=1`` calls it at each point.

        Args:
            on_eval: called with each evaluation record.
            on_step: called with (movements, loss tensor) after every update (e.g. a progress bar).
            on_checkpoint: called with the trainer after an evaluation, every ``config.checkpoint_every``
                evaluations (counting the one at the start; never if 0), when its state is consistent and
                finite: the place to save a checkpoint. In blocks, once at the end of a block in which one was due.

        Returns:
            :meth:`summary`.

        Raises:
            DivergenceError: a non-finite loss or parameter (nothing after the last checkpoint is saved).
        """
        block = self.config.eval_batch if self.plant is None else 1  # a command plant's evaluator runs one at a time
        snapshots: list[dict] = []

        def at_point():
            if block == 1:
                self._evaluate_and_report(on_eval, on_checkpoint)
                return
            snapshots.append(self._snapshot())
            # blocks are counted from the start's evaluation, so a resumed run has the uninterrupted run's blocks
            if (len(self.history) + len(snapshots)) % block == 0 or self.movements >= self.config.movements:
                self._evaluate_block(snapshots, on_eval, on_checkpoint)
                snapshots.clear()

        rehearse = self.plant is None  # a kinematic babbler's next minibatch can be drawn ahead (_next_loss)
        if not self.history:
            if rehearse:
                self.last_loss = self._next_loss()
            at_point()
        pending = [m for m in self.schedule if m > self.movements]
        batch = self.config.batch
        while self.movements < self.config.movements:
            # The network is read at an evaluation (and, on a command plant, by the loss of the step before it):
            # solve only for those.
            after = self.movements + batch
            solve = bool(pending) and (after >= pending[0] or (not rehearse and after + batch >= pending[0]))
            loss = self.step(solve=solve)
            if on_step:
                on_step(self.movements, loss)
            if pending and self.movements >= pending[0]:
                while pending and self.movements >= pending[0]:
                    pending.pop(0)
                self.last_loss = self._next_loss() if rehearse else float(loss)
                at_point()
        return self.summary()

    def _next_loss(self) -> float:
        """The babbling loss of the minibatch babbling draws next, under the network as it is now, the one an
        evaluation here reads: what the next :meth:`step` returns, bit for bit, computed without moving the
        babbler or its generator (:meth:`~cortex_ik.babbling.Babbler.peek`; a URDF run's record's ``loss``; so the
        network needs no solve before the step that reaches an evaluation point, only at it)."""
        with self._timed("babbling_s"):
            batch = self.babbler.peek()
        with self._timed("learning_s"):
            self.learner.sync()
            return float(self.learner.loss(*batch))

    def _evaluate_and_report(self, on_eval, on_checkpoint) -> None:
        rec = self.evaluate()
        if on_eval:
            on_eval(rec)
        every = self.config.checkpoint_every
        if on_checkpoint and every > 0 and (len(self.history) - 1) % every == 0:
            on_checkpoint(self)

    def summary(self) -> dict:
        """Final metrics: the phase tables (pooled and per finger), the last evaluation and the config (JSON-ready)."""
        last = self.history[-1]
        m = self.config.movements
        fingers = {}
        for i, tip in enumerate(self.hand.tips):
            err, ol = last["reach_error_mm"][..., i], last["open_loop_error_mm"][..., i]
            fingers[tip] = {
                "joints": list(self.hand.finger_joint_names[i] if self.plant is None
                               else self.plant.finger_command_names[i]),
                "phases": phase_summary(self.history, m, finger=i),
                "open_loop_phases": phase_summary(self.history, m, "open_loop_error_mm", finger=i),
                "final": {"reach_error_mm_mean": float(err.mean()), "reach_error_mm_max": float(err.max()),
                          "reached": int((err <= REACHED_TOL_MM).sum()), "targets": int(err.numel()),
                          "open_loop_error_mm_mean": float(ol.mean()),
                          "inverse_error": float(last["inverse_error_fingers"][i])},
            }
            if "blind_error_mm" in last:
                fb = last["blind_error_mm"][..., i]
                fingers[tip]["final"].update(blind_error_mm_mean=float(fb.mean()), blind_error_mm_max=float(fb.max()))
            if "reach_error_after_mm" in last:
                after = last["reach_error_after_mm"][..., i]
                fingers[tip]["final"].update(reach_error_after_mm_mean=float(after.mean()),
                                             reach_error_after_mm_max=float(after.max()),
                                             within_0_1_mm=int((err <= 0.1).sum()))
            for prefix in ("forward", "corrected", "position"):  # the forward model's inverse, G corrected by it,
                # and a command plant's position model carried onto the commands
                if f"{prefix}_reach_error_mm" in last:
                    fingers[tip]["final"][prefix] = _final_of(last, prefix, i)
        return {
            "plant": self.config.plant,
            "phases": phase_summary(self.history, m),
            "open_loop_phases": phase_summary(self.history, m, "open_loop_error_mm"),
            "fingers": fingers,
            "final": {
                "movements": last["movements"],
                "reach_error_mm_mean": float(last["reach_error_mm"].mean()),
                "reach_error_mm_max": float(last["reach_error_mm"].max()),
                "open_loop_error_mm_mean": float(last["open_loop_error_mm"].mean()),
                "inverse_error": last["inverse_error"],
                "babbling_loss": last["loss"],
            },
            "paper_phases": {k: {"mean_mm": m, "sd_mm": s} for k, (m, s) in PAPER_PHASES_MM.items()},
            "config": asdict(self.config),
        }

