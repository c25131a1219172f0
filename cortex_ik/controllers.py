"""Controllers: the matrix G(θ) that maps a spatial command to a joint rotation, and each one's forward model.

A controller is a callable (..., n) joint angles → (..., n, 3) matrix G(θ), with the spatial velocity command
u (..., 3) turned into a joint rate dθ/dt = G(θ) u by the reaching loop. Each one also says how it would
predict the spatial effect of a joint rotation (its *forward model* A(θ), (..., 3, n), Δx ≈ A Δθ) and how much
damping a re-plan over fewer joints should use; :class:`~cortex_ik.limits.LimitAware` and the efference-copy
observers of :mod:`cortex_ik.perturb` ask the controller, never its type.

* :class:`DirectController`: the learned DIRECT map G(θ) ≈ J⁺(θ); its forward model is its own
  pseudo-inverse G⁺ = (GᵀG)⁻¹Gᵀ ≈ J — the network has no Jacobian.
* :class:`PinvController`: the Moore–Penrose pseudoinverse J⁺ of the plant's Jacobian; forward model J.
* :class:`DLSController`: damped least squares Jᵀ(JJᵀ + λ²I)⁻¹; forward model J, re-plans damped by its λ.
* :class:`ForwardModelController`: the damped inverse of a learned forward model A(θ); forward model A.
* :class:`CorrectedController`: G corrected by a learned forward model, G + A⁺(I − A G): A's accuracy in the
  fingertip's space, G's choice among the joint rotations that give it; forward model A.

Shapes follow the plant: (..., n) for a :class:`~cortex_ik.kinematics.Finger`, (..., F, W) for a
:class:`~cortex_ik.hand.Hand`, whose padded joint slots get zero rows.
"""

from __future__ import annotations

import torch

from cortex_ik._validate import check_bool, check_positive

__all__ = [
    "DirectController",
    "PinvController",
    "DLSController",
    "ForwardModelController",
    "CorrectedController",
    "DLS_DAMPING_M",
    "FORWARD_DAMPING_M",
    "LEARNED_DAMPING_M",
    "DAMPING_SPEED_M_S",
    "DAMPING_FLOOR",
    "DAMPING_FLOOR_DEFAULT",
    "command_damping",
    "damped_step",
    "damped_inverse",
    "learned_forward_model",
    "forward_model",
    "command_gain",
    "replan_damping",
]

#: Damped-least-squares damping λ in metres (J is in m/rad): small beside the finger's
#: ~0.1 m reach, so away from singularities DLS ≈ J⁺, yet it bounds ‖G‖ ≤ 1/(2λ) rad/m.
DLS_DAMPING_M = 0.005
#: Damping λ, metres, of a learned map's re-plan over fewer joints: the DLS baseline's, so the re-plan stays
#: bounded where the free joints lose rank.
LEARNED_DAMPING_M = DLS_DAMPING_M
#: Command-scaled damping (:func:`command_damping`): a command this fast, m/s, gets the full λ; a slower one less, in
#: proportion. 0.04 m/s is the closed loop's command 1 mm from its target (u = g0·e, g0 = 40/s).
DAMPING_SPEED_M_S = 0.04
#: ... and never less than this share of λ, by dtype, so a rank-deficient model's solve stays well posed: float64
#: 0.01; other dtypes 0.1 (in float32 λ²I at 0.01·λ no longer registers beside AAᵀ, and a one-joint finger's AAᵀ +
#: λ²I is singular to the solver).
DAMPING_FLOOR = {torch.float64: 0.01}
DAMPING_FLOOR_DEFAULT = 0.1


