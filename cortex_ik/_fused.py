"""The solve of :class:`cortex_ik.ik.DirectIK` for small batches on the CPU, fused into a few NumPy operations.

Streaming runs the layer one frame at a time (B = 1, warm-started from the last answer). At that size the cost is
per-operation overhead, not arithmetic: the torch solve issues about 90 kernels a step (FK, the network's factored
form, the damped solves of the polish), each a few microseconds of dispatch on tensors of 5 × 3 × 3 numbers.
This module runs the *same* iteration — the same formulas, the same order, the same clamps and active set — on
NumPy arrays, where an operation on arrays this small costs about a microsecond, with fewer operations:

* the chain's rotations with the fixed offset folded in, R_j exp(q K_j) = R_j + sin q (R_j K_j) + (1 − cos q)
  (R_j K_j²), so the tip needs one product per joint;
* the Jacobian's cross products written out;
* the active set's second damped solve only when some joint is blocked (the torch form always runs it, masking
  nothing when nothing is blocked — the same numbers);
* the convergence test after a polish step reads the tip alone, not the tip and the Jacobian.

The answer equals the torch solve's to rounding where the solve converges (tested to 1e-12 rad); for targets
out of reach the iteration does not converge and rounding differences grow (up to ~1e-5 rad), as they do
between torch batches of different sizes. :class:`FusedSolve` is built once per set of parameters and rebuilt
when the network's or the plant's tensors change (their version counters), so training the network between calls
is safe. It runs only without autograd (``torch.no_grad``/``inference_mode``): the torch
solve is the differentiable one.
"""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["FusedSolve", "FUSED_MAX_BATCH"]

#: κ, 1/m, of the convergence guess e' ≈ κ e² after a Gauss–Newton step (fingers of a few centimetres: about 30).
_CURVATURE = 30.0
#: Batches up to this many frames take the fused solve (larger ones are arithmetic-bound: torch's batched kernels win).
FUSED_MAX_BATCH = 16


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().cpu().numpy().copy()


def _holder(module, name: str) -> dict:
    """The dict of ``module`` (parameters or buffers) that holds tensor ``name``."""
    for store in (module._parameters, module._buffers):
        if name in store:
            return store
    raise AttributeError(f"{type(module).__name__} holds no tensor {name!r}")


class _Watch:
    """Tells whether tensors copied from modules are still those modules' tensors, unchanged.

    Each is checked by identity in its module's own dict and by version counter (bumped by every in-place write:
    an optimiser step, ``load_state_dict``, ``Tool``/``Growth`` editing the link offsets); moving a module
    (``.to``) replaces its tensors. Cheaper than reading them back through ``nn.Module.__getattr__``.
    """

    def __init__(self, pairs):
        self.entries = [(_holder(m, name), name, getattr(m, name)) for m, name in pairs]
        self.versions = [t._version for _, _, t in self.entries]

    def current(self) -> bool:
        for (store, name, tensor), version in zip(self.entries, self.versions, strict=True):
            if store.get(name) is not tensor or tensor._version != version:
                return False
        return True


