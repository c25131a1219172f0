"""GO-gated reaching: the DIRECT controller and its like-for-like baselines.

The spatial difference vector (target − fingertip, the visual signal) is mapped to a joint rotation
by a controller's matrix G(θ) and gated by a GO signal that rises from zero (VITE,
Bullock & Grossberg 1988):

    g(t) = g0 · t² / (β + t²)                                            (GO signal)
    dθ  = g(t) · G(θ) (x_T − x(θ)) · dt,   θ clamped to the joint limits  (closed loop)

Where joints rest on a limit and the plan pushes them further out, the step is re-planned over the joints
that can still move (:class:`cortex_ik.limits.LimitAware`, on by default for every controller alike).
The loop's parameters live in one :class:`ReachSettings`, shared with :class:`cortex_ik.ik.DirectIK`'s movement
mode, which runs the same :func:`rollout`.

Time is simulated seconds. The same loop takes the learned DIRECT map, the Moore–Penrose
pseudoinverse J⁺ of the forward-kinematics Jacobian, or damped least squares
Jᵀ(JJᵀ + λ²I)⁻¹, so every comparison is like for like. In *open loop* the spatial direction is
planned once at the start, d = x_T − x(0), and executed without visual feedback:
dθ = G(θ) · d · ṡ(t) dt with ṡ = g / ∫g, so a perfect inverse map lands exactly on the target and
the end error measures the map itself. *Without vision* (``reach(..., internal_model=P)``) the loop closes on a
learned model of where the fingertip is, P(θ), read at the joint angles the finger senses (proprioception): it
plans, settles and corrects on P alone, and the error is where the fingertip truly ends.

The plant is a :class:`~cortex_ik.kinematics.Finger` ((B, n) postures, (B, 3) targets) or a
:class:`~cortex_ik.hand.Hand` ((B, F, W) padded postures, (B, F, 3) targets: every finger reaches its own target
at once); the loop is the same, written on the trailing axes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import torch

from cortex_ik._validate import (
    NonFiniteError,
    as_float_tensor,
    check_bool,
    check_finite,
    check_int,
    check_last_dim,
    check_positive,
)
from cortex_ik.controllers import DLS_DAMPING_M, DirectController, DLSController, PinvController, command_gain
from cortex_ik.limits import METHODS as LIMIT_METHODS
from cortex_ik.limits import LimitAware

__all__ = [
    "ReachResult",
    "ReachSettings",
    "go_signal",
    "reach",
    "reach_errors",
    "blind_errors",
    "rollout",
    "DirectController",
    "PinvController",
    "DLSController",
    "DLS_DAMPING_M",
    "REACHED_TOL_MM",
    "GO_GAIN",
    "GO_RISE",
    "POSTURE_MEMORY",
    "SUBMOVEMENT_MARGIN",
    "SUBMOVEMENT_SETTLE",
    "SUBMOVEMENT_DURATION",
    "DEFAULT_SUBMOVEMENTS",
    "posture_memory",
]

#: A target counts as reached when the final fingertip error is within this many millimetres.
REACHED_TOL_MM = 0.1
#: GO-signal gain g0, 1/s, and rise constant β, s². Chosen by measurement (18 centre-out reaches, learned
#: map): speed peaks at 0.41–0.43 of the movement time (a bell, not the 0.33 of a fast-rising GO), every
#: profile single-peaked, movements settle in 0.66–0.77 s, errors ≤ 0.001 mm.
GO_GAIN = 40.0
GO_RISE = 0.2
#: Postures per finger in the posture memory corrective submovements start from (:func:`posture_memory`).
POSTURE_MEMORY = 2048
_MEMORY_SEED = 2011
#: The widening of the second half of the corrective submovements' memory (:func:`posture_memory`): about a quarter of
#: each joint's values on a limit. A target that needs two joints on their limits (the workspace's edges) is then
#: reached from a remembered posture already on them, where from inside the box the loop stopped on the same limits
#: millimetres away (Allegro and LEAP index fingers, eval/starts.py's random start 3).
SUBMOVEMENT_MARGIN = 0.15
#: A corrective submovement's closed loop is a careful one: it settles only once the fingertip moves this share of
#: ``settle_speed`` (0.1: ten times slower) and may last this many times ``max_duration``. Where the map's gain is small
#: the loop crawls, and the plain loop's settle speed stops it short: LEAP's and Allegro's index fingers 0.0103 and
#: 0.0100 mm from a target with the forward model (eval/starts.py, random start 3), LEAP's G up to 0.54 mm (random
#: start 0), all reached this way.
SUBMOVEMENT_SETTLE = 0.1
SUBMOVEMENT_DURATION = 3.0
#: Corrective submovements a closed-loop reach without perturbations makes by default (``reach(...,
#: submovements=None)``). One movement is a local method: from a start far from the target a straight line runs into
#: limits and stops, tens of millimetres off, with the exact pseudoinverse as with the learned maps (76–100 % of
#: eval/starts.py's hidden targets within 0.01 mm on the four hands); up to 4 submovements bring the forward model and
#: the corrected map to 99.5–100 %. A finger that reached its target makes none, so its movement is the one of a
#: single-movement reach, bit for bit. The paper's scripts pass 0: their figures are of one movement.
DEFAULT_SUBMOVEMENTS = 4
_NEAREST_CHUNK = 256  # targets per nearest-neighbour search (a (F, chunk, M) distance matrix)


def go_signal(t: torch.Tensor | float, *, g0: float = GO_GAIN, beta: float = GO_RISE):
    """VITE's GO signal g(t) = g0·t²/(β + t²), in 1/s; t in seconds. β = 0 is a step, g = g0 from t = 0 on."""
    if beta == 0:
        return torch.full_like(t, g0) if isinstance(t, torch.Tensor) else g0
    return g0 * t * t / (beta + t * t)