def command_damping(damping: float, command: torch.Tensor) -> torch.Tensor:
    """λ(u) = λ·clip(‖u‖ / :data:`DAMPING_SPEED_M_S`, floor, 1), (..., 1, 1), for commands u (..., 3) (floor:
    :data:`DAMPING_FLOOR` of u's dtype).

    A damping that shrinks with the command, as the Levenberg–Marquardt damping of Sugihara (2011, "Solvability-
    unconcerned inverse kinematics by the Levenberg–Marquardt method") shrinks with the error. A fixed λ bounds the
    joint rate, ‖Aᵀ(AAᵀ + λ²I)⁻¹u‖ ≤ ‖u‖/(2λ), but it also cuts the gain to s²/(s² + λ²) along every direction whose
    singular value s is below λ, however small the command: next to a singular posture (s ~ 1e-4 m/rad against
    λ = 2 mm) the closed loop then crawls, and it settles (fingertip slower than 1e-5 m/s) up to 0.03 mm short of a
    reachable target. λ(u) keeps the full λ for the fast commands of a movement and lets the last millimetre close
    at the loop's own gain; the rate stays bounded, by max(‖u‖, :data:`DAMPING_SPEED_M_S`)/(2λ) (10 rad/s at λ = 2
    mm, 4 rad/s at 5 mm). The Shadow, LEAP and Allegro forward models from seven starts: 1,631 of 1,638 targets
    within 0.01 mm with a fixed λ, 1,636 with λ(u) (docs/hands.md).
    """
    speed = torch.linalg.vector_norm(command, dim=-1)[..., None, None]  # (..., 1, 1)
    floor = DAMPING_FLOOR.get(command.dtype, DAMPING_FLOOR_DEFAULT)
    return damping * (speed / DAMPING_SPEED_M_S).clamp(floor, 1.0)


def _damped_solve(jac: torch.Tensor, rhs: torch.Tensor, damping: float | torch.Tensor) -> torch.Tensor:
    """(JJᵀ + λ²I)⁻¹ rhs, (..., 3, k), for a (..., 3, n) J and a (..., 3, k) right-hand side: the one damped
    least-squares solve that :func:`damped_step` and :func:`damped_inverse` (and so every caller) share. λ: a float,
    or a tensor that broadcasts against (..., 1, 1) (:func:`command_damping`)."""
    eye = torch.eye(jac.shape[-2], dtype=jac.dtype, device=jac.device)
    return torch.linalg.solve(jac @ jac.transpose(-1, -2) + damping**2 * eye, rhs)  # JJᵀ + λ²I: (..., 3, 3)


def damped_step(jac: torch.Tensor, err: torch.Tensor, damping: float | torch.Tensor) -> torch.Tensor:
    """The damped least-squares step Jᵀ(JJᵀ + λ²I)⁻¹ e; λ = 0 gives its limit, the pseudoinverse step J⁺ e.

    Args:
        jac: (..., 3, n) Jacobian or forward model, m/rad, of any rank (masked columns included).
        err: (..., 3) spatial error or command.
        damping: λ, metres (≥ 0), or per item a positive (..., 1, 1) tensor (:func:`command_damping`).

    Returns:
        (..., n) joint step.
    """
    if not isinstance(damping, torch.Tensor) and damping == 0.0:
        return (torch.linalg.pinv(jac) @ err[..., None])[..., 0]
    return (jac.transpose(-1, -2) @ _damped_solve(jac, err[..., None], damping))[..., 0]


def damped_inverse(jac: torch.Tensor, damping: float | torch.Tensor) -> torch.Tensor:
    """The damped least-squares inverse Jᵀ(JJᵀ + λ²I)⁻¹, (..., n, 3), of a (..., 3, n) Jacobian or forward model
    (λ ≥ 0 in metres, 0 giving the pseudoinverse J⁺, or a positive (..., 1, 1) tensor; the matrix form of
    :func:`damped_step`)."""
    if not isinstance(damping, torch.Tensor) and damping == 0.0:
        return torch.linalg.pinv(jac)
    return _damped_solve(jac, jac, damping).transpose(-1, -2)  # (JJᵀ + λ²I) is symmetric