class FusedSolve:
    """The DIRECT + Gauss–Newton solve of one plant and network on NumPy arrays (see the module docstring).

    Args:
        plant: a fast :class:`~cortex_ik.kinematics.Finger` or a :class:`~cortex_ik.hand.Hand` on the CPU.
        net: its shared-context :class:`~cortex_ik.direct.DirectNet`, with one output row per joint slot.
        step_size: α of the DIRECT steps. damping: λ of the polish, metres.

    Postures are (B, F, W) padded arrays (F = 1 for a finger), targets (B, F, 3).
    """

    def __init__(self, plant, net, *, step_size: float, damping: float):
        geo = plant.geometry
        # the network's parameters, the joint limits and the link offsets (which Tool and Growth edit in place;
        # the other geometry buffers change only by moving, and then the offsets move too)
        self._watch = _Watch([(net, "mu"), (net, "raw_sigma"), (net, "w"), (net, "z"), (plant, "lower"),
                              (plant, "upper"), (geo, "pos")])
        self.plant, self.net, self.geometry = plant, net, geo
        self.step_size, self.damping = float(step_size), float(damping)
        with torch.no_grad():
            factors = [_np(f) for f in net._factors()]
        inv2, mu_inv2, mu2, a, zs = factors  # (F, n, K), (F, n, K), (F, 1, K), (F, K, U·3), (F, K, n·U·3)
        # log A = [θ², θ] @ quad + bias, and [G₀ | H] = φ @ [a | zs] in one product each
        self.quad = np.concatenate((-0.5 * inv2, mu_inv2), axis=1)  # (F, 2n, K)
        self.bias = -0.5 * mu2
        self.blend = np.concatenate((a, zs), axis=-1)  # (F, K, U·3 + n·U·3)
        self.n_joints, self.n_cols = inv2.shape[1], a.shape[-1]
        n_f, n_path = geo.axis.shape[0], geo.axis.shape[1]
        rot, pos = _np(geo.rot), _np(geo.pos)
        skew, skew2 = _np(geo.skew), _np(geo.skew2)
        self.n_fingers, self.n_path = n_f, n_path
        self.lower = _np(plant.lower).reshape(n_f, -1)
        self.upper = _np(plant.upper).reshape(n_f, -1)
        self.width = self.lower.shape[-1]
        rotates = bool(geo.rotates)
        # Joint-major copies, (P', 1, F, ...): joint j's slice of every array is one contiguous (B, F, ...) block.
        # tip: v ← (R_j + s RK_j + c RK2_j) v + t_j, from the tip back (the offset R_j folded into the rotation)
        r = rot[:, :n_path] if rotates else np.broadcast_to(np.eye(3, dtype=rot.dtype), skew.shape)

        def joint_major(a: np.ndarray) -> np.ndarray:
            return np.ascontiguousarray(np.moveaxis(a, 1, 0)[:, None])

        self.r, self.rk, self.rk2 = joint_major(r), joint_major(r @ skew), joint_major(r @ skew2)  # (P', 1, F, 3, 3)
        self.pos_col = joint_major(pos[..., None])  # (P, 1, F, 3, 1), the tip's offset last
        self.tip_col = self.pos_col[-1]  # (1, F, 3, 1)
        self.skew = joint_major(skew)  # K_j = [a_j]×, for the Jacobian's K_j v_{j+1}
        self.eye = np.eye(3, dtype=rot.dtype)
        if geo.mimic_map_t is not None:
            self.mimic, self.mimic_offset = _np(geo.mimic_map_t), _np(geo.mimic_offset)[:, 0]  # (F, W, P'), (F, P')
            self.mimic_t = self.mimic.swapaxes(-1, -2).copy()  # (F, P', W)
        else:
            self.mimic = None
        mask = getattr(plant, "joint_mask", None)
        self.item = (*plant.chain_shape, 3)  # one frame's target shape
        self.n_actuated = len(plant.joint_names)
        self.slots = (np.flatnonzero(_np(mask).reshape(-1)) if mask is not None
                      else np.arange(self.width))  # flat (F·W) slot of each actuated joint
        self.damping2 = float(damping) ** 2
        self.n_rows = self.n_cols // 3

    def serves(self, plant, net, step_size: float, damping: float) -> bool:
        """Whether this solve is still that of ``plant`` and ``net`` as they are now (nothing moved or changed)."""
        return (plant is self.plant and net is self.net and plant._modules.get("geometry") is self.geometry
                and step_size == self.step_size and damping == self.damping and self._watch.current())

    # ---------------------------------------------------------------------------------------- kinematics
    def _rotations(self, q: np.ndarray) -> np.ndarray:
        """(B, F, W) → (P', B, F, 3, 3) every path joint's M_j = R_j exp(q_j K_j), joint-major."""
        if self.mimic is not None:
            q = (q[:, :, None, :] @ self.mimic)[:, :, 0] + self.mimic_offset  # (B, F, P') path angles
        qp = q.transpose(2, 0, 1)[..., None, None]  # (P', B, F, 1, 1)
        return self.r + np.sin(qp) * self.rk + (1.0 - np.cos(qp)) * self.rk2

    def tip(self, q: np.ndarray) -> np.ndarray:
        """(B, F, W) → (B, F, 3) fingertips."""
        m = self._rotations(q)
        v, pos = self.tip_col, self.pos_col
        for j in range(self.n_path - 1, -1, -1):
            v = m[j] @ v + pos[j]
        return v[..., 0]  # (B, F, 3): m carries the batch axis

    def tip_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(B, F, W) → fingertips (B, F, 3) and Jacobians (B, F, 3, W).

        With M_j = R_j exp(q_j K_j) and v_j = M_j v_{j+1} + t_j the tip in joint j's parent frame (v_0 the tip),
        ∂p/∂q_j = M_0 ⋯ M_j K_j v_{j+1}: the backward pass of :meth:`tip`, the running products M_0 ⋯ M_j, and
        two stacked products — the same Jacobian as ``ChainGeometry.tip_and_jacobian``, in fewer operations.
        """
        m = self._rotations(q)  # (P', B, F, 3, 3)
        n_path = self.n_path
        beyond = np.empty((*m.shape[:-1], 1), dtype=m.dtype)  # beyond[j] = v_{j+1}
        frames = np.empty(m.shape, dtype=m.dtype)  # frames[j] = M_0 ⋯ M_j
        v, pos = self.tip_col, self.pos_col
        for j in range(n_path - 1, -1, -1):
            beyond[j] = v
            v = m[j] @ v + pos[j]
        frame = frames[0] = m[0]
        for j in range(1, n_path):
            frame = frames[j] = frame @ m[j]
        jac = (frames @ (self.skew @ beyond))[..., 0].transpose(1, 2, 3, 0)  # (B, F, 3, P')
        if self.mimic is not None:
            jac = jac @ self.mimic_t
        return v[..., 0], jac

    # --------------------------------------------------------------------------------------------- network
    def gain(self, q: np.ndarray) -> np.ndarray:
        """G(θ), (B, F, W) → (B, F, W, 3): the factored form of equation (3), as ``DirectNet._g_factored``."""
        qf = q.swapaxes(0, 1)  # (F, B, n)
        log_a = np.concatenate((qf * qf, qf), axis=-1) @ self.quad + self.bias  # (F, B, K)
        phi = np.exp(log_a - log_a.max(-1, keepdims=True))
        out = (phi @ self.blend) / phi.sum(-1, keepdims=True)  # (F, B, U·3 + n·U·3)
        u3 = self.n_cols
        g = out[..., :u3] + (qf[..., None, :] @ out[..., u3:].reshape(self.n_fingers, -1, self.n_joints, u3))[..., 0, :]
        return g.swapaxes(0, 1).reshape(q.shape[0], self.n_fingers, self.n_rows, 3)

    # ----------------------------------------------------------------------------------------------- solve
    def _clamp(self, q: np.ndarray) -> np.ndarray:
        return np.maximum(np.minimum(q, self.upper), self.lower)

    def _damped(self, jac: np.ndarray, err: np.ndarray) -> np.ndarray:
        jt = jac.swapaxes(-1, -2)
        jjt = jac @ jt + self.damping2 * self.eye
        return (jt @ np.linalg.solve(jjt, err[..., None]))[..., 0]

    def solve_flat(self, q: np.ndarray, target: np.ndarray, solve_steps: int, polish_steps: int,
                   tol: float, handoff: float = 0.0) -> np.ndarray:
        """:meth:`solve` from and to flat (B, n) or (1, n) actuated angles (joint-name order): padded, clamped to the
        limits, solved, packed. Returns a new (B, n) array and :meth:`solve`'s convergence flag."""
        n_b = target.shape[0]
        padded = np.zeros((n_b, self.n_fingers * self.width), dtype=q.dtype)
        padded[:, self.slots] = q
        q = self._clamp(padded.reshape(n_b, self.n_fingers, self.width))
        out, converged = self.solve(q, target, solve_steps, polish_steps, tol, handoff)
        return np.ascontiguousarray(out.reshape(n_b, -1)[:, self.slots]), converged

    def solve(self, q: np.ndarray, target: np.ndarray, solve_steps: int, polish_steps: int,
              tol: float, handoff: float = 0.0) -> tuple[np.ndarray, bool]:
        """:meth:`DirectIK._solve`: ``solve_steps`` DIRECT steps, then ``polish_steps`` Gauss–Newton steps; a finger
        whose tip is within ``tol`` metres takes no further step, and the loop ends once every finger's is
        (``tol`` = 0: every step runs); with two or more polish steps to come, one within ``handoff`` takes no
        DIRECT step. Returns the postures and whether every fingertip ended within ``tol`` (False also where
        that was not tested: ``tol`` = 0, or the last step left it untested)."""
        tol2 = tol * tol
        reach2 = max(handoff * handoff if polish_steps >= 2 else 0.0, tol2)  # DIRECT steps only beyond this
        done = None  # (B, F): fingertips within tol, which take no further step
        jac = None  # the Jacobian at the current q, where already formed
        for step in range(solve_steps):
            if step == 0 and reach2 and polish_steps:  # a warm start hands off at once: form J for the polish
                x, jac = self.tip_and_jacobian(q)
            else:
                x = self.tip(q)
            err = target - x
            e2 = (err * err).sum(-1)
            if reach2:
                worst = e2.max()
                if worst <= tol2:
                    return q, True
                if worst <= reach2:
                    break
                close = e2 <= reach2
            dq = self.step_size * (self.gain(q) @ err[..., None])[..., 0]
            if reach2:
                dq[close] = 0.0
            q, jac = self._clamp(q + dq), None
        checked = False  # whether `done` is already that of the current q (tested after the last step)
        lower, upper = self.lower, self.upper
        for k in range(polish_steps):
            if jac is None:
                x, jac = self.tip_and_jacobian(q)
            err = target - x
            e2 = (err * err).sum(-1)
            worst = e2.max()
            if tol2 and not checked:
                if worst <= tol2:
                    return q, True
                done = e2 <= tol2
            dq = self._damped(jac, err)
            if tol2:
                dq[done] = 0.0
            moved = q + dq
            if ((moved < lower) | (moved > upper)).any():  # else nothing is blocked, nothing clamps
                blocked = ((q <= lower) & (dq < 0)) | ((q >= upper) & (dq > 0))
                if blocked.any():
                    dq = self._damped(jac * ~blocked[..., None, :], err)
                    if tol2:
                        dq[done] = 0.0
                moved = self._clamp(q + dq)
            q, jac, checked = moved, None, False
            # Test the new tip now (cheap: no Jacobian) only where Gauss–Newton's quadratic convergence says it has
            # probably converged, e' ≈ κ e²; otherwise the next step's tip and Jacobian test it. Either way the same
            # fingers stop at the same posture: this only picks which pass measures the tip.
            if tol2 and k + 1 < polish_steps and _CURVATURE * float(worst) <= tol:
                err = target - self.tip(q)
                e2 = (err * err).sum(-1)
                if e2.max() <= tol2:
                    return q, True
                done, checked = e2 <= tol2, True
        return q, False
