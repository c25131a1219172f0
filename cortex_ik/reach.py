"""GO-gated reaching: the DIRECT controller and its like-for-like baselines.

The spatial difference vector (target − fingertip, the visual signal) is mapped to a joint rotation
by a controller's matrix G(θ) and gated by a GO signal that rises from zero (VITE,
Bullock & Grossberg 1988):

    g(t) = g0 · t² / (β + t²)                                            (GO signal)
    dθ  = g(t) · G(θ) (x_T − x(θ)) · dt,   θ clamped to the joint limits  (closed loop)

Where joints rest on a limit and the plan pushes them further out, the step is re-planned over the joints
that can still move (:class:`cortex_ik.limits.LimitAware`, on by default for every controller alike).

Time is simulated seconds. The same loop takes the learned DIRECT map, the Moore–Penrose
pseudoinverse J⁺ of the forward-kinematics Jacobian, or damped least squares
Jᵀ(JJᵀ + λ²I)⁻¹, so every comparison is like for like. In *open loop* the spatial direction is
planned once at the start, d = x_T − x(0), and executed without visual feedback:
dθ = G(θ) · d · ṡ(t) dt with ṡ = g / ∫g, so a perfect inverse map lands exactly on the target and
the end error measures the map itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from cortex_ik._validate import NonFiniteError, as_float_tensor, check_finite, check_last_dim, check_positive
from cortex_ik.kinematics import Finger

__all__ = [
    "ReachResult",
    "go_signal",
    "reach",
    "DirectController",
    "PinvController",
    "DLSController",
    "DLS_DAMPING_M",
    "REACHED_TOL_MM",
]

#: Damped-least-squares damping λ in metres (J is in m/rad): small beside the finger's
#: ~0.1 m reach, so away from singularities DLS ≈ J⁺, yet it bounds ‖G‖ ≤ 1/(2λ) rad/m.
DLS_DAMPING_M = 0.005
#: A target counts as reached when the final fingertip error is within this many millimetres.
REACHED_TOL_MM = 0.1


#: GO-signal gain g0, 1/s, and rise constant β, s². Chosen by measurement (18 centre-out reaches, learned
#: map): speed peaks at 0.41–0.43 of the movement time (a bell, not the 0.33 of a fast-rising GO), every
#: profile single-peaked, movements settle in 0.66–0.77 s, errors ≤ 0.001 mm.
GO_GAIN = 40.0
GO_RISE = 0.2


def go_signal(t: torch.Tensor | float, *, g0: float = GO_GAIN, beta: float = GO_RISE):
    """VITE's GO signal g(t) = g0·t²/(β + t²), in 1/s; t in seconds."""
    return g0 * t * t / (beta + t * t)


class DirectController:
    """G(θ) from a trained :class:`~cortex_ik.direct.DirectNet`."""

    name = "direct"

    def __init__(self, net):
        if not callable(net):
            raise ValueError(f"net: expected a DirectNet (a callable q -> G(q)), got {type(net).__name__}")
        self.net = net

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        return self.net(q)  # (B, n, 3)


class PinvController:
    """G(θ) = J⁺(θ), the Moore–Penrose pseudoinverse of the positional Jacobian."""

    name = "pinv"

    def __init__(self, finger: Finger):
        if not isinstance(finger, Finger):
            raise ValueError(f"finger: expected a Finger, got {type(finger).__name__}")
        self.finger = finger

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        return torch.linalg.pinv(self.finger.jacobian(q))  # (B, n, 3)


class DLSController:
    """G(θ) = Jᵀ(JJᵀ + λ²I)⁻¹, damped least squares with damping λ metres (default :data:`DLS_DAMPING_M`)."""

    name = "dls"

    def __init__(self, finger: Finger, damping: float = DLS_DAMPING_M):
        check_positive("damping", damping)
        if not isinstance(finger, Finger):
            raise ValueError(f"finger: expected a Finger, got {type(finger).__name__}")
        self.finger = finger
        self.damping = float(damping)

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        jac = self.finger.jacobian(q)  # (B, 3, n)
        eye = torch.eye(jac.shape[-2], dtype=jac.dtype, device=jac.device)
        jjt = jac @ jac.transpose(-1, -2) + self.damping**2 * eye  # (B, 3, 3)
        return torch.linalg.solve(jjt, jac).transpose(-1, -2)  # (B, n, 3)