def learned_forward_model(gain: torch.Tensor) -> torch.Tensor:
    """A = G⁺ = (GᵀG)⁻¹Gᵀ, (..., 3, n), of a learned map G (..., n, 3).

    A ridge of machine-epsilon size relative to GᵀG keeps a rank-deficient G (an untrained network's G = 0)
    finite: A = 0, and every plan built on it is then 0 too. Where the factorisation still meets an exact zero
    pivot (a finger of fewer than three joints, whose GᵀG has rank < 3, can round to one), that item's A is
    ``torch.linalg.pinv(G)``, the same G⁺ computed by SVD; every other item is untouched.
    """
    gt = gain.transpose(-1, -2)  # (..., 3, n)
    gtg = gt @ gain  # (..., 3, 3)
    eye = torch.eye(3, dtype=gain.dtype, device=gain.device)
    scale = gtg.diagonal(dim1=-2, dim2=-1).mean(-1)[..., None, None]
    ridge = torch.finfo(gain.dtype).eps * scale + torch.finfo(gain.dtype).tiny
    if torch.compiler.is_compiling():
        return torch.linalg.solve(gtg + ridge * eye, gt)
    model, info = torch.linalg.solve_ex(gtg + ridge * eye, gt)
    failed = info != 0  # (...,) one host sync; the eager loop pays one per step anyway
    if bool(failed.any()):
        model = model.clone()
        model[failed] = torch.linalg.pinv(gain[failed])
    return model


class DirectController:
    """G(θ) from a trained :class:`~cortex_ik.direct.DirectNet`; forward model G⁺, or a learned one.

    Args:
        net: the DIRECT network G.
        forward_net: a forward model A(θ) (..., 3, n) babbled alongside G (command plants); the efference copy
            then uses it instead of G⁺ (measured on the user finger under a 100 ms vision delay: 0.025 → 0.008 mm).
    """

    name = "direct"
    damping = LEARNED_DAMPING_M

    def __init__(self, net, forward_net=None):
        if not callable(net):
            raise ValueError(f"net: expected a DirectNet (a callable q -> G(q)), got {type(net).__name__}")
        self.net, self.forward_net = net, forward_net

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        return self.net(q)  # (..., n, 3)

    def forward_model(self, q: torch.Tensor, gain: torch.Tensor | None = None) -> torch.Tensor:
        """A(θ), (..., 3, n): the learned forward model if given, else G(θ)⁺ (``gain``: G(θ) if computed)."""
        if self.forward_net is not None:
            return self.forward_net(q)
        return learned_forward_model(self.net(q) if gain is None else gain)

    def forward_model_of_fingers(self, q: torch.Tensor, gain: torch.Tensor, fingers: torch.Tensor):
        """:meth:`forward_model` of some of a hand's fingers, (..., F', W) postures and (..., F', W, 3) gains of
        fingers ``fingers`` (F',) → (..., F', 3, W); None where the forward model cannot be evaluated for a subset
        (:class:`~cortex_ik.limits.LimitAware` passes its blocked (item, finger) pairs as F' fingers of their own)."""
        if self.forward_net is None:
            return learned_forward_model(gain)
        return _fingers_forward(self.forward_net, q, fingers)


class _JacobianController:
    """A controller built on the plant's own Jacobian (the like-for-like baselines)."""

    damping = 0.0

    def __init__(self, plant):
        if not hasattr(plant, "jacobian"):
            raise ValueError(f"finger: expected a Finger or Hand, got {type(plant).__name__}")
        self.finger = plant

    def forward_model(self, q: torch.Tensor, gain: torch.Tensor | None = None) -> torch.Tensor:
        """A(θ) = J(θ), (..., 3, n) m/rad."""
        return self.finger._jacobian(q)


class PinvController(_JacobianController):
    """G(θ) = J⁺(θ), the Moore–Penrose pseudoinverse of the positional Jacobian."""

    name = "pinv"

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        return torch.linalg.pinv(self.finger._jacobian(q))  # (..., n, 3)


class DLSController(_JacobianController):
    """G(θ) = Jᵀ(JJᵀ + λ²I)⁻¹, damped least squares with damping λ metres (default :data:`DLS_DAMPING_M`)."""

    name = "dls"

    def __init__(self, plant, damping: float = DLS_DAMPING_M):
        check_positive("damping", damping)
        super().__init__(plant)
        self.damping = float(damping)

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        return damped_inverse(self.finger._jacobian(q), self.damping)  # (..., n, 3)


