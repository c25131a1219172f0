"""Joint-limit-aware reaching: plan only what the joints that can still move can deliver.

The reaching loop (:mod:`cortex_ik.reach`) maps the spatial command u = g(t)(x_T − x) to a joint rate
dθ/dt = G(θ) u and clamps θ to the limits afterwards. When joints sit on a limit and the plan pushes them
further out, the clamp drops their share of the movement while the other joints still execute their share of a
plan that assumed the blocked ones would move. With the learned map near the outstretched finger, FFJ2 and FFJ1
rest on their 0 (straight) limits; the map's FFJ3 row answers "go +z" by flexing (to hold y while the distal
joints extend), which balances its answer to the y error, and the finger stalls millimetres short of the
outstretched tip.

:class:`LimitAware` wraps any controller. Each step it finds the blocked joints of the plain plan,

    dθ₀ = G(θ) u                                                        (the plain plan)
    B   = {i : θ_i on its lower limit and dθ₀_i < 0, or on its upper limit and dθ₀_i > 0}
    S   = diag(1 − 1_B)                                                 (the free joints)

and, where B is not empty, replaces dθ₀ by one of two plans (``method``):

* ``"project"`` (default): drop from the command what the free joints cannot deliver, then let the controller's
  own map act on the rest,

      P = (A S)(A S)ᵀ ((A S)(A S)ᵀ + ε²I)⁻¹,   dθ = S G(θ) P u           (ε = :data:`PROJECTION_DAMPING_M`)

  P projects onto the range of the free joints' columns. While the free joints still span all three
  directions P ≈ I and this is the plain clamped step; once they span fewer (FFJ2 and FFJ1 both blocked) the
  unreachable part of the error (the +z that only the distal joints could give) no longer reaches G, so its
  FFJ3 response to it cannot cancel the response to the reachable error.
* ``"replan"``: solve the step again over the free joints only, dθ = S Aᵀ(A S Aᵀ + λ²I)⁻¹ u (λ = 0: (A S)⁺ u),
  refining the blocked set ``iterations − 1`` times (a free joint the re-plan pushes out joins it; a blocked
  joint along which the remaining error pulls inward, (Aᵀ(u − A dθ))_i, leaves it).

A (3, n) is the controller's own forward model and λ its own re-plan damping (:mod:`cortex_ik.controllers`),
scaled down for slow commands by :func:`~cortex_ik.controllers.command_damping` (``scale_damping``, on by default
since 2026-12-22: the full λ for commands faster than 0.04 m/s, a closed loop 1 mm from its target, proportionally
less below, so a re-plan near the target no longer crawls where the free joints have a small singular value):
the true Jacobian J(θ) for the Jacobian baselines (:class:`~cortex_ik.controllers.PinvController`, whose re-plan
has λ = 0, and :class:`~cortex_ik.controllers.DLSController`, with its own λ), and for a learned map, which has no
Jacobian, the network's own forward-model estimate A = G⁺ = (GᵀG)⁻¹Gᵀ (G ≈ J⁺ ⇒ G⁺ ≈ J).

A ``"replan"`` keeps the command's spatial speed (to its damping): the free joints turn faster than the plain plan
did where they must make up for the blocked ones. With ``keep_speed`` the limit-aware rate is never faster (2-norm)
than the plain plan's instead. By default that cap is on for ``"project"`` (the one-finger default, the paper's
regime), where it keeps the learned map's plan next to the outstretched singularity calm (without it the peak joint
speed 1 mm beyond reach rises from 3.40 to 3.80 rad/s, 0.33 of the pseudoinverse's instead of 0.29), and off for
``"replan"`` since 2026-12-22: there it slowed every re-plan around a limit, so the closed loop crawled and
settled short of targets it could reach (LEAP from seven starts: the forward model reached 494 of 504 targets with
it, 500 without; the pseudoinverse 499 and 503). ``rate(..., keep_speed=...)`` sets it per call or per item, and
the reaching loop turns it off for its open-loop items whatever the plan: nothing there makes up a slower movement,
which just ends short (the Shadow little finger, which starts on its LFJ5 limit: 1.15 mm from its targets with the
corrected map's open loop, 0.06 mm without). Items with no blocked joint get exactly dθ₀, so away from the limits
a wrapped controller is the plain controller, bit for bit.

Everything is batched with masks: no per-item Python loop; in eager mode one host sync per step skips the
planning when no joint is blocked (under torch.compile the masks alone decide), and a hand's batch plans only the
(item, finger) pairs that have a blocked joint where the controller can give their forward model alone
(``forward_model_of_fingers``; the same answer, fewer products). The ``"project"`` plans and the
damped re-plans are smooth in θ, u and the network's parameters (the blocked set itself is piecewise constant).
The re-plans are :func:`~cortex_ik.controllers.damped_step` and :func:`~cortex_ik.controllers.damped_inverse`,
whose λ = 0 is ``torch.linalg.pinv`` as in :class:`~cortex_ik.controllers.PinvController`.
Shapes follow the plant: (B, n) for a finger, (B, F, W) for a hand.
"""