@dataclass(frozen=True)
class ReachSettings:
    """The reaching loop's parameters, one place for :func:`reach`, :class:`~cortex_ik.ik.DirectIK` and the scripts."""

    dt: float = 0.005  # integration step, s
    max_duration: float = 3.0  # the longest closed-loop movement, s (most settle within 0.8 s)
    min_duration: float = 0.3  # a closed-loop movement cannot settle before this, s (the GO signal starts at 0)
    open_loop_duration: float = 1.5  # the exact duration of an open-loop movement, s
    g0: float = GO_GAIN  # GO signal gain, 1/s
    beta: float = GO_RISE  # GO signal rise constant, s² (0: a step, on from the start, as tracking uses)
    settle_speed: float = 1e-5  # a finger has settled once its fingertip moves slower than this, m/s
    tol_mm: float = REACHED_TOL_MM  # the reached tolerance on the final error, mm
    limit_aware: bool = True  # plan around joints blocked at a limit (cortex_ik.limits.LimitAware)
    limit_method: str = "project"  # how LimitAware plans around them: "project" or "replan" (cortex_ik.limits)
    # damp a learned forward model's inverse and the re-plans less for slow commands (controllers.command_damping);
    # False: their fixed λ, as before 2026-12-22
    scale_damping: bool = True

    def __post_init__(self):
        for name in ("dt", "max_duration", "open_loop_duration", "g0", "settle_speed", "tol_mm"):
            check_positive(name, getattr(self, name))
        for name in ("min_duration", "beta"):
            check_positive(name, getattr(self, name), allow_zero=True)
        check_bool("limit_aware", self.limit_aware)
        check_bool("scale_damping", self.scale_damping)
        if self.limit_method not in LIMIT_METHODS:
            raise ValueError(f"limit_method: expected one of {', '.join(LIMIT_METHODS)}, "
                             f"got {self.limit_method!r}")

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    def with_options(self, **options) -> ReachSettings:
        """A copy with some fields replaced (validated); unknown names are a ``ValueError``."""
        unknown = sorted(set(options) - set(self.names()))
        if unknown:
            raise ValueError(f"{unknown[0]}: not a reaching option (expected one of {', '.join(self.names())})")
        return replace(self, **options) if options else self

    def n_steps(self, open_loop: bool = False) -> int:
        """Integration steps of the longest closed-loop movement (or of an open-loop one)."""
        return max(1, round((self.open_loop_duration if open_loop else self.max_duration) / self.dt))


@dataclass
class ReachResult:
    """Trajectories and outcome of a batch of reaches.

    ``*C`` below is the plant's chain shape: () for a finger, (F,) for a hand (one reach per finger and item).

    Attributes:
        t: (T,) times, s (t[0] = 0 is the start).
        q: (T, B, *C, n) joint angles, rad; a finger that settled early holds its final posture.
        x: (T, B, *C, 3) fingertip positions, metres.
        target: (B, *C, 3) targets, metres (the last target of a schedule).
        error_mm: (B, *C) final fingertip–target distance, mm.
        reached: (B, *C) bool, ``error_mm <= tol_mm``.
        steps: (B, *C) integration steps until the finger settled (or the maximum).
        peak_joint_speed: (B, *C) largest absolute joint angular velocity over the movement, rad/s.
        submovements: (B, *C) corrective submovements each finger made (``reach(..., submovements=N)``; 0 if none).
    """

    t: torch.Tensor
    q: torch.Tensor
    x: torch.Tensor
    target: torch.Tensor
    error_mm: torch.Tensor
    reached: torch.Tensor
    steps: torch.Tensor
    peak_joint_speed: torch.Tensor
    submovements: torch.Tensor | None = None

    @property
    def final_q(self) -> torch.Tensor:
        """(B, *C, n) final joint angles, rad."""
        return self.q[-1]

    @property
    def final_x(self) -> torch.Tensor:
        """(B, *C, 3) final fingertip positions, metres."""
        return self.x[-1]


def _controller_error(controller) -> ValueError:
    name = getattr(controller, "name", type(controller).__name__)
    return ValueError(f"controller: {name!r} produced NaN/inf joint rotations (a network with non-finite weights?)")


def _check_loop_args(plant, controller) -> None:
    """A :func:`reach`-style call's plant and controller, or a ``ValueError`` naming the wrong one."""
    if not (hasattr(plant, "fk") and hasattr(plant, "chain_shape")):
        raise ValueError(f"finger: expected a Finger or Hand, got {type(plant).__name__}")
    if not callable(controller):
        raise ValueError(f"controller: expected a callable q -> G(q), got {type(controller).__name__}")


class _SeenPlant:
    """The plant as the loop sees it through a learned position model P(θ) (``reach(..., internal_model=P)``): its
    joints and limits, and the fingertip where P puts it at the sensed joint angles. The loop's only use of a
    plant is these (``fk``/``_fk``, ``clamp``, the limits and shapes), so every plan, settle and correction runs on P.
    """

    def __init__(self, plant, model):
        self.plant, self.model = plant, model
        self.lower, self.upper = plant.lower, plant.upper
        self.chain_shape, self.width = tuple(plant.chain_shape), plant.width

    def clamp(self, q: torch.Tensor) -> torch.Tensor:
        return self.plant.clamp(q)

    def fk(self, q) -> torch.Tensor:
        return self.model.position(q)

    def _fk(self, q: torch.Tensor) -> torch.Tensor:
        return self.model.position(q)


def _check_internal_model(plant, model) -> None:
    """``reach``'s ``internal_model``: a :class:`~cortex_ik.direct.PositionModel` of this plant's fingers, or a
    ``ValueError`` naming what is wrong."""
    _check_position_model(model, (*plant.chain_shape, plant.width), "(fingers, joints)", plant.lower.dtype,
                          device=plant.lower.device,
                          kind="(a learned x ≈ P(θ), e.g. a babbled run's forward model of --forward-kind position)")


