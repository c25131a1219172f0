"""DirectIK: the trained DIRECT network as a batched, differentiable inverse-kinematics layer.

``q = DirectIK(finger, net)(target)`` maps (B, 3) fingertip targets to (B, n) joint angles by running the
network inside a closed loop, in one of two modes:

* ``"solve"`` (default), for speed: the fixed-point iteration

      q ← clamp(q + α G(q) (x_T − FK(q)))                                   (Newton-like step)

  for ``solve_steps`` steps (α = ``step_size``). Since G ≈ J⁺ the error contracts by about ‖I − J G‖ per
  step (≈ 0.4 for a trained model), so a dozen steps take a 15 mm reach below 0.01 mm. Optionally
  ``polish_steps`` exact Gauss–Newton steps q ← clamp(q + J⁺(q)(x_T − FK(q))) finish the job with the
  finger's own Jacobian; with ``polish_steps > 0`` the layer is a *hybrid* (learned map, then exact steps).
* ``"movement"``: the GO-gated reach of the paper (:func:`cortex_ik.reach.reach` with the DIRECT
  controller), dθ = g(t) G(θ)(x_T − x(θ)) dt, clamped, each finger freezing once it has settled; the result
  equals ``reach(finger, DirectController(net), target, q0).final_q``. Slower (≈ 140–300 steps of 5 ms) but
  the trajectory is the human-like one of the model.

Gradients (``gradient=``):

* ``"unrolled"`` (default): backpropagation through the loop as run. This is the exact derivative of the
  function the layer computes, so ``torch.autograd.gradcheck`` passes, and it carries the network's
  parameters. For the redundant finger (4 joints, 3 coordinates) the solutions of FK(q) = x form a curve,
  and *which* point of it the loop lands on depends on q0, on G and hence on the parameters; only the
  unrolled derivative sees that. At convergence J ∂q/∂x = I − (I − J G)^N → I.
* ``"implicit"``: the loop runs without a graph and one differentiable step is appended,
  q = q* + Ĝ (x_T − FK(q*)) with Ĝ = G (J G)⁻¹ at the solution q*, a right inverse of J. Then J ∂q/∂x = I
  exactly and memory does not grow with the number of steps, but the component of ∂q/∂x along the solution
  curve is Ĝ's choice, not the loop's, and ∂q/∂(parameters) is ≈ 0 (the solution condition x = FK(q*) does
  not involve the network), so it fails gradcheck and cannot train the network. Use it for large
  batches in movement mode when only J ∂q/∂x matters. ``eval/bench.py`` measures the two.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from cortex_ik._validate import as_float_tensor, check_finite, check_last_dim, check_positive
from cortex_ik.direct import DirectNet
from cortex_ik.kinematics import Finger
from cortex_ik.limits import LimitAware
from cortex_ik.reach import GO_GAIN, GO_RISE, go_signal

__all__ = ["DirectIK", "MODES", "GRADIENTS"]

#: Accepted ``mode`` values.
MODES = ("solve", "movement")
#: Accepted ``gradient`` values.
GRADIENTS = ("unrolled", "implicit")


#: Below this batch the per-op overhead of the expanded form outweighs its saving; ``net(q)`` is used.
def _check_count(name: str, value, *, minimum: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name}: expected an int >= {minimum}, got {value!r}")
    return value


class DirectIK(nn.Module):
    """Fingertip targets (B, 3) → joint angles (B, n) through the learned DIRECT map (see the module docstring).

    Args:
        finger: the kinematic chain (its joint limits clamp every step).
        net: the trained :class:`~cortex_ik.direct.DirectNet` G(θ), (B, n) → (B, n, 3).
        q0: (n,) default start posture, rad (default: the protocol's start posture for a 4-joint finger,
            else the middle of the joint range); held as the buffer ``q0``.
        mode: ``"solve"`` or ``"movement"`` (default for :meth:`forward`).
        solve_steps: DIRECT fixed-point steps in solve mode.
        polish_steps: exact Gauss–Newton (pseudoinverse) steps after them, solve mode (0 = pure DIRECT).
        step_size: α of the solve-mode DIRECT steps.
        damping: λ, metres, of the polishing steps Jᵀ(JJᵀ + λ²I)⁻¹ (tiny: it only guards exact singularity).
        dt, max_duration, min_duration, g0, beta, settle_speed: movement mode, as :func:`cortex_ik.reach.reach`
            (s, s, s, 1/s, s², m/s).
        early_exit: movement mode, stop once every finger has settled (one host sync every
            ``exit_check_every`` steps; skipped under ``torch.compile``, which then runs all
            ``max_duration / dt`` steps — the answer is the same, since settled fingers are frozen).
        limit_aware: movement mode, plan around joints blocked at a limit as :func:`cortex_ik.reach.reach`
            does by default (:class:`cortex_ik.limits.LimitAware`); solve mode never does (it is for speed).
        gradient: ``"unrolled"`` or ``"implicit"``.
        device, dtype: factory arguments (default: the finger's).

    The output dtype and device are the module's (``.to``); targets are cast to them.
    """

    def __init__(
        self,
        finger: Finger,
        net: DirectNet,
        *,
        q0=None,
        mode: str = "solve",
        solve_steps: int = 12,
        polish_steps: int = 0,
        step_size: float = 1.0,
        damping: float = 1e-6,
        dt: float = 0.005,
        max_duration: float = 1.5,
        min_duration: float = 0.3,
        g0: float = GO_GAIN,
        beta: float = GO_RISE,
        settle_speed: float = 1e-5,
        limit_aware: bool = True,
        early_exit: bool = True,
        exit_check_every: int = 10,
        gradient: str = "unrolled",
        device=None,
        dtype=None,
    ):
        super().__init__()
        if not isinstance(finger, Finger):
            raise ValueError(f"finger: expected a cortex_ik Finger, got {type(finger).__name__}")
        if not isinstance(net, DirectNet):
            raise ValueError(f"net: expected a cortex_ik DirectNet, got {type(net).__name__}")
        if net.n_joints != finger.n_joints:
            raise ValueError(f"net: expected {finger.n_joints} joints like the finger, got {net.n_joints}")
        self.mode = self._check_mode(mode)
        if gradient not in GRADIENTS:
            raise ValueError(f"gradient: expected one of {', '.join(GRADIENTS)}, got {gradient!r}")
        self.gradient = gradient
        self.solve_steps = _check_count("solve_steps", solve_steps)
        self.polish_steps = _check_count("polish_steps", polish_steps)
        self.exit_check_every = _check_count("exit_check_every", exit_check_every, minimum=1)
        for name, value in (("step_size", step_size), ("damping", damping), ("dt", dt),
                            ("max_duration", max_duration), ("g0", g0), ("beta", beta),
                            ("settle_speed", settle_speed)):
            check_positive(name, value)
        check_positive("min_duration", min_duration, allow_zero=True)
        self.step_size, self.damping = float(step_size), float(damping)
        self.dt, self.max_duration, self.min_duration = float(dt), float(max_duration), float(min_duration)
        self.g0, self.beta, self.settle_speed = float(g0), float(beta), float(settle_speed)
        self.early_exit = bool(early_exit)
        self.limit_aware = bool(limit_aware)
        self.finger, self.net = finger, net
        dtype = dtype or finger.lower.dtype
        device = device or finger.lower.device
        if q0 is None:
            from cortex_ik.protocol import default_start

            q0 = default_start(finger)
        q0 = as_float_tensor("q0", q0).to(dtype=dtype, device=device).reshape(-1)
        check_last_dim("q0", q0, finger.n_joints, "start joint angles, rad")
        check_finite("q0", q0)
        self.register_buffer("q0", q0)
        self.to(device=device, dtype=dtype)

    @staticmethod
    def _check_mode(mode: str) -> str:
        if mode not in MODES:
            raise ValueError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
        return mode

    @classmethod
    def from_checkpoint(cls, path: str | Path, *, urdf=None, device=None, dtype=None, **options) -> DirectIK:
        """The layer of a ``train/babble.py`` checkpoint.

        Args:
            path: the ``checkpoint.pt`` file.
            urdf: the robot file (default: the one the checkpoint names, else the shipped finger).
            device, dtype: where to build it (default: CPU, the dtype it was trained in).
            **options: keyword options of :class:`DirectIK` (``mode``, ``solve_steps``, ...).

        Raises:
            ValueError: missing, corrupt or foreign checkpoint, or a URDF other than the one it was trained on.
        """
        from cortex_ik.checkpoint import finger_and_net, load_checkpoint

        finger, net = finger_and_net(load_checkpoint(path), urdf=urdf, device=device, dtype=dtype)
        return cls(finger, net, device=device, dtype=dtype, **options)

    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return self.finger.n_joints

    # ----------------------------------------------------------------------------------------------------------
    def _inputs(self, target, q0) -> tuple[torch.Tensor, torch.Tensor, bool]:
        dtype, device = self.q0.dtype, self.q0.device
        target = as_float_tensor("target", target).to(dtype=dtype, device=device)
        check_last_dim("target", target, 3, "fingertip targets, metres")
        if target.ndim > 2:
            raise ValueError(f"target: expected shape (B, 3) or (3,), got {tuple(target.shape)}")
        single = target.ndim == 1
        target = target.reshape(-1, 3)
        n, batch = self.n_joints, target.shape[0]
        q0 = self.q0 if q0 is None else as_float_tensor("q0", q0).to(dtype=dtype, device=device)
        check_last_dim("q0", q0, n, "start joint angles, rad")
        if q0.ndim > 2 or (q0.ndim == 2 and q0.shape[0] not in (1, batch)):
            raise ValueError(f"q0: expected shape ({n},) or ({batch}, {n}), got {tuple(q0.shape)}")
        if not torch.compiler.is_compiling():  # a host sync: once per call, never inside the loop
            check_finite("target", target)
            check_finite("q0", q0)
        return target, self.finger.clamp(q0.expand(batch, n)), single

    def _polish(self, q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """One exact Gauss–Newton step q + Jᵀ(JJᵀ + λ²I)⁻¹ (x_T − FK(q)), clamped."""
        x, jac = self.finger.fk_and_jacobian(q)  # (B, 3), (B, 3, n)
        eye = torch.eye(3, dtype=q.dtype, device=q.device)
        jjt = jac @ jac.transpose(-1, -2) + self.damping**2 * eye  # (B, 3, 3)
        y = torch.linalg.solve(jjt, (target - x)[..., None])  # (B, 3, 1)
        return self.finger.clamp(q + (jac.transpose(-1, -2) @ y)[..., 0])

    def _solve(self, q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        for _ in range(self.solve_steps):
            err = target - self.finger.fk(q)  # (B, 3)
            q = self.finger.clamp(q + self.step_size * (self.net(q) @ err[..., None])[..., 0])
        for _ in range(self.polish_steps):
            q = self._polish(q, target)
        return q

    def _movement(self, q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        # The loop of cortex_ik.reach.reach (closed loop, DIRECT controller), without storing the trajectory.
        dt = self.dt
        x = self.finger.fk(q)
        active = torch.ones_like(q[:, :1])  # (B, 1) 1 while moving, 0 once settled
        n_steps = max(1, round(self.max_duration / dt))
        check = self.early_exit and not torch.compiler.is_compiling()
        limited = LimitAware(self.net, self.finger) if self.limit_aware else None
        for k in range(n_steps):
            t = k * dt
            command = go_signal(t, g0=self.g0, beta=self.beta) * (target - x)  # (B, 3)
            if limited is not None:
                dq = limited.rate(q, command) * dt  # (B, n)
            else:
                dq = (self.net(q) @ command[..., None])[..., 0] * dt  # (B, n)
            q_next = self.finger.clamp(q + dq * active)
            x_next = self.finger.fk(q_next)
            if t + dt >= self.min_duration:
                moving = (x_next - x).detach().norm(dim=-1, keepdim=True) / dt >= self.settle_speed
                active = active * moving.to(active.dtype)
            q, x = q_next, x_next
            if check and (k + 1) % self.exit_check_every == 0 and not bool(active.any()):
                break
        return q

    def _implicit(self, q_star: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """q* + G(JG)⁻¹(x_T − FK(q*)) with q* held fixed: ∂q/∂x = G(JG)⁻¹, a right inverse of J."""
        q_star = q_star.detach()
        x, jac = self.finger.fk_and_jacobian(q_star)
        g = self.net(q_star)  # (B, n, 3)
        y = torch.linalg.solve(jac @ g, (target - x)[..., None])  # (B, 3, 1)
        return self.finger.clamp(q_star + (g @ y)[..., 0])

    def forward(self, target, q0=None, *, mode: str | None = None) -> torch.Tensor:
        """Joint angles that put the fingertip on ``target``.

        Args:
            target: (B, 3) or (3,) fingertip targets, metres, root frame.
            q0: (n,) or (B, n) start postures, rad (default: the ``q0`` buffer).
            mode: ``"solve"`` or ``"movement"`` (default: the module's ``mode``).

        Returns:
            (B, n) joint angles, rad, inside the joint limits ((n,) for a (3,) target). An unreachable
            target gives the finite posture the loop stops at.

        Raises:
            ValueError: wrong shape, non-finite values, or an unknown mode.
        """
        mode = self.mode if mode is None else self._check_mode(mode)
        target, q, single = self._inputs(target, q0)
        run = self._solve if mode == "solve" else self._movement
        if self.gradient == "implicit":
            with torch.no_grad():
                q = run(q, target)
            q = self._implicit(q, target)
        else:
            q = run(q, target)
        return q[0] if single else q

    def extra_repr(self) -> str:
        return (f"mode={self.mode!r}, solve_steps={self.solve_steps}, polish_steps={self.polish_steps}, "
                f"gradient={self.gradient!r}")