from __future__ import annotations

import torch

from cortex_ik._validate import check_bool, check_int, check_positive
from cortex_ik.controllers import (
    LEARNED_DAMPING_M,
    command_damping,
    command_gain,
    damped_inverse,
    damped_step,
    forward_model,
    replan_damping,
)

__all__ = ["LimitAware", "METHODS", "LEARNED_DAMPING_M", "PROJECTION_DAMPING_M", "LIMIT_TOL_RAD"]

#: The ways :class:`LimitAware` can plan around blocked joints (see the module docstring).
METHODS = ("project", "replan")
#: ε, metres, of the ``"project"`` range projection: small beside the free columns' ~0.01–0.1 m/rad, it only
#: keeps the projection smooth and finite where A·S loses rank.
PROJECTION_DAMPING_M = 1e-4
#: A joint within this many radians of a limit counts as on it (the loop's clamp puts it exactly there).
LIMIT_TOL_RAD = 1e-9


def _solve(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """a⁻¹ b for (..., 3, 3) a; an item whose a is singular in floating point gets pinv(a) b instead.

    A learned map G whose gains are vanishingly small (an untrained or degenerate network) has a forward model
    G⁺ so large that the ε² damping of the projection no longer counts beside (AS)(AS)ᵀ; where that matrix then
    has rank < 3 the solve meets an exact zero pivot, and the pseudoinverse gives the same projection finitely.
    """
    if torch.compiler.is_compiling():
        return torch.linalg.solve(a, b)
    out, info = torch.linalg.solve_ex(a, b)
    failed = info != 0  # (...,) one host sync, in a step that already made one
    if bool(failed.any()):
        out = out.clone()
        out[failed] = torch.linalg.pinv(a[failed]) @ b[failed]
    return out


def _outward(dq: torch.Tensor, at_lower: torch.Tensor, at_upper: torch.Tensor) -> torch.Tensor:
    """Where a rate pushes a joint further out of the limit it is on, (..., n) bool."""
    return torch.where(dq < 0, at_lower, at_upper & (dq > 0))


def _speed_scale(dq: torch.Tensor, plain: torch.Tensor) -> torch.Tensor:
    """min(1, ‖plain‖/‖dq‖), (..., 1), from squared norms, with a finite gradient where it is 1."""
    tiny = torch.finfo(dq.dtype).tiny
    d2 = dq.pow(2).sum(-1, keepdim=True).clamp_min(tiny)  # (..., 1)
    p2 = plain.pow(2).sum(-1, keepdim=True)
    return (p2 / d2).clamp(tiny, 1.0).sqrt()


class LimitAware:
    """A controller that plans around the joints blocked at their limits (see the module docstring).

    Args:
        controller: a callable (..., n) joint angles → (..., n, 3) matrix G, e.g.
            :class:`~cortex_ik.controllers.DirectController`, :class:`~cortex_ik.controllers.PinvController`,
            :class:`~cortex_ik.controllers.DLSController`.
        finger: the plant (a :class:`~cortex_ik.kinematics.Finger` or :class:`~cortex_ik.hand.Hand`) whose limits
            are used.
        method: ``"project"`` (default) or ``"replan"``, see :data:`METHODS`.
        damping: λ of the ``"replan"`` solves, metres (default: the controller's own, 0 for the pseudoinverse).
        iterations: plans per step (≥ 1); each one after the first refines the blocked set once.
        keep_speed: scale a limit-aware rate down to the plain plan's 2-norm where it is faster (default: on for
            ``"project"``, off for ``"replan"``; see the module docstring).
        tol_rad: distance from a limit, rad, within which a joint counts as on it.
        scale_damping: damp each ``"replan"`` solve by :func:`~cortex_ik.controllers.command_damping`'s λ(u), which
            shrinks with the command, instead of λ, and take the controller's matrix from its ``gain_for(q, u)``
            where it has one (a learned forward model's inverse damped so) (default True; False: every fixed λ, as
            before 2026-12-22; nothing changes where λ = 0).

    Calling the wrapper returns the plain controller's G(θ), so a loop that knows nothing of :meth:`rate`
    behaves exactly as with the plain controller.

    Raises:
        ValueError: a bad argument.
    """

    def __init__(self, controller, finger, *, method: str = "project", damping: float | None = None,
                 iterations: int = 2, keep_speed: bool | None = None, tol_rad: float = LIMIT_TOL_RAD,
                 scale_damping: bool = True):
        if not callable(controller):
            raise ValueError(f"controller: expected a callable q -> G(q), got {type(controller).__name__}")
        if not (hasattr(finger, "lower") and hasattr(finger, "upper") and hasattr(finger, "fk")):
            raise ValueError(f"finger: expected a Finger or Hand, got {type(finger).__name__}")
        if method not in METHODS:
            raise ValueError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
        if damping is not None:
            check_positive("damping", damping, allow_zero=True)
        check_int("iterations", iterations)
        if keep_speed is not None and not isinstance(keep_speed, bool):
            raise ValueError(f"keep_speed: expected True, False or None, got {keep_speed!r}")
        check_positive("tol_rad", tol_rad, allow_zero=True)
        check_bool("scale_damping", scale_damping)
        self.controller = controller
        self.scale_damping = scale_damping
        self.finger = finger
        self.method = method
        self.iterations = int(iterations)
        self.keep_speed = (method == "project") if keep_speed is None else keep_speed
        self.tol_rad = float(tol_rad)
        self.damping = replan_damping(controller) if damping is None else float(damping)
        self.name = f"{getattr(controller, 'name', type(controller).__name__)}+limits"

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        """The plain controller's G(θ), (..., n, 3)."""
        return self.controller(q)

    def forward_model(self, q: torch.Tensor, gain: torch.Tensor | None = None) -> torch.Tensor:
        """The controller's forward model A(θ), (..., 3, n) m/rad (``gain``: G if known)."""
        return forward_model(self.controller, q, gain)

    def _project(self, gain, model, free, command) -> torch.Tensor:
        """dθ = S G P u, P the ε-damped projection onto the range of A·S, (..., n)."""
        s = free.to(model.dtype)  # (..., n)
        masked = model * s[..., None, :]  # (..., 3, n) A·S
        mmt = masked @ masked.transpose(-1, -2)  # (..., 3, 3)
        eye = torch.eye(3, dtype=model.dtype, device=model.device)
        reachable = mmt @ _solve(mmt + PROJECTION_DAMPING_M**2 * eye, command[..., None])  # (..., 3, 1)
        return (gain @ reachable)[..., 0] * s

    def _replan(self, model, free, command) -> torch.Tensor:
        """dθ = S Aᵀ(A S Aᵀ + λ²I)⁻¹ u (λ = 0: (A S)⁺ u; with ``scale_damping``, λ(u)), (..., n)."""
        masked = model * free[..., None, :].to(model.dtype)  # (..., 3, n) A·S
        scaled = self.scale_damping and self.damping > 0
        return damped_step(masked, command, command_damping(self.damping, command) if scaled else self.damping)

    def _without_locked(self, q: torch.Tensor, gain: torch.Tensor, locked: torch.Tensor) -> torch.Tensor:
        """G for the joints that are not locked: S Aᵀ(A S Aᵀ + λ²I)⁻¹ where an item has a locked joint, else G.

        A locked joint (``lower = upper``: a clamp or a jam) is a lasting constraint, not a limit met on the way:
        the step is planned over the other joints with the controller's own forward model and damping (motor
        equivalence), and the limit handling below then works on that plan.
        """
        if not torch.compiler.is_compiling() and not bool(locked.any()):
            return gain
        model = self.forward_model(q, gain)  # (..., 3, n)
        masked = model * (~locked)[..., None, :].to(model.dtype)  # (..., 3, n) A·S
        replanned = damped_inverse(masked, self.damping)  # (..., n, 3)
        return torch.where(locked.any(-1)[..., None, None], replanned, gain)

    def rate(self, q: torch.Tensor, command: torch.Tensor, gain: torch.Tensor | None = None, *,
             lower: torch.Tensor | None = None, upper: torch.Tensor | None = None,
             keep_speed: bool | torch.Tensor | None = None) -> torch.Tensor:
        """The limit-aware joint rate for a spatial command.

        Args:
            q: (B, *chain, n) joint angles, rad (``*chain`` = the hand's finger axis, if any).
            command: (B, *chain, 3) spatial velocity command u, m/s (in the loop, g(t)(x_T − x)).
            gain: G(θ) if the caller already has it (else, with ``scale_damping``, the controller's ``gain_for(q,
                command)`` where it has one, a matrix damped for this command,
                :class:`~cortex_ik.controllers.ForwardModelController`; else ``controller(q)``).
            lower, upper: (B, *chain, n) per-item joint bounds (default: the plant's limits); a locked joint
                (``lower = upper``) is blocked whichever way the plan pushes it.
            keep_speed: this call's ``keep_speed`` (default the wrapper's): True, False, or a bool tensor that
                broadcasts against (B, *chain, 1), True for the items whose rate is kept to the plain plan's speed
                (the reaching loop passes False for its open-loop items: nothing there makes up a slower movement).

        Returns:
            (B, *chain, n) joint rates dθ/dt, rad/s: G(θ) u where no joint is blocked, otherwise the ``method``'s
            plan over the free joints; a joint on a limit never gets a rate pushing it further out.

        Raises:
            ValueError: ``q`` or ``command`` of the wrong shape.
        """
        item = (*self.finger.chain_shape, self.finger.width)
        if q.ndim != len(item) + 1 or tuple(q.shape[1:]) != item:
            shape = ", ".join(["B", *map(str, item)])
            raise ValueError(f"q: expected shape ({shape}) (joint angles, rad), got {tuple(q.shape)}")
        if tuple(command.shape) != (*q.shape[:-1], 3):
            raise ValueError(f"command: expected shape {(*q.shape[:-1], 3)} (spatial velocity, m/s), "
                             f"got {tuple(command.shape)}")
        if gain is None:  # (..., n, 3); a controller whose matrix depends on the command (its damping) says so
            gain = command_gain(self.controller, q, command, scale_damping=self.scale_damping)
        if lower is not None and upper is not None:
            locked = upper - lower <= self.tol_rad
            real = getattr(self.finger, "joint_mask", None)  # a hand's padding slots (lower = upper = 0) are no joints
            gain = self._without_locked(q, gain, locked if real is None else locked & real)
        plain = (gain @ command[..., None])[..., 0]  # (..., n)
        at_lower = q <= (self.finger.lower if lower is None else lower) + self.tol_rad  # (..., n)
        at_upper = q >= (self.finger.upper if upper is None else upper) - self.tol_rad

        keep = self.keep_speed if keep_speed is None else keep_speed
        if isinstance(keep, torch.Tensor):  # per item: (B, 1, ...) against (B, *chain, 1)
            keep = keep.to(device=q.device, dtype=torch.bool)
            keep = keep.reshape(*keep.shape, *[1] * (q.ndim - keep.ndim)) if keep.ndim < q.ndim else keep
        elif not isinstance(keep, bool):
            raise ValueError(f"keep_speed: expected True, False or a bool tensor, got {keep_speed!r}")
        blocked = _outward(plain, at_lower, at_upper)  # (..., n)
        eager = not torch.compiler.is_compiling()
        if eager and not bool(blocked.any()):
            # Nothing blocked: the answer is the plain plan (as the final torch.where would give); skip the
            # forward model and the solves. Eager only: one host sync, which the reaching loop pays anyway.
            return plain
        subset = self._blocked_items(q, gain, blocked) if eager else None
        if subset is not None:  # plan the (item, finger) pairs with a blocked joint only; the rest keep the plain plan
            b, f, model = subset
            out = plain.clone()
            keep_p = keep.expand(*q.shape[:-1], 1)[b, f] if isinstance(keep, torch.Tensor) else keep
            out[b, f] = self._plan(gain[b, f], model, command[b, f], plain[b, f], blocked[b, f], at_lower[b, f],
                                   at_upper[b, f], eager, keep_p)
            return out
        return self._plan(gain, self.forward_model(q, gain), command, plain, blocked, at_lower, at_upper, eager,
                          keep)

    def _blocked_items(self, q, gain, blocked):
        """``(b, f, A)`` for a hand's batch where only some (item, finger) pairs have a blocked joint and the
        controller can give a forward model of fingers alone (``forward_model_of_fingers``): the pairs' item and
        finger indices (P,) and their A (P, 3, W); else None. The plan of a pair depends on its own rows only, so
        planning those pairs gives the whole batch's answer at a fraction of the products (a training evaluation's
        batch: about one pair in twelve)."""
        of_fingers = getattr(self.controller, "forward_model_of_fingers", None)
        if of_fingers is None or q.ndim != 3 or len(getattr(self.finger, "chain_shape", ())) != 1:
            return None
        hit = blocked.any(-1)  # (B, F)
        if bool(hit.all()):
            return None
        b, f = hit.nonzero().unbind(-1)
        model = of_fingers(q[b, f], gain[b, f], f)  # the pairs as fingers of their own: (P, W) → (P, 3, W)
        return None if model is None else (b, f, model)

    def _plan(self, gain, model, command, plain, blocked, at_lower, at_upper, eager: bool,
              keep: bool | torch.Tensor) -> torch.Tensor:
        """The ``method``'s rate where some joint is blocked, the plain plan elsewhere (the tail of :meth:`rate`)."""
        def outward(dq):
            return _outward(dq, at_lower, at_upper)

        if self.method == "project":
            dq = self._project(gain, model, ~blocked, command)
            for _ in range(self.iterations - 1):  # a free joint the new plan pushes out is blocked too
                grown = blocked | outward(dq)
                if eager and bool((grown == blocked).all()):
                    break  # the same blocked set gives the same plan
                blocked = grown
                dq = self._project(gain, model, ~blocked, command)
        else:
            dq = self._replan(model, ~blocked, command)
            for _ in range(self.iterations - 1):
                residual = command - (model @ dq[..., None])[..., 0]  # (..., 3)
                descent = (model.transpose(-1, -2) @ residual[..., None])[..., 0]  # (..., n)
                blocked = (blocked & outward(descent)) | outward(dq)
                dq = self._replan(model, ~blocked, command)
        dq = torch.where(outward(dq), torch.zeros_like(dq), dq)  # whatever still pushes out is stopped
        if isinstance(keep, torch.Tensor):
            dq = torch.where(keep, dq * _speed_scale(dq, plain), dq)
        elif keep:
            dq = dq * _speed_scale(dq, plain)
        return torch.where(outward(plain).any(-1, keepdim=True), dq, plain)