def _check_position_model(model, want: tuple, joints: str, dtype: torch.dtype, *, device=None, joint_mask=None,
                          kind: str = "(a learned x ≈ P(θ))") -> None:
    """A loop's ``internal_model``: a :class:`~cortex_ik.direct.PositionModel` of ``want`` = (fingers, joints) (and
    of ``joint_mask``'s real joints, if given) in ``dtype`` (and on ``device``, if given); else a one-line
    ``ValueError`` (``joints`` names the plant's joints in it). :func:`reach` and
    :func:`cortex_ik.plant_reach.reach_plant` check theirs with it."""
    from cortex_ik.direct import POSITION_MODELS

    if not isinstance(model, POSITION_MODELS):
        raise ValueError(f"internal_model: expected a PositionModel {kind}, got {type(model).__name__}")
    got = (*model.chain_shape, model.n_joints)
    if tuple(got) != tuple(want) or (joint_mask is not None and not torch.equal(
            model.joint_mask.to(joint_mask.device), joint_mask)):
        raise ValueError(f"internal_model: expected a model of this plant's {joints} {tuple(want)}, got one of "
                         f"{tuple(got)}")
    if model.w.dtype != dtype or (device is not None and model.w.device != device):
        want_on = dtype if device is None else f"{dtype}, {device}"
        got_on = model.w.dtype if device is None else f"{model.w.dtype}, {model.w.device}"
        raise ValueError(f"internal_model: expected the plant's dtype{'' if device is None else ' and device'} "
                         f"({want_on}), got {got_on}")


def _check_controller_output(gain, q: torch.Tensor) -> None:
    want = (*q.shape, 3)
    if not isinstance(gain, torch.Tensor) or tuple(gain.shape) != want:
        got = tuple(gain.shape) if isinstance(gain, torch.Tensor) else type(gain).__name__
        raise ValueError(f"controller: expected a {want} matrix G(q) for a {tuple(q.shape)} q, got {got}")


def check_targets(plant, target, q0, *, dtype=None, device=None) -> tuple[torch.Tensor, torch.Tensor, bool]:
    """Validate and broadcast a batch of targets and start postures for ``plant``.

    Args:
        plant: a Finger or a Hand.
        target: (B, *C, 3) or (*C, 3) targets, metres.
        q0: (B, *C, n) or (*C, n) start postures, rad, or None (the protocol's default start).

    Returns:
        ``target`` (B, *C, 3), ``q0`` (B, *C, n) clamped to the limits, and whether the target had no batch axis.

    Raises:
        ValueError: a wrong shape or a non-finite value (one host sync each, once per call).
    """
    from cortex_ik.protocol import default_start  # protocol is data; it imports nothing of the loop

    dtype = dtype or plant.lower.dtype
    device = device or plant.lower.device
    item = tuple(plant.chain_shape)
    target = as_float_tensor("target", target).to(dtype=dtype, device=device)
    check_last_dim("target", target, 3, "fingertip targets, metres")
    if target.ndim not in (len(item) + 1, len(item) + 2) or tuple(target.shape[-1 - len(item):-1]) != item:
        want = ", ".join(map(str, (*item, 3)))
        raise ValueError(f"target: expected shape (B, {want}) or ({want}), got {tuple(target.shape)}")
    single = target.ndim == len(item) + 1
    target = target.reshape(-1, *item, 3)
    batch, n = target.shape[0], plant.width
    if q0 is None:
        q0 = default_start(plant)
    q0 = as_float_tensor("q0", q0).to(dtype=dtype, device=device)
    check_last_dim("q0", q0, n, "start joint angles, rad")
    ok = (q0.ndim == len(item) + 1 or (q0.ndim == len(item) + 2 and q0.shape[0] in (1, batch)))
    if not ok or tuple(q0.shape[-1 - len(item):-1]) != item:
        want = ", ".join(map(str, (*item, n)))
        raise ValueError(f"q0: expected shape ({want}) or ({batch}, {want}), got {tuple(q0.shape)}")
    if not torch.compiler.is_compiling():
        check_finite("target", target)
        check_finite("q0", q0)
    return target, plant.clamp(q0.expand(batch, *item, n)), single


def _planned_speed(settings: ReachSettings, like: torch.Tensor) -> torch.Tensor:
    """(T,) ṡ(t) = g(t) / ∫g of a movement planned once (``open_loop_duration`` long, dt steps): the GO signal
    normalised to integrate to 1, so a planned path of length 1 is covered exactly (open loop, joint-space moves)."""
    times = torch.arange(settings.n_steps(True), dtype=like.dtype, device=like.device) * settings.dt
    rate = go_signal(times, g0=settings.g0, beta=settings.beta)
    return rate / (rate.sum() * settings.dt)


def _rate_fn(plant, controller, settings: ReachSettings):
    """(q, command, lower, upper, open_items) → joint rate (..., n), through :class:`~cortex_ik.limits.LimitAware` if
    asked for. ``open_items``: None in a closed loop, True when every item moves open loop, else a bool mask of the
    open-loop items; a re-plan of an open-loop item is never slowed to the plain plan's speed (``keep_speed``)."""
    def keep(limited, open_items):
        if open_items is None:
            return None  # the wrapper's own keep_speed
        if open_items is True or not limited.keep_speed:
            return False
        return ~open_items

    own_rate = hasattr(controller, "rate") and not isinstance(controller, LimitAware)
    if own_rate:  # a rate of its own, which knows nothing of keep_speed
        return lambda q, command, lower, upper, open_items: controller.rate(q, command, lower=lower, upper=upper)
    if isinstance(controller, LimitAware) or settings.limit_aware:
        limited = controller if isinstance(controller, LimitAware) else LimitAware(
            controller, plant, method=settings.limit_method, scale_damping=settings.scale_damping)
        return lambda q, command, lower, upper, open_items: limited.rate(
            q, command, lower=lower, upper=upper, keep_speed=keep(limited, open_items))
    scale = settings.scale_damping  # a learned forward model's inverse damped for each command, as LimitAware does
    return lambda q, command, lower, upper, open_items: (
        command_gain(controller, q, command, scale_damping=scale) @ command[..., None])[..., 0]