#: Damping λ, metres, of the inverse of a learned forward model (:class:`ForwardModelController`): small, so the
#: inverse is nearly exact where the finger is well conditioned and bounded (‖G‖ ≤ 1/(2λ)) where it is not.
FORWARD_DAMPING_M = 0.002


class ForwardModelController:
    """G(θ) = Aᵀ(AAᵀ + λ²I)⁻¹ of a learned *forward* model A(θ) (..., 3, U): Δx ≈ A Δu, babbled alongside G.

    A forward model is smooth where the inverse is not: near a singularity J⁺ grows without bound and a smooth
    network G underestimates it (the reach then crawls along that direction), while A stays as smooth as the
    kinematics; its damped inverse restores the large gains there. Its forward model is A itself.

    Args:
        net: a :class:`~cortex_ik.direct.DirectNet` with 3 outputs and ``n_space`` = U (sensed joints → (3, U)).
        damping: λ, metres (default :data:`FORWARD_DAMPING_M`).
        scale_damping: in the reaching loop (:meth:`gain_for`), damp the inverse by :func:`command_damping`'s
            λ(u), which shrinks with the command, instead of λ (default True).
    """

    name = "forward"

    def __init__(self, net, damping: float = FORWARD_DAMPING_M, *, scale_damping: bool = True):
        check_positive("damping", damping)
        check_bool("scale_damping", scale_damping)
        self.net, self.damping, self.scale_damping = net, float(damping), scale_damping

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        return damped_inverse(self.net(q), self.damping)  # (..., U, 3) from A (..., 3, U)

    def gain_for(self, q: torch.Tensor, command: torch.Tensor) -> torch.Tensor:
        """The matrix the loop applies to the command u (..., 3): A's inverse damped by λ(u) (:func:`command_damping`;
        with ``scale_damping`` off, :meth:`__call__`'s)."""
        if not self.scale_damping:
            return self(q)
        return damped_inverse(self.net(q), command_damping(self.damping, command))

    def forward_model(self, q: torch.Tensor, gain: torch.Tensor | None = None) -> torch.Tensor:
        """A(θ), (..., 3, U)."""
        return self.net(q)

    def forward_model_of_fingers(self, q: torch.Tensor, gain: torch.Tensor, fingers: torch.Tensor):
        """A(θ) of some of a hand's fingers (see :meth:`DirectController.forward_model_of_fingers`)."""
        return _fingers_forward(self.net, q, fingers)


