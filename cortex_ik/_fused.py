"""The solve of :class:`cortex_ik.ik.DirectIK` for small batches on the CPU, fused into a few NumPy operations.

Streaming runs the layer one frame at a time (B = 1, warm-started from the last answer). At that size the cost is
per-operation overhead, not arithmetic: the torch solve issues about 90 kernels a step (FK, the network's factored
form, the damped solves of the polish), each a few microseconds of dispatch on tensors of 5 × 3 × 3 numbers.
This module runs the *same* iteration — the same formulas, the same order, the same clamps and active set — on
NumPy arrays, where an operation on arrays this small costs about a microsecond, with fewer operations:

* each joint's homogeneous transform, its fixed offset folded in, as one product: [R_j exp(q K_j) | t_j] =
  [1, sin q, 1 − cos q] @ [[R_j | t_j], [R_j K_j | 0], [R_j K_j² | 0]] (Rodrigues), so the tip needs one product
  per joint and the running frames one each;
* the Jacobian from the running frames and the tip, in three stacked products;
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


# The reductions of the loop, as ufunc reductions: the ndarray methods add a Python wrapper of about a microsecond
# each, a tenth of a streamed frame's solve over its dozen reductions.
def _sum_last(a: np.ndarray) -> np.ndarray:
    return np.add.reduce(a, -1)


def _max(a: np.ndarray) -> float:
    return np.maximum.reduce(a, None)


def _any(a: np.ndarray) -> bool:
    return np.logical_or.reduce(a, None)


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
        # Joint-major arrays, (P', 1, F, ...): joint j's slice of every array is one contiguous (B, F, ...) block.
        # Joint j's homogeneous transform T_j = [R_j exp(q K_j) | t_j] = [1, sin q, 1 − cos q] @ basis_j, with
        # basis_j the rows [R_j | t_j], [R_j K_j | 0] and [R_j K_j² | 0] of 4 × 4 numbers each (Rodrigues, the
        # offset R_j folded in), so every joint's transform is one product
        r = rot[:, :n_path] if rotates else np.broadcast_to(np.eye(3, dtype=rot.dtype), skew.shape)
        basis = np.zeros((n_f, n_path, 3, 4, 4), dtype=rot.dtype)
        basis[:, :, 0, :3, :3], basis[:, :, 0, :3, 3], basis[:, :, 0, 3, 3] = r, pos[:, :n_path], 1.0
        basis[:, :, 1, :3, :3], basis[:, :, 2, :3, :3] = r @ skew, r @ skew2

        def joint_major(a: np.ndarray) -> np.ndarray:
            return np.ascontiguousarray(np.moveaxis(a, 1, 0)[:, None])

        self.basis = joint_major(basis.reshape(n_f, n_path, 3, 16))  # (P', 1, F, 3, 16)
        tip = np.concatenate((pos[:, -1], np.ones((n_f, 1), dtype=rot.dtype)), -1)  # (F, 4): [tip offset, 1]
        self.tip_h = tip[None, :, :, None]  # (1, F, 4, 1)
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
    def _transforms(self, q: np.ndarray) -> np.ndarray:
        """(B, F, W) → (P', B, F, 4, 4) every path joint's T_j = [R_j exp(q_j K_j) | t_j], joint-major."""
        if self.mimic is not None:
            q = (q[:, :, None, :] @ self.mimic)[:, :, 0] + self.mimic_offset  # (B, F, P') path angles
        qp = q.transpose(2, 0, 1)  # (P', B, F)
        coef = np.empty((*qp.shape, 1, 3), dtype=q.dtype)
        coef[..., 0, 0] = 1.0
        coef[..., 0, 1] = np.sin(qp)
        coef[..., 0, 2] = 1.0 - np.cos(qp)
        return (coef @ self.basis).reshape(*qp.shape, 4, 4)

    def tip(self, q: np.ndarray) -> np.ndarray:
        """(B, F, W) → (B, F, 3) fingertips: T_0 ⋯ T_{P'−1} applied to the tip, from the tip back."""
        t = self._transforms(q)
        v = self.tip_h
        for j in range(self.n_path - 1, -1, -1):
            v = t[j] @ v
        return v[..., :3, 0]  # (B, F, 3): t carries the batch axis

    def tip_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(B, F, W) → fingertips (B, F, 3) and Jacobians (B, F, 3, W).

        With H_j = T_0 ⋯ T_j (rotation F_j = M_0 ⋯ M_j, origin o_j) and p the tip, ∂p/∂q_j = F_j K_j v_{j+1}, where
        v_{j+1} = F_jᵀ (p − o_j) is the tip in joint j's child frame: the running products H_j and three stacked
        products — the same Jacobian as ``ChainGeometry.tip_and_jacobian``, in fewer operations.
        """
        t = self._transforms(q)  # (P', B, F, 4, 4)
        frames = np.empty(t.shape, dtype=t.dtype)  # frames[j] = H_j
        frame = frames[0] = t[0]
        for j in range(1, self.n_path):
            frame = frames[j] = frame @ t[j]
        p = frame @ self.tip_h  # (B, F, 4, 1)
        rot = frames[..., :3, :3]
        beyond = rot.swapaxes(-1, -2) @ (p[..., :3, :] - frames[..., :3, 3:])  # (P', B, F, 3, 1) v_{j+1}
        jac = (rot @ (self.skew @ beyond))[..., 0].transpose(1, 2, 3, 0)  # (B, F, 3, P')
        if self.mimic is not None:
            jac = jac @ self.mimic_t
        return p[..., :3, 0], jac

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
            e2 = _sum_last(err * err)
            if reach2:
                worst = _max(e2)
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
            if jac is None:  # else step 0 handed off: it formed J at this q and measured its tip (err, e2, worst)
                x, jac = self.tip_and_jacobian(q)
                err = target - x
                e2 = _sum_last(err * err)
                worst = _max(e2)
            if tol2 and not checked:
                if worst <= tol2:
                    return q, True
                done = e2 <= tol2
            dq = self._damped(jac, err)
            if tol2:
                dq[done] = 0.0
            moved = q + dq
            if _any((moved < lower) | (moved > upper)):  # else nothing is blocked, nothing clamps
                blocked = ((q <= lower) & (dq < 0)) | ((q >= upper) & (dq > 0))
                if _any(blocked):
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
                e2 = _sum_last(err * err)
                if _max(e2) <= tol2:
                    return q, True
                done, checked = e2 <= tol2, True
        return q, False