def _sensing(perturbations, controller, x0: torch.Tensor, dt: float, *, lag_s=None, state=None):
    """The :class:`~cortex_ik.perturb.Vision` the perturbations' :meth:`~cortex_ik.perturb.Perturbation.sensing`
    hooks ask for, or None (vision reports the true fingertip, through the ``observe`` hooks only).

    ``lag_s``: a plant's servo time constant (scalar or (F,) per finger, seconds; command plants): the efference copy
    then predicts the fingertip through a first-order lag of the commands, as the servos deliver them.
    ``state``: the loop's :class:`~cortex_ik.perturb.LoopState`, passed to the ``observe`` hooks.
    """
    from cortex_ik.controllers import forward_model
    from cortex_ik.perturb import Vision

    asked = [getattr(p, "sensing", lambda: None)() for p in perturbations]
    asked = [s for s in asked if s is not None]
    if not asked:
        return None
    delay_steps = round(sum(s.latency_s for s in asked) / dt)
    noise_m = math.sqrt(sum(s.noise_mm**2 for s in asked)) / 1000.0
    seeds = [s.seed for s in asked if s.seed is not None]
    generator = torch.Generator().manual_seed(seeds[0]) if seeds else None

    if lag_s is None:
        def efference(q, dq):
            return (forward_model(controller, q) @ dq[..., None])[..., 0]
    else:
        alpha = 1.0 - torch.exp(-dt / torch.as_tensor(lag_s, dtype=x0.dtype, device=x0.device).clamp_min(1e-6))
        alpha = alpha.reshape(*alpha.shape, 1) if alpha.ndim else alpha  # (F, 1): per finger
        pending = {"du": None}  # commanded change the servos have not delivered yet

        def efference(q, dq):
            du = dq if pending["du"] is None else pending["du"] + dq
            delivered = alpha * du
            pending["du"] = du - delivered
            return (forward_model(controller, q) @ delivered[..., None])[..., 0]

    trust = any(not s.efference for s in asked)  # the plain loop: each sample as it comes
    distorting = [p for p in perturbations if hasattr(p, "observe")]
    return Vision(x0, delay_steps=delay_steps, noise_m=noise_m, generator=generator,
                  forward_model=None if trust else efference,
                  observe=(lambda x: _observe(distorting, state, x)) if distorting else None)


def _observe(perturbations, state, x: torch.Tensor) -> torch.Tensor:
    """What vision reports of the fingertip ``x`` (B, *C, 3): the perturbations' ``observe`` hooks in order."""
    for p in perturbations:
        x = p.observe(state, x)
    return x


def _difference(perturbations, state, error: torch.Tensor) -> torch.Tensor:
    """The difference vector the controller acts on (B, *C, 3): the perturbations' ``difference`` hooks in order."""
    for p in perturbations:
        error = p.difference(state, error)
    return error


def _joint_bounds(perturbations, state):
    """(lower, upper) (B, *C, n): the intersection of the perturbations' ``bounds`` at this step (kept in
    ``state``), or (None, None) while none constrains the joints (the plant's limits then apply as they are)."""
    lower = upper = None
    for p in perturbations:
        allowed = p.bounds(state)
        if allowed is not None:
            lower = allowed[0] if lower is None else torch.maximum(lower, allowed[0])
            upper = allowed[1] if upper is None else torch.minimum(upper, allowed[1])
    if lower is not None:
        state.lower, state.upper = lower, upper
    return lower, upper


def _vision(perturbations, controller, x0: torch.Tensor, dt: float, *, lag_s=None):
    """The plant loop's sensing (:func:`cortex_ik.plant_reach.reach_plant`): its :class:`~cortex_ik.perturb.Vision`
    (or None), and its perturbations' ``difference`` hooks as one matrix R, the loop turning the error e into e Rᵀ
    (None: the identity). The matrix is the hooks applied to the identity, exact for the linear ones that loop admits
    (:class:`~cortex_ik.perturb.Rotate`).
    """
    vision = _sensing(perturbations, controller, x0, dt, lag_s=lag_s)
    eye = torch.eye(3, dtype=x0.dtype, device=x0.device)
    turned = _difference([p for p in perturbations if hasattr(p, "difference")], None, eye)  # (3, 3) Rᵀ
    return vision, None if torch.equal(turned, eye) else turned.T