class CorrectedController:
    """G(θ) corrected by a learned forward model A(θ): M = G + A⁺_λ (I − A G), A⁺_λ = Aᵀ(AAᵀ + λ²I)⁻¹.

    A learned correction stage after the DIRECT map. G proposes a joint rotation for a spatial command; the
    forward model predicts what that rotation does, A G u, and the residual (I − A G) u is made up by A's damped
    inverse. Where A = J and λ → 0, J M = I exactly, whatever G is (the task-space accuracy is A's), while the
    part of the rotation that moves no fingertip, (I − A⁺A) G u, is still G's: the joint coordination babbling
    gave the network is kept. The smooth network cannot follow J⁺'s large gains near a singularity (its ‖JG − I‖
    stays 0.4–0.7 on the Shadow and LEAP fingers whatever its size); A, a smooth function's derivative, can.

    Args:
        net: the DIRECT network G, (..., n) → (..., n, 3).
        forward_net: the forward model babbled alongside it, (..., n) → (..., 3, n) (a URDF run's position model's
            Jacobian, a command plant's displacement model of its commands).
        damping: λ of A's inverse, metres (default :data:`FORWARD_DAMPING_M`, :class:`ForwardModelController`'s).
        scale_damping: in the reaching loop (:meth:`gain_for`), damp A's inverse by :func:`command_damping`'s λ(u)
            instead of λ (default True).

    Raises:
        ValueError: a net that is not callable, or a negative damping; at a call, G and A of different joints.
    """

    name = "corrected"

    def __init__(self, net, forward_net, damping: float = FORWARD_DAMPING_M, *, scale_damping: bool = True):
        for what, value in (("net", net), ("forward_net", forward_net)):
            if not callable(value):
                raise ValueError(f"{what}: expected a DirectNet (a callable q -> matrix), got {type(value).__name__}")
        check_positive("damping", damping)
        check_bool("scale_damping", scale_damping)
        self.net, self.forward_net, self.damping = net, forward_net, float(damping)
        self.scale_damping = scale_damping

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        return self.correct(*self._gain_and_model(q))

    def gain_for(self, q: torch.Tensor, command: torch.Tensor) -> torch.Tensor:
        """The matrix the loop applies to the command u (..., 3): M with A's inverse damped by λ(u)
        (:func:`command_damping`; with ``scale_damping`` off, :meth:`__call__`'s)."""
        damping = command_damping(self.damping, command) if self.scale_damping else None
        return self.correct(*self._gain_and_model(q), damping=damping)

    def _gain_and_model(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        gain, model = self.net(q), self.forward_net(q)  # (..., n, 3), (..., 3, n)
        if gain.shape[:-2] != model.shape[:-2] or gain.shape[-2:] != model.shape[-2:][::-1]:
            want = (*gain.shape[:-2], gain.shape[-1], gain.shape[-2])
            raise ValueError(f"forward_net: expected a model A of shape {want} for G of shape {tuple(gain.shape)}, "
                             f"got {tuple(model.shape)}")
        return gain, model

    def correct(self, gain: torch.Tensor, model: torch.Tensor, damping: torch.Tensor | None = None) -> torch.Tensor:
        """G + A⁺_λ(I − A G), (..., n, 3), for a (..., n, 3) G and a (..., 3, n) A (``damping``: λ per item, (..., 1,
        1), instead of the controller's)."""
        eye = torch.eye(model.shape[-2], dtype=model.dtype, device=model.device)
        return gain + damped_inverse(model, self.damping if damping is None else damping) @ (eye - model @ gain)

    def forward_model(self, q: torch.Tensor, gain: torch.Tensor | None = None) -> torch.Tensor:
        """A(θ), (..., 3, n)."""
        return self.forward_net(q)

    def forward_model_of_fingers(self, q: torch.Tensor, gain: torch.Tensor, fingers: torch.Tensor):
        """A(θ) of some of a hand's fingers (see :meth:`DirectController.forward_model_of_fingers`)."""
        return _fingers_forward(self.forward_net, q, fingers)


def _fingers_forward(net, q: torch.Tensor, fingers: torch.Tensor):
    """A forward model's A(θ) at some of a hand's fingers (``net.fingers_forward``), or None where it has none."""
    subset = getattr(net, "fingers_forward", None)
    return None if subset is None else subset(q, fingers)


def forward_model(controller, q: torch.Tensor, gain: torch.Tensor | None = None) -> torch.Tensor:
    """The controller's forward model A(θ) (..., 3, n); a plain callable G is treated as a learned map (G⁺)."""
    model = getattr(controller, "forward_model", None)
    if model is not None:
        return model(q, gain)
    return learned_forward_model(controller(q) if gain is None else gain)


def command_gain(controller, q: torch.Tensor, command: torch.Tensor, *, scale_damping: bool = True) -> torch.Tensor:
    """The matrix (..., n, 3) a loop applies to the command u (..., 3): the controller's ``gain_for(q, u)`` where it
    has one and ``scale_damping`` (a learned forward model's inverse damped by :func:`command_damping`), else G(θ)."""
    gain_for = getattr(controller, "gain_for", None) if scale_damping else None
    return controller(q) if gain_for is None else gain_for(q, command)


def replan_damping(controller) -> float:
    """λ, metres, of a re-plan over fewer joints: the controller's ``damping`` (a learned map's by default)."""
    return float(getattr(controller, "damping", LEARNED_DAMPING_M))