@dataclass
class ReachResult:
    """Trajectories and outcome of a batch of reaches.

    Attributes:
        t: (T,) times, s (t[0] = 0 is the start).
        q: (T, B, n) joint angles, rad; a finger that settled early holds its final posture.
        x: (T, B, 3) fingertip positions, metres.
        target: (B, 3) targets, metres.
        error_mm: (B,) final fingertip–target distance, mm.
        reached: (B,) bool, ``error_mm <= tol_mm``.
        steps: (B,) integration steps until the finger settled (or the maximum).
        peak_joint_speed: (B,) largest absolute joint angular velocity over the movement, rad/s.
    """

    t: torch.Tensor
    q: torch.Tensor
    x: torch.Tensor
    target: torch.Tensor
    error_mm: torch.Tensor
    reached: torch.Tensor
    steps: torch.Tensor
    peak_joint_speed: torch.Tensor

    @property
    def final_q(self) -> torch.Tensor:
        """(B, n) final joint angles, rad."""
        return self.q[-1]

    @property
    def final_x(self) -> torch.Tensor:
        """(B, 3) final fingertip positions, metres."""
        return self.x[-1]


def _controller_error(controller) -> ValueError:
    name = getattr(controller, "name", type(controller).__name__)
    return ValueError(f"controller: {name!r} produced NaN/inf joint rotations (a network with non-finite weights?)")


def _check_controller_output(gain, batch: int, n: int) -> None:
    if not isinstance(gain, torch.Tensor) or tuple(gain.shape) != (batch, n, 3):
        got = tuple(gain.shape) if isinstance(gain, torch.Tensor) else type(gain).__name__
        raise ValueError(f"controller: expected a ({batch}, {n}, 3) matrix G(q) for a ({batch}, {n}) q, got {got}")