def rollout(plant, controller, target: torch.Tensor, q: torch.Tensor, settings: ReachSettings, *,
            open_loop: bool = False, record: bool = True, exit_check_every: int = 1, perturbations=()):
    """The GO-gated loop (the module docstring), on checked inputs; the one implementation of a reach.

    Args:
        plant: a Finger or Hand (with any plant change already applied, :func:`cortex_ik.perturb.apply_plant_changes`).
        controller: callable (B, *C, n) → (B, *C, n, 3), or an object with ``rate(q, command, lower=, upper=)``.
        target: (B, *C, 3) targets, metres. q: (B, *C, n) start postures inside the limits, rad.
        settings: the loop's parameters.
        open_loop: plan the direction once, no visual feedback; or a (B,) bool tensor, True for the items that
            move open loop while the others close the loop (one loop for both, each item exactly as alone: an
            open-loop item stops after its fixed duration, a closed-loop one when it settles).
        record: keep the trajectory (``reach``); off, only the final state is kept (``DirectIK``).
        exit_check_every: look every this many steps whether every finger has settled (one host sync; skipped
            under torch.compile, which then runs every step; settled fingers are frozen, so the answer is the same).
        perturbations: :class:`cortex_ik.perturb.Perturbation` objects: joint locks and kicks, imperfect vision,
            target schedules (none: the plain loop, bit for bit). The loop calls their hooks only (the order is in
            :class:`~cortex_ik.perturb.Perturbation`), so any subclass takes part without a change here.

    Returns:
        ``(qs, xs, steps, peak, targets)``: the lists of postures and fingertips (only the last if not ``record``),
        the steps until each finger settled, its peak joint speed (both detached), and the last target.
    """
    from cortex_ik.perturb import LoopState

    dt = settings.dt
    rate_of = _rate_fn(plant, controller, settings)
    perturbations = list(perturbations)
    state = vision = None
    lower = upper = None  # per-item joint bounds, once a perturbation constrains the joints (else the plant's)
    if perturbations:
        state = LoopState(q=q.clone(), x=None, lower=plant.lower.expand(q.shape).clone(),
                          upper=plant.upper.expand(q.shape).clone(), target=target, plant=plant, dt=dt)
        for p in perturbations:
            p.start(state)
        q, state.changed = state.q, False
    x = plant.fk(q)
    if state is not None:
        state.x = x
        vision = _sensing(perturbations, controller, x, dt, state=state)
    mixed = isinstance(open_loop, torch.Tensor)  # some items open loop, the others closed
    if mixed:
        open_items = open_loop.to(device=q.device, dtype=torch.bool).reshape(-1, *[1] * (q.ndim - 1))  # (B, 1..)
        n_open = settings.n_steps(True)
        n_steps = max(n_open, settings.n_steps(False))
    else:
        n_open = n_steps = settings.n_steps(open_loop)
    if mixed or open_loop:
        rate = _planned_speed(settings, q)  # ṡ(t), integrates to 1 over the movement
        direction = target - x  # (B, *C, 3)
    active = torch.ones_like(q[..., :1])  # (B, *C, 1): 1 while moving, 0 once settled
    steps = torch.zeros(q.shape[:-1], dtype=torch.long, device=q.device)
    peak = torch.zeros(q.shape[:-1], dtype=q.dtype, device=q.device)
    qs, xs = [q], [x]
    closing = mixed or not open_loop  # some item closes the loop: it settles, and the loop may end early
    check = exit_check_every > 0 and closing and not torch.compiler.is_compiling()
    # Without a trajectory or perturbations to keep, the items that have settled are set aside once they are half
    # the batch: the steps run on the rest (each item moves as in the full batch, to the kernels' rounding).
    shrink = check and not record and state is None and not torch.is_grad_enabled()
    if shrink:
        all_q, all_x, all_target = q.clone(), x.clone(), target
        all_steps, all_peak = steps.clone(), peak.clone()
        rows = torch.arange(q.shape[0], device=q.device)  # the full batch's index of each item still stepped
    for k in range(n_steps):
        t = k * dt
        if state is not None:
            state.k, state.t, state.q, state.x, state.target = k, t, q, x, target
            lower, upper = _joint_bounds(perturbations, state)
            for p in perturbations:
                p.event(state)
            if state.changed:  # a kick moved the finger
                q, state.changed = state.q, False
                x = plant._fk(q)
                if vision is not None:
                    vision.reset_truth(x)
            for p in perturbations:
                new = p.target(state)
                if new is not None:
                    target = new
        if not mixed and open_loop:
            command = direction * rate[k]  # (B, *C, 3), m/s along the planned line
        else:
            if state is None:
                error = target - x  # (B, *C, 3) the difference vector
            else:
                seen = _observe(perturbations, state, x) if vision is None else vision.estimate
                error = _difference(perturbations, state, target - seen)  # (B, *C, 3) as the controller sees it
            command = go_signal(t, g0=settings.g0, beta=settings.beta) * error
            if mixed:
                planned = direction * rate[k] if k < n_open else torch.zeros_like(direction)
                command = torch.where(open_items, planned, command)
        if k == 0:
            _check_controller_output(controller(q), q)
        # an open-loop item's re-plan around a limit keeps the planned speed (LimitAware's keep_speed off even if
        # the caller's wrapper asks for it): with nothing to see the shortfall, a slower movement just ends short
        dq = rate_of(q, command, lower, upper, open_items if mixed else (True if open_loop else None)) * dt
        q_step = q + dq * active
        q_next = plant.clamp(q_step) if lower is None else torch.maximum(torch.minimum(q_step, upper), lower)
        with torch.no_grad():
            peak = torch.maximum(peak, ((q_next - q).abs() / dt).amax(-1))
        x_next = plant._fk(q_next)
        if vision is not None:
            vision.update(q, q_next - q, x_next)
        steps = steps + active[..., 0].detach().to(torch.long)
        if closing and t + dt >= settings.min_duration:
            moving = (x_next - x).detach().norm(dim=-1, keepdim=True) / dt >= settings.settle_speed
            if mixed:  # an open-loop item does not settle: it moves for exactly its duration
                moving = moving | open_items
            active = active * moving.to(active.dtype)
        if mixed and k + 1 == n_open:
            active = active * (~open_items).to(active.dtype)
        q, x = q_next, x_next
        if record:
            qs.append(q)
            xs.append(x)
        if check and (k + 1) % exit_check_every == 0:
            if shrink:
                live = active.reshape(active.shape[0], -1).any(-1)  # (b,) items with a finger still moving
                n_live = int(live.sum())
                if n_live <= rows.numel() // 2:
                    all_q[rows], all_x[rows], all_steps[rows], all_peak[rows] = q, x, steps, peak
                    keep = live.nonzero()[:, 0]
                    rows, q, x, target, active = rows[keep], q[keep], x[keep], target[keep], active[keep]
                    steps, peak = steps[keep], peak[keep]
                    if mixed:  # (a loop all open never sets items aside: none of them settles)
                        open_items, direction = open_items[keep], direction[keep]
                if n_live == 0:
                    break
            elif not bool(active.any()):
                break
    if shrink:
        all_q[rows], all_x[rows], all_steps[rows], all_peak[rows] = q, x, steps, peak
        q, x, steps, peak, target = all_q, all_x, all_steps, all_peak, all_target
    if not record:
        qs, xs = [q], [x]
    return qs, xs, steps, peak, target