def reach(
    finger: Finger,
    controller,
    target,
    q0=None,
    *,
    dt: float = 0.005,
    max_duration: float = 1.5,
    min_duration: float = 0.3,
    g0: float = GO_GAIN,
    beta: float = GO_RISE,
    settle_speed: float = 1e-5,
    open_loop: bool = False,
    tol_mm: float = REACHED_TOL_MM,
    limit_aware: bool = True,
) -> ReachResult:
    """Reach a batch of targets with a GO-gated controller (see the module docstring).

    Args:
        finger: the kinematic chain (its dtype and device are used throughout).
        controller: callable (B, n) joint angles → (B, n, 3) matrix G; e.g. :class:`DirectController`,
            :class:`PinvController`, :class:`DLSController`.
        target: (B, 3) or (3,) targets, metres.
        q0: (n,) or (B, n) start posture, rad (default: the protocol's q0 for a 4-joint finger,
            otherwise the middle of the joint range).
        dt: integration step, s.
        max_duration: the longest movement, s (open loop: its exact duration).
        min_duration: a closed-loop movement cannot settle before this time, s (the GO signal starts at 0).
        g0, beta: GO signal gain (1/s) and rise constant (s²).
        settle_speed: a closed-loop finger has settled once its fingertip moves slower than this, m/s.
        open_loop: plan the spatial direction once at the start; no visual feedback.
        tol_mm: the reached tolerance on the final error, mm.
        limit_aware: wrap the controller in :class:`cortex_ik.limits.LimitAware` (default), so joints blocked
            at a limit do not stall the others (e.g. stretching out toward the singular region); away from the
            limits the movement is bit for bit the plain controller's. A controller with a ``rate`` method is
            used as it is.

    Returns:
        :class:`ReachResult`. Unreachable targets are not errors: the finger stops against its limits
        and the result reports ``reached=False`` with finite numbers.

    Raises:
        ValueError: a non-finite or wrongly shaped target or q0, a bad option, a controller that returns
            the wrong shape, or one whose output drove the finger to NaN/inf.
    """
    if not isinstance(finger, Finger):
        raise ValueError(f"finger: expected a Finger, got {type(finger).__name__}")
    if not callable(controller):
        raise ValueError(f"controller: expected a callable q -> G(q), got {type(controller).__name__}")
    for name, value in (("dt", dt), ("max_duration", max_duration), ("g0", g0), ("beta", beta),
                        ("settle_speed", settle_speed), ("tol_mm", tol_mm)):
        check_positive(name, value)
    check_positive("min_duration", min_duration, allow_zero=True)
    dtype, device = finger.lower.dtype, finger.lower.device
    target = as_float_tensor("target", target).to(dtype=dtype, device=device)
    check_last_dim("target", target, 3, "fingertip targets, metres")
    if target.ndim > 2:
        raise ValueError(f"target: expected shape (B, 3) or (3,), got {tuple(target.shape)}")
    check_finite("target", target)
    target = target.reshape(-1, 3)
    batch, n = target.shape[0], finger.n_joints
    if q0 is None:
        from cortex_ik.protocol import default_start  # lazy: protocol is data, reach is mechanism

        q0 = default_start(finger)
    q0 = as_float_tensor("q0", q0).to(dtype=dtype, device=device)
    check_last_dim("q0", q0, n, "start joint angles, rad")
    if q0.ndim > 2 or (q0.ndim == 2 and q0.shape[0] not in (1, batch)):
        raise ValueError(f"q0: expected shape ({n},) or ({batch}, {n}), got {tuple(q0.shape)}")
    check_finite("q0", q0)
    named = controller  # errors name the caller's controller, not the wrapper
    if limit_aware and not hasattr(controller, "rate"):
        from cortex_ik.limits import LimitAware  # lazy: limits imports this module

        controller = LimitAware(controller, finger)

    q = finger.clamp(q0.expand(batch, n))
    x = finger.fk(q)
    n_steps = max(1, round(max_duration / dt))
    direction = target - x  # (B, 3), used in open loop
    if open_loop:
        times = torch.arange(n_steps, dtype=dtype, device=device) * dt
        rate = go_signal(times, g0=g0, beta=beta)
        rate = rate / (rate.sum() * dt)  # ṡ(t), integrates to 1 over the movement
    active = torch.ones(batch, dtype=torch.bool, device=device)
    steps = torch.zeros(batch, dtype=torch.long, device=device)
    peak = torch.zeros(batch, dtype=dtype, device=device)
    qs, xs = [q], [x]
    try:
        for k in range(n_steps):
            t = k * dt
            if open_loop:
                command = direction * rate[k]  # (B, 3), m/s along the planned line
            else:
                command = go_signal(t, g0=g0, beta=beta) * (target - x)  # (B, 3)
            if hasattr(controller, "rate"):  # limit-aware (cortex_ik.limits.LimitAware)
                if k == 0:
                    _check_controller_output(controller(q), batch, n)
                dq = controller.rate(q, command) * dt  # (B, n)
            else:
                gain = controller(q)  # (B, n, 3)
                if k == 0:
                    _check_controller_output(gain, batch, n)
                dq = (gain @ command[..., None])[..., 0] * dt  # (B, n)
            q_next = finger.clamp(q + dq * active[:, None])
            peak = torch.maximum(peak, ((q_next - q).abs() / dt).amax(-1))
            x_next = finger.fk(q_next)
            steps = steps + active
            if not open_loop and t + dt >= min_duration:
                moving = (x_next - x).norm(dim=-1) / dt >= settle_speed
                active = active & moving
            q, x = q_next, x_next
            qs.append(q)
            xs.append(x)
            if not open_loop and not bool(active.any()):
                break
    except NonFiniteError as exc:  # q0 and the target are finite, so the controller's output was not
        raise _controller_error(named) from exc
    t_all = torch.arange(len(qs), dtype=dtype, device=device) * dt
    error_mm = (target - x).norm(dim=-1) * 1000.0
    if not bool(torch.isfinite(error_mm).all() & torch.isfinite(peak).all()):  # one check, after the loop
        raise _controller_error(named)
    return ReachResult(
        t=t_all,
        q=torch.stack(qs),
        x=torch.stack(xs),
        target=target,
        error_mm=error_mm,
        reached=error_mm <= tol_mm,
        steps=steps,
        peak_joint_speed=peak,
    )