def posture_memory(plant, size: int = POSTURE_MEMORY, *, margin: float = 0.0,
                   seed: int = _MEMORY_SEED) -> tuple[torch.Tensor, torch.Tensor]:
    """A memory of postures and where they put the fingertips: (M, *C, n) postures spread over every finger's joint
    box (a scrambled Sobol sample, seeded, the same on every call) and their (M, *C, 3) fingertips, metres.

    Babbling visits postures like these and sees where the fingertip goes. :class:`cortex_ik.ik.DirectIK`'s
    restarts start from the default table. ``margin`` > 0 draws over the box widened by that fraction of each range
    at both ends and clamps to the limits, so a share 2·margin/(1 + 2·margin) of each joint's values lies on a limit
    (and some postures on two or more limits at once, the edges of the workspace): :func:`reach`'s corrective
    submovements remember both kinds (:data:`SUBMOVEMENT_MARGIN`).
    """
    check_int("size", size)
    check_positive("margin", margin, allow_zero=True)
    lower, upper = plant.lower, plant.upper
    with torch.no_grad():
        u = torch.quasirandom.SobolEngine(lower.numel(), scramble=True, seed=seed).draw(
            size, dtype=torch.float64).to(dtype=lower.dtype, device=lower.device)
        u = u.reshape(size, *lower.shape)
        if margin:
            postures = plant.clamp(lower - margin * (upper - lower) + (1 + 2 * margin) * (upper - lower) * u)
        else:
            postures = lower + (upper - lower) * u
        return postures, plant._fk(postures)


def _submovement_memory(plant) -> tuple[torch.Tensor, torch.Tensor]:
    """The postures corrective submovements start from: the default table and as many with joints on their limits."""
    inside = posture_memory(plant)
    edges = posture_memory(plant, margin=SUBMOVEMENT_MARGIN, seed=_MEMORY_SEED + 1)
    return torch.cat([inside[0], edges[0]]), torch.cat([inside[1], edges[1]])


def _nearest_postures(memory, target: torch.Tensor, k: int) -> torch.Tensor:
    """(k, b, *C, n): for each finger of each (b, *C, 3) target, the ``k`` remembered postures whose fingertips lie
    nearest it, nearest first."""
    postures, tips = memory
    m, item = postures.shape[0], target.shape[1:-1]
    n_f = math.prod(item)
    postures, tips = postures.reshape(m, n_f, -1), tips.reshape(m, n_f, 3).transpose(0, 1)  # (M, F, n), (F, M, 3)
    t = target.reshape(-1, n_f, 3).transpose(0, 1)  # (F, b, 3)
    index = torch.cat([torch.cdist(t[:, i:i + _NEAREST_CHUNK], tips).topk(min(k, m), dim=-1, largest=False).indices
                       for i in range(0, t.shape[1], _NEAREST_CHUNK)], dim=1).permute(2, 1, 0)  # (k, b, F)
    return postures[index, torch.arange(n_f, device=postures.device)].reshape(index.shape[0], *target.shape[:-1], -1)


def _posture_move(q_from: torch.Tensor, q_to: torch.Tensor, settings: ReachSettings) -> torch.Tensor:
    """(T, *q.shape) the postures of a GO-gated movement in joint space from ``q_from`` to ``q_to`` (VITE's own,
    joint-space form), planned as an open-loop one: θ(t) = θ₀ + (θ₁ − θ₀) s(t), s = ∫ṡ, so the speed is bell-shaped
    and every posture lies on the segment (inside the joint box, which is convex); the last is ``q_to`` exactly."""
    s = torch.cumsum(_planned_speed(settings, q_from), 0) * settings.dt  # (T,) s(t_k), rising to 1
    path = q_from + (q_to - q_from) * s.reshape(-1, *[1] * q_from.ndim)
    path[-1] = q_to
    return path


def _corrective(plant, controller, target, q, steps, peak, settings: ReachSettings, submovements: int,
                qs: list, xs: list):
    """Up to ``submovements`` corrective submovements of each finger the movement left farther than ``tol_mm`` from
    its target (:func:`reach`); returns the final ``(q, steps, peak, made)``, appending the trajectory to qs, xs
    (``q``: the movement's last posture, ``xs[-1]`` its fingertips)."""
    x = xs[-1]
    made = torch.zeros_like(steps)
    seeds = None
    careful = replace(settings, settle_speed=settings.settle_speed * SUBMOVEMENT_SETTLE,
                      max_duration=settings.max_duration * SUBMOVEMENT_DURATION)

    def move(fingers: torch.Tensor, goal: torch.Tensor, close: bool) -> None:
        """The fingers ``fingers`` (B, *C) move in joint space to ``goal`` (B, *C, n), GO-gated, and with ``close``
        then close the loop carefully from there; the others hold still, bit for bit."""
        nonlocal q, x, steps, peak, made
        rows = fingers.reshape(fingers.shape[0], -1).any(-1).nonzero()[:, 0]
        m = fingers[rows][..., None]  # (b, *C, 1)
        start, goal = q[rows], torch.where(m, goal[rows], q[rows])
        path = _posture_move(start, goal, settings)  # (T, b, *C, n)
        path_x = plant._fk(path.reshape(-1, *path.shape[2:])).reshape(*path.shape[:-1], 3)  # one batched call
        moved = torch.cat([start[None], path])
        move_peak = (moved[1:] - moved[:-1]).abs().amax(-1).amax(0) / settings.dt  # (b, *C)
        frames_q, frames_x, sub_steps, sub_peak = [*path], [*path_x], 0, move_peak
        if close:
            sub_q, sub_x, sub_steps, sub_peak, _ = rollout(plant, controller, target[rows], goal, careful)
            frames_q, frames_x = frames_q + sub_q[1:], frames_x + sub_x[1:]
        for frame_q, frame_x in zip(frames_q, frames_x, strict=True):
            q = q.index_copy(0, rows, torch.where(m, frame_q, q[rows]))
            x = x.index_copy(0, rows, torch.where(m, frame_x, x[rows]))
            qs.append(q)
            xs.append(x)
        moving = m[..., 0]
        steps = steps.index_copy(0, rows, steps[rows] + torch.where(moving, len(path) + sub_steps, 0))
        peak = peak.index_copy(0, rows, torch.where(moving, torch.maximum(peak[rows],
                                                                          torch.maximum(move_peak, sub_peak)),
                                                    peak[rows]))
        made = made.index_copy(0, rows, made[rows] + moving.to(made.dtype))

    error = (target - x).norm(dim=-1) * 1000.0  # (B, *C) mm, as seen
    best_mm, best_q = error, q  # each finger's nearest so far, and its posture
    for k in range(submovements):
        miss = error > settings.tol_mm  # (B, *C)
        if not bool(miss.any()):
            break
        if seeds is None:  # the nearest remembered postures of every target, the k-th for the k-th submovement
            seeds = _nearest_postures(_submovement_memory(plant), target, submovements)
        if k >= seeds.shape[0]:
            break
        move(miss, seeds[k], close=True)  # a finger within tol_mm already holds still
        error = (target - x).norm(dim=-1) * 1000.0
        better = error < best_mm
        best_mm, best_q = torch.where(better, error, best_mm), torch.where(better[..., None], q, best_q)
    # a seed can lead the loop astray (a LEAP finger ended 94 mm off where its movement had ended 3.9 mm off): a
    # finger left more than tol_mm farther than at its best moves back there in joint space, where it saw itself nearest
    back = (error > settings.tol_mm) & (error > best_mm + settings.tol_mm) & (made > 0)  # (B, *C)
    if bool(back.any()):
        move(back, best_q, close=False)
    return q, steps, peak, made


def reach(plant, controller, target, q0=None, *, settings: ReachSettings | None = None, open_loop: bool = False,
          perturbations=(), submovements: int | None = None, internal_model=None, **options) -> ReachResult:
    """Reach a batch of targets with a GO-gated controller (see the module docstring).

    Args:
        plant: the kinematics (its dtype and device are used throughout): a
            :class:`~cortex_ik.kinematics.Finger`, or a :class:`~cortex_ik.hand.Hand` whose every finger reaches
            its own target.
        controller: callable (B, *C, n) joint angles → (B, *C, n, 3) matrix G; e.g. :class:`DirectController`,
            :class:`PinvController`, :class:`DLSController`.
        target: (B, *C, 3) or (*C, 3) targets, metres (C: () for a finger, (F,) for a hand).
        q0: (*C, n) or (B, *C, n) start posture, rad (default :func:`cortex_ik.protocol.default_start`: the
            paper's q0 for the Shadow fingers, otherwise the middle of the joint ranges).
        settings: the loop's parameters (default :class:`ReachSettings`).
        open_loop: plan the spatial direction once at the start; no visual feedback. Around a joint blocked at a
            limit its re-plans keep the planned speed along the line (``LimitAware``'s ``keep_speed`` is off
            for it: nothing would make up a slower movement).
        perturbations: :mod:`cortex_ik.perturb` objects (a clamped joint, a tool, delayed or noisy vision, a target
            jump...); the controller is not re-learned. With a tool, ``x`` and the error are the tool end's.
        submovements: corrective submovements (closed loop only, without perturbations). Default None:
            :data:`DEFAULT_SUBMOVEMENTS` (4) in a closed-loop reach without perturbations, otherwise 0; pass 0 for
            one movement (the paper's protocol). A finger whose movement ends farther than ``tol_mm`` from its
            target (stopped against a joint limit short of a reachable target, or crawling where the map's gain is
            small) moves again: in joint space to the remembered posture whose fingertip lay nearest the target
            (:func:`posture_memory`: 2 × 2,048 postures per finger, half of them with joints on their limits; the
            next nearest at the next submovement), then closes the loop from there, carefully: it settles at a
            tenth of ``settle_speed`` and may last three times ``max_duration`` (:data:`SUBMOVEMENT_SETTLE`,
            :data:`SUBMOVEMENT_DURATION`), so a crawl where the map's gain is small goes on to the target. The
            finger ends where its last movement put it, except that one the submovements left more than ``tol_mm``
            farther from its target than it was at its best moves back to that posture (one more submovement, in
            joint space); fingers within ``tol_mm`` hold still, bit for bit. The trajectory goes on through the
            submovements.
        internal_model: reach without vision: a learned position model x ≈ P(θ) of this plant's fingers
            (:class:`~cortex_ik.direct.PositionModel`, e.g. the forward model a URDF run babbles,
            :func:`cortex_ik.checkpoint.hand_forward_net`). The loop sees each fingertip where P puts it at the
            joint angles the finger senses, and plans, settles and makes its submovements on that alone (their
            memory's fingertips are P's too); ``x`` and ``error_mm`` are where the fingertip truly is (closed loop
            only, without perturbations; default None: the loop sees the fingertip itself).
        **options: fields of :class:`ReachSettings` to replace (``dt=0.002``, ``limit_aware=False``, ...).
            With ``limit_aware`` (default) the controller is wrapped in :class:`cortex_ik.limits.LimitAware`, so
            joints blocked at a limit do not stall the others; away from the limits the movement is bit for bit
            the plain controller's. A controller with a ``rate`` method is used as it is.

    Returns:
        :class:`ReachResult`. Unreachable targets are not errors: the finger stops against its limits
        and the result reports ``reached=False`` with finite numbers.

    Raises:
        ValueError: a non-finite or wrongly shaped target or q0, a bad option, a controller that returns
            the wrong shape, or one whose output drove the finger to NaN/inf.
    """
    _check_loop_args(plant, controller)
    settings = (settings or ReachSettings()).with_options(**options)
    perturbations = list(perturbations)
    if submovements is None:
        submovements = 0 if open_loop or perturbations else DEFAULT_SUBMOVEMENTS
    if isinstance(submovements, bool) or not isinstance(submovements, int) or submovements < 0:
        raise ValueError(f"submovements: expected an integer >= 0 or None, got {submovements!r}")
    if submovements and (open_loop or perturbations):
        why = "an open-loop reach has no feedback to see a miss" if open_loop else "perturbations act on one movement"
        raise ValueError(f"submovements: expected 0 here ({why}), got {submovements}")
    if internal_model is not None:
        if open_loop or perturbations:
            why = "an open-loop reach senses nothing" if open_loop else "the model is of the unperturbed plant"
            raise ValueError(f"internal_model: expected None here ({why})")
        _check_internal_model(plant, internal_model)
    target, q, _ = check_targets(plant, target, q0)
    if perturbations:
        from cortex_ik.perturb import apply_plant_changes

        plant = apply_plant_changes(plant, perturbations)
    seen = plant if internal_model is None else _SeenPlant(plant, internal_model)  # what the loop senses
    try:
        qs, xs, steps, peak, target = rollout(seen, controller, target, q, settings, open_loop=open_loop,
                                              perturbations=perturbations)
        made = torch.zeros_like(steps)
        if submovements:
            _, steps, peak, made = _corrective(seen, controller, target, qs[-1], steps, peak, settings,
                                               submovements, qs, xs)
    except NonFiniteError as exc:  # q0 and the target are finite, so the controller's output was not
        raise _controller_error(controller) from exc
    if internal_model is not None:  # where the fingertips truly were, in one batched call
        q_all = torch.stack(qs)
        xs = list(plant._fk(q_all.reshape(-1, *q_all.shape[2:])).reshape(*q_all.shape[:-1], 3))
    x = xs[-1]
    t_all = torch.arange(len(qs), dtype=q.dtype, device=q.device) * settings.dt
    error_mm = (target - x).norm(dim=-1) * 1000.0
    if not bool(torch.isfinite(error_mm).all() & torch.isfinite(peak).all()):  # one check, after the loop
        raise _controller_error(controller)
    return ReachResult(
        t=t_all,
        q=torch.stack(qs),
        x=torch.stack(xs),
        target=target,
        error_mm=error_mm,
        reached=error_mm <= settings.tol_mm,
        steps=steps,
        peak_joint_speed=peak,
        submovements=made,
    )


@torch.no_grad()
def blind_errors(plant, controller, target, q0=None, *, internal_model, settings: ReachSettings | None = None):
    """The final errors of ``reach(..., internal_model=internal_model).error_mm`` (a reach without vision), mm, (B, *C),
    without keeping the trajectory: the loop runs on the model alone and the true fingertips are computed once, at
    the end (a training run's measurement at its end).

    Raises:
        ValueError: as :func:`reach`.
    """
    _check_loop_args(plant, controller)
    _check_internal_model(plant, internal_model)
    settings = settings or ReachSettings()
    target, q, _ = check_targets(plant, target, q0)
    try:
        qs, _, _, _, _ = rollout(_SeenPlant(plant, internal_model), controller, target, q, settings, record=False)
    except NonFiniteError as exc:
        raise _controller_error(controller) from exc
    error_mm = (target - plant._fk(qs[-1])).norm(dim=-1) * 1000.0
    if not bool(torch.isfinite(error_mm).all()):
        raise _controller_error(controller)
    return error_mm


@torch.no_grad()
def reach_errors(plant, controller, target, q0=None, *, settings: ReachSettings | None = None):
    """The final errors of the closed-loop and the open-loop reach of each target, in one loop (an evaluation).

    The numbers of ``reach(...).error_mm`` and ``reach(..., open_loop=True).error_mm`` at about half the cost: the
    two movements of every target run side by side in one batch, and no trajectory is kept. Each item moves exactly
    as alone; only the batched kernels' rounding can differ with the batch size (by ~1e-13 mm; on the protocol's 18
    targets the training evaluations came out bit for bit the same). A reach that does not converge (an early
    network's finger crawling along a limit, millimetres off) is the exception: its path amplifies that rounding,
    and it can end a few per cent elsewhere with other items beside it.

    Args:
        plant, controller, target, q0, settings: as for :func:`reach`.

    Returns:
        ``(closed_mm, open_mm)``, each (B, *C) (B = 1 for an unbatched target, as :func:`reach` gives).

    Raises:
        ValueError: as :func:`reach`.
    """
    _check_loop_args(plant, controller)
    settings = settings or ReachSettings()
    target, q, _ = check_targets(plant, target, q0)
    batch = target.shape[0]
    both = torch.cat([target, target])
    open_items = torch.arange(2 * batch, device=target.device) >= batch
    try:
        _, xs, _, _, _ = rollout(plant, controller, both, torch.cat([q, q]), settings, open_loop=open_items,
                                 record=False)
    except NonFiniteError as exc:
        raise _controller_error(controller) from exc
    error_mm = (both - xs[-1]).norm(dim=-1) * 1000.0
    if not bool(torch.isfinite(error_mm).all()):
        raise _controller_error(controller)
    return error_mm[:batch], error_mm[batch:]
