"""DirectIK: the trained DIRECT networks as a batched, differentiable inverse-kinematics layer.

``q = DirectIK(finger, net)(target)`` maps (B, 3) fingertip targets to (B, n) joint angles by running the
network inside a closed loop; ``DirectIK(hand, hand_net)(targets)`` maps whole-hand frames (B, F, 3), one target
per fingertip in ``layer.tips`` order, to (B, n) angles of every actuated joint in ``layer.joint_names`` order, all
fingers in one call. Two modes:

* ``"solve"`` (default), for speed: the fixed-point iteration

      q ← clamp(q + α G(q) (x_T − FK(q)))                                   (Newton-like step)

  for ``solve_steps`` steps (α = ``step_size``). Since G ≈ J⁺ the error contracts by about ‖I − J G‖ per
  step (≈ 0.4 for a trained model), so a dozen steps take a 15 mm reach below 0.01 mm. Optionally
  ``polish_steps`` exact Gauss–Newton steps q ← clamp(q + J⁺(q)(x_T − FK(q))) finish the job with the
  finger's own Jacobian; with ``polish_steps > 0`` the layer is a *hybrid* (learned map, then exact steps).
  A finger within ``handoff`` of its target goes straight to the exact steps. Without autograd each finger stops
  once within ``tol``, and small CPU batches run the same iteration fused in NumPy (:mod:`cortex_ik._fused`),
  which is what makes frame-by-frame streaming fast.
  A cold call (no ``q0``) solves a finger that still misses its target again from the nearest postures of a
  fixed table (``restarts``): Gauss–Newton from one start can stop against a joint limit.
* ``"movement"``: the GO-gated reach of the paper (:func:`cortex_ik.reach.reach` with the DIRECT
  controller), dθ = g(t) G(θ)(x_T − x(θ)) dt, clamped, each finger freezing once it has settled; the result
  equals ``reach(finger, DirectController(net), target, q0, submovements=0).final_q``, one movement (the same
  :func:`cortex_ik.reach.rollout` and :class:`cortex_ik.reach.ReachSettings`). Slower (≈ 140–300 steps of 5 ms)
  but the trajectory is the human-like one of the model.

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

import copy
import math
from pathlib import Path

import numpy as np
import torch
from torch import nn

from cortex_ik._fused import FUSED_MAX_BATCH, FusedSolve
from cortex_ik._validate import as_float_tensor, check_finite, check_int, check_positive
from cortex_ik.controllers import damped_step
from cortex_ik.direct import DirectNet
from cortex_ik.reach import ReachSettings, _nearest_postures, check_targets, posture_memory, rollout

__all__ = ["DirectIK", "MODES", "GRADIENTS", "SOLVE_TOL_M", "HANDOFF_M", "RESTARTS", "RESTART_TOL_M", "RESTART_TABLE"]

#: Accepted ``mode`` values.
MODES = ("solve", "movement")
#: Accepted ``gradient`` values.
GRADIENTS = ("unrolled", "implicit")


#: Default ``tol`` of :class:`DirectIK`, metres: a solve without autograd stops once every fingertip is this close.
#: A tenth of the 0.01 mm the benchmarks count as solved (1 µm); the step that crosses it usually lands far below it,
#: since Gauss–Newton squares the error. Until 2026-12-21 it was 1e-8 m, which cost the Shadow hand a third exact
#: step on about a fifth of its fingers (mostly the thumb) for errors no benchmark counts; pass ``tol=1e-8`` for it.
SOLVE_TOL_M = 1e-6
#: Once this share of a hand batch's fingertips is within ``tol``, the remaining polish steps run finger by finger
#: on the fingers left (without autograd).
STRAGGLER_SHARE = 0.75
#: Default ``handoff`` of :class:`DirectIK`, metres: with polish steps to come, a finger this close to its target takes
#: no DIRECT step. From 1 mm one Gauss–Newton step leaves about 0.01 mm and the next about 1e-9 m.
HANDOFF_M = 1e-3
#: Default ``restarts`` of :class:`DirectIK`: solves again, from other postures, of a finger that misses its target.
RESTARTS = 2
#: A finger whose tip ends farther than this (metres; or than ``tol``, if larger) from its target is restarted: the
#: 0.01 mm that the benchmarks count as solved.
RESTART_TOL_M = 1e-5
#: Postures per finger in the table the restarts start from (a scrambled Sobol sample of each finger's joint box).
RESTART_TABLE = 2048


def _gather(out: torch.Tensor, rows: torch.Tensor | None, q: torch.Tensor) -> torch.Tensor:
    """Every frame's posture: ``out`` with the moving frames ``rows`` replaced by ``q`` (``q`` itself if all move)."""
    return q if rows is None else out.index_copy(0, rows, q)


def _any_finger(mask: torch.Tensor) -> torch.Tensor:
    """(B,) whether any finger of each frame is marked in a (B, *C) mask."""
    return mask.reshape(mask.shape[0], -1).any(1)


def _settled(plant, q: torch.Tensor, moved: torch.Tensor, jac: torch.Tensor, err: torch.Tensor, tol: float,
             done: torch.Tensor) -> torch.Tensor | None:
    """(b, *C) the fingers that need no tip test after a Gauss–Newton step from ``q`` (Jacobian ``jac``, error
    ``err`` there) to ``moved``: those already ``done`` (within ``tol``, not moved) and those the step provably put
    within ``tol``/2 of their targets, by the linearised error left, ‖err − J Δq‖, plus the chain's bound on the
    second-order term, ½ (Σₐ wₐ |Δqₐ|)² (:meth:`ChainGeometry.curvature`). Either would pass the tip test at
    ``moved``, so skipping it changes no answer. None if the plant has no chain geometry."""
    geometry = getattr(plant, "geometry", None)
    if geometry is None:
        return None
    dq = moved - q
    left = err - (jac @ dq[..., None])[..., 0]
    weight = geometry.curvature()  # (F, n)
    if dq.ndim == 2:  # a finger: (b, n)
        weight = weight[0]
    reach = (left * left).sum(-1).sqrt() + 0.5 * (dq.abs() * weight).sum(-1).square()
    return (reach <= 0.5 * tol) | done


def _shrink(left: torch.Tensor, out: torch.Tensor, rows: torch.Tensor | None, q: torch.Tensor, *tensors):
    """Set aside the frames none of whose fingers has a step ``left`` ((b, *C) bool, one host sync).

    Returns None when no frame has one, the same arguments when most still do (a gather costs more than the
    steps it saves), else (out, rows, q, *tensors) with the finished frames written into ``out`` and dropped
    from ``rows``, ``q`` and each of ``tensors`` (whose first axis is the frames').
    """
    moving = left.reshape(left.shape[0], -1).any(1)  # (b,)
    n_moving = int(moving.sum())
    if n_moving == 0:
        return None
    if n_moving > 0.75 * moving.shape[0]:
        return (out, rows, q, *tensors)
    out = _gather(out, rows, q)
    keep = moving.nonzero()[:, 0]
    rows = keep if rows is None else rows[keep]
    return (out, rows, q[keep], *(x[keep] for x in tensors))


class DirectIK(nn.Module):
    """Fingertip targets → joint angles through the learned DIRECT map (see the module docstring).

    Args:
        finger: the plant: a :class:`~cortex_ik.kinematics.Finger` (targets (B, 3)) or a
            :class:`~cortex_ik.hand.Hand` (targets (B, F, 3); a one-tip hand also takes (B, 3)).
        net: the trained :class:`~cortex_ik.direct.DirectNet` G(θ) of that plant (a hand network for a hand).
        q0: default start posture, rad: (n,) actuated angles in :attr:`joint_names` order (default: the protocol's
            start posture, :func:`cortex_ik.protocol.default_start`); held as the buffer ``q0``.
        mode: ``"solve"`` or ``"movement"`` (default for :meth:`forward`).
        solve_steps: DIRECT fixed-point steps in solve mode.
        polish_steps: exact Gauss–Newton (pseudoinverse) steps after them, solve mode (0 = pure DIRECT).
        step_size: α of the solve-mode DIRECT steps.
        damping: λ, metres, of the polishing steps Jᵀ(JJᵀ + λ²I)⁻¹ (tiny: it only guards exact singularity).
        tol: solve mode without autograd (``torch.no_grad``/``inference_mode``): stop as soon as every fingertip of
            the batch is within ``tol`` metres of its target (one host sync per step; 0 = run every step). With
            autograd every step runs, so the differentiated function is fixed; the two answers differ only below
            ``tol`` at the tip.
        handoff: solve mode with ``polish_steps`` ≥ 2: a finger whose tip is within ``handoff`` metres of its target
            takes no (further) DIRECT step and goes straight to the Gauss–Newton steps, two of which converge from
            there (a warm-started stream's frames start that close). 0 = every DIRECT step runs. With fewer polish
            steps, and in the pure DIRECT solve (``polish_steps=0``), every DIRECT step runs.
        restarts: cold solves (solve mode, ``polish_steps`` ≥ 2, a call without ``q0``, which starts from the
            layer's own): a finger whose tip ends farther than :data:`RESTART_TOL_M` (or ``tol``, if larger) from its
            target is solved again from up to ``restarts`` other postures, those of a fixed table of
            :data:`RESTART_TABLE` postures per finger (spread over its joint box) whose fingertips lie nearest the
            target, nearest first. A restart's answer replaces the finger's only if it is within that tolerance:
            restarts only turn a miss into a hit, so a target out of reach keeps its first answer (and costs up to
            ``restarts`` more solves of its frame). Gauss–Newton from one start can stop on a joint limit short of a
            reachable target: on LEAP 3.8 % of the fingertips of postures drawn anywhere in the joint box do, 0.07 %
            with two restarts (docs/layer.md). A call given ``q0`` is a warm start (a stream), which gets none: a
            restart could jump to another branch of the solutions, and a stream's out-of-reach frames would pay for
            them every frame. With autograd the search runs without a graph and the recorded solve is the one from
            the chosen start; under ``torch.compile`` there are none (the search is data-dependent). 0 = none.
        fused: solve mode without autograd, on the CPU, for batches of at most
            :data:`~cortex_ik._fused.FUSED_MAX_BATCH` frames: run the same iteration on NumPy arrays
            (:mod:`cortex_ik._fused`, equal to rounding, several times faster per frame when streaming at B = 1).
        settings: movement mode's loop parameters (:class:`cortex_ik.reach.ReachSettings`, default its defaults);
            its fields may also be given one by one (``dt=``, ``max_duration=``, ``limit_aware=``...).
            ``limit_aware`` plans around joints blocked at a limit as :func:`cortex_ik.reach.reach` does; solve
            mode never does (it is for speed).
        early_exit: movement mode, stop once every finger has settled (one host sync every
            ``exit_check_every`` steps; skipped under ``torch.compile``, which then runs all
            ``max_duration / dt`` steps — the answer is the same, since settled fingers are frozen).
        gradient: ``"unrolled"`` or ``"implicit"``.
        perturbations: movement mode, :mod:`cortex_ik.perturb` objects applied to every call (a clamped joint, a
            tool, delayed or noisy vision...), as in :func:`cortex_ik.reach.reach`; solve mode ignores them.
        device, dtype: where the layer lives (default: the plant's). If they differ from the plant's and the
            network's, the layer holds converted copies: the caller's modules are never moved.

    Attributes:
        tips: the fingertip links, in target order. joint_names: the actuated joints, in output order.

    The output dtype and device are the module's (``.to``); targets are cast to them.
    """

    def __init__(
        self,
        finger,
        net: DirectNet,
        *,
        q0=None,
        mode: str = "solve",
        solve_steps: int = 3,
        polish_steps: int = 6,
        step_size: float = 1.0,
        damping: float = 1e-6,
        tol: float = SOLVE_TOL_M,
        handoff: float = HANDOFF_M,
        restarts: int = RESTARTS,
        fused: bool = True,
        settings: ReachSettings | None = None,
        early_exit: bool = True,
        exit_check_every: int = 10,
        gradient: str = "unrolled",
        perturbations=(),
        device=None,
        dtype=None,
        **options,
    ):
        super().__init__()
        if not (hasattr(finger, "fk") and hasattr(finger, "chain_shape")):
            raise ValueError(f"finger: expected a cortex_ik Finger or Hand, got {type(finger).__name__}")
        if not isinstance(net, DirectNet):
            raise ValueError(f"net: expected a cortex_ik DirectNet, got {type(net).__name__}")
        if tuple(net.chain_shape) != tuple(finger.chain_shape) or net.n_joints != finger.width:
            raise ValueError(f"net: expected a network for {(*finger.chain_shape, finger.width)} postures like the "
                             f"{type(finger).__name__.lower()}'s, got {(*net.chain_shape, net.n_joints)}")
        self.mode = self._check_mode(mode)
        if gradient not in GRADIENTS:
            raise ValueError(f"gradient: expected one of {', '.join(GRADIENTS)}, got {gradient!r}")
        self.gradient = gradient
        check_int("solve_steps", solve_steps, minimum=0)
        check_int("polish_steps", polish_steps, minimum=0)
        check_int("exit_check_every", exit_check_every, minimum=1)
        check_int("restarts", restarts, minimum=0)
        self.restarts = int(restarts)
        self._restart_cache: tuple | None = None
        self.solve_steps, self.polish_steps, self.exit_check_every = solve_steps, polish_steps, exit_check_every
        check_positive("step_size", step_size)
        check_positive("damping", damping)
        check_positive("tol", tol, allow_zero=True)
        check_positive("handoff", handoff, allow_zero=True)
        self.step_size, self.damping, self.tol, self.handoff = float(step_size), float(damping), float(tol), \
            float(handoff)
        self.fused = bool(fused)
        self._fused_cache: tuple | None = None
        self.settings = (settings or ReachSettings()).with_options(**options)
        self.early_exit = bool(early_exit)
        dtype = dtype or finger.lower.dtype
        device = torch.device(device) if device is not None else finger.lower.device
        if finger.lower.dtype != dtype or finger.lower.device != device:
            finger = copy.deepcopy(finger).to(device=device, dtype=dtype)
        if net.w.dtype != dtype or net.w.device != device:
            net = copy.deepcopy(net).to(device=device, dtype=dtype)
        self.plant, self.net = finger, net
        self._hand = hasattr(finger, "fingers")
        from cortex_ik.perturb import Perturbation, apply_plant_changes

        self.perturbations = list(perturbations)
        if not all(isinstance(p, Perturbation) for p in self.perturbations):
            raise ValueError("perturbations: expected cortex_ik.perturb objects")
        self._moving_plant = apply_plant_changes(finger, self.perturbations) if self.perturbations else finger
        if q0 is None:
            from cortex_ik.protocol import default_start

            q0 = self._flat(default_start(finger))
        q0 = as_float_tensor("q0", q0).to(dtype=dtype, device=device).reshape(-1)
        if q0.shape != (self.n_joints,):
            raise ValueError(f"q0: expected shape ({self.n_joints},) (start joint angles, rad, order "
                             f"{', '.join(self.joint_names)}), got {tuple(q0.shape)}")
        check_finite("q0", q0)
        self.register_buffer("q0", q0)

    @staticmethod
    def _check_mode(mode: str) -> str:
        if mode not in MODES:
            raise ValueError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
        return mode

    @classmethod
    def from_checkpoint(cls, path: str | Path, *, urdf=None, device=None, dtype=None, **options) -> DirectIK:
        """The layer of a ``train/babble.py`` checkpoint (a finger's or a whole hand's).

        Args:
            path: the ``checkpoint.pt`` file.
            urdf: the robot file (default: the one the checkpoint names, else the shipped finger).
            device, dtype: where to build it (default: CPU, the dtype it was trained in).
            **options: keyword options of :class:`DirectIK` (``mode``, ``solve_steps``, ...); ``q0`` defaults to
                the posture the checkpoint was trained from.

        Raises:
            ValueError: missing, corrupt or foreign checkpoint, or a URDF other than the one it was trained on.
        """
        from cortex_ik.checkpoint import hand_and_net, load_checkpoint

        hand, net, q0 = hand_and_net(load_checkpoint(path), urdf=urdf, device=device, dtype=dtype)
        options.setdefault("q0", hand.pack(q0))
        return cls(hand, net, device=device, dtype=dtype, **options)

    # ---------------------------------------------------------------------------------------------- shapes
    @property
    def finger(self):
        """The :class:`~cortex_ik.kinematics.Finger` of a one-finger layer."""
        if not self._hand:
            return self.plant
        if self.plant.n_fingers != 1:
            raise ValueError(f"finger: this layer drives {self.plant.n_fingers} fingers; use layer.hand")
        return self.plant.fingers[0]

    @property
    def hand(self):
        """The :class:`~cortex_ik.hand.Hand` of a hand layer (None for a bare finger)."""
        return self.plant if self._hand else None

    @property
    def tips(self) -> list[str]:
        """Fingertip links, in the order of the targets' finger axis."""
        return list(self.plant.tips) if self._hand else [self.plant.tip]

    @property
    def joint_names(self) -> list[str]:
        """Actuated joints, in the output's order."""
        return list(self.plant.joint_names)

    @property
    def n_joints(self) -> int:
        """Number of actuated joints n (the output's last axis)."""
        return len(self.plant.joint_names)

    def _flat(self, q: torch.Tensor) -> torch.Tensor:
        return self.plant.pack(q) if self._hand else q

    def _padded(self, q: torch.Tensor) -> torch.Tensor:
        return self.plant.unpack(q) if self._hand else q

    # ----------------------------------------------------------------------------------------------------------
    def _inputs(self, target, q0) -> tuple[torch.Tensor, torch.Tensor, bool]:
        dtype, device = self.q0.dtype, self.q0.device
        target = as_float_tensor("target", target).to(dtype=dtype, device=device)
        if self._hand and self.plant.n_fingers == 1 and target.ndim in (1, 2) and target.shape[-1] == 3:
            target = target[..., None, :]  # a one-tip hand takes (B, 3) like a finger
            squeeze = target.ndim == 2
        else:
            squeeze = target.ndim == 1 + len(self.plant.chain_shape)
        n = self.n_joints
        q0 = self.q0 if q0 is None else as_float_tensor("q0", q0).to(dtype=dtype, device=device)
        if q0.shape[-1:] != (n,) or q0.ndim > 2:
            raise ValueError(f"q0: expected shape ({n},) or (B, {n}) (start joint angles, rad, order "
                             f"{', '.join(self.joint_names)}), got {tuple(q0.shape)}")
        target, q, _ = check_targets(self.plant, target, self._padded(q0), dtype=dtype, device=device)
        return target, q, squeeze

    @staticmethod
    def _untaped() -> bool:
        """Whether this call records no autograd graph and is not being compiled (early exit and fusing allowed)."""
        return not torch.is_grad_enabled() and not torch.compiler.is_compiling()

    def _polish(self, q: torch.Tensor, jac: torch.Tensor, err: torch.Tensor,
                done: torch.Tensor | None, plant=None) -> torch.Tensor:
        """One exact Gauss–Newton step q + Jᵀ(JJᵀ + λ²I)⁻¹ (x_T − FK(q)), clamped, over the joints that can move.

        A joint on a limit that the step would push further out is left out and the step solved again without it
        (an active set), so a solution next to a limit is not lost to the clamp. Fingers marked ``done`` do not
        move.
        """
        plant = self.plant if plant is None else plant  # one finger of the hand, for its stragglers
        dq = damped_step(jac, err, self.damping)
        lower, upper = plant.lower, plant.upper
        blocked = ((q <= lower) & (dq < 0)) | ((q >= upper) & (dq > 0))  # (B, *C, n)
        if torch.compiler.is_compiling() or bool(blocked.any()):  # else the masked step is this one, bit for bit
            dq = damped_step(jac * (~blocked)[..., None, :].to(jac.dtype), err, self.damping)
        if done is not None:
            dq = dq.masked_fill(done[..., None], 0.0)
        return plant.clamp(q + dq)

    def _few_left(self, finished: torch.Tensor) -> bool:
        """Whether a hand batch's remaining polish steps should run finger by finger (:meth:`_stragglers`): at
        least :data:`STRAGGLER_SHARE` of its fingertips are ``finished`` ((b, F) bool; one host sync)."""
        return self._hand and self.plant.n_fingers > 1 and \
            int(finished.sum()) >= STRAGGLER_SHARE * finished.numel()

    def _stragglers(self, out: torch.Tensor, rows: torch.Tensor | None, done: torch.Tensor, target: torch.Tensor,
                    steps: int, tol: float) -> torch.Tensor:
        """The last ``steps`` polish steps of a hand batch in which few fingers are left: finger by finger, on the
        frames where that finger has not converged (its own chain, no padded joints), instead of every finger of
        every frame that has one left. Each finger's steps are the batched steps', to rounding."""
        full = torch.ones(out.shape[:2], dtype=torch.bool, device=out.device)  # (B, F) finished
        if rows is None:
            full = done
        else:
            full[rows] = done
        out = out.clone()
        for f, finger in enumerate(self.plant.fingers):
            idx = (~full[:, f]).nonzero()[:, 0]
            if idx.numel() == 0:
                continue
            n = finger.n_joints
            q, t = out[idx, f, :n], target[idx, f]
            settled = None
            for step in range(steps):
                if settled is not None and bool(settled.all()):
                    break
                x, jac = finger._fk_and_jacobian(q)
                err = t - x
                finished = (err * err).sum(-1) <= tol * tol
                if settled is not None:
                    finished = finished | settled
                if bool(finished.all()):
                    break
                moved = self._polish(q, jac, err, finished, plant=finger)
                if step + 1 < steps:
                    settled = _settled(finger, q, moved, jac, err, tol, finished)
                q = moved
            out[idx, f, :n] = q
        return out

    def _solve(self, q: torch.Tensor, target: torch.Tensor, tol: float = 0.0) -> torch.Tensor:
        """``solve_steps`` DIRECT steps, then ``polish_steps`` Gauss–Newton steps.

        With two or more polish steps to come, a finger within ``handoff`` of its target takes no (further) DIRECT
        step: the exact steps converge from there. With ``tol`` > 0 (the caller's ``tol`` when it records no graph)
        each finger stops once its tip is within ``tol`` (its later steps are skipped), and the loop once every
        finger has: a finger's answer does not depend on the rest of the batch. Without autograd, the frames none
        of whose fingers has a step left are set aside (:func:`_shrink`), so the steps run on the rest only.
        """
        untaped = self._untaped()
        if untaped and self._fusable(q):
            return self._solve_fused(q, target, tol)
        handoff = self.handoff if self.polish_steps >= 2 else 0.0  # one exact step from 1 mm leaves ~0.01 mm
        reach = max(handoff, tol)  # DIRECT steps only for fingertips farther than this
        out, rows, t = q, None, target  # out: every frame's posture; q, t: those of the frames `rows` still moving
        for _ in range(self.solve_steps):
            err = t - self.plant._fk(q)  # (b, *C, 3)
            close = None
            if reach:
                close = (err * err).sum(-1) <= reach * reach  # (b, *C): these fingers take no DIRECT step
                if untaped:
                    shrunk = _shrink(~close, out, rows, q, t, err, close)
                    if shrunk is None:
                        break
                    out, rows, q, t, err, close = shrunk
            dq = self.step_size * (self.net(q) @ err[..., None])[..., 0]
            if close is not None:
                dq = dq.masked_fill(close[..., None], 0.0)
            q = self.plant.clamp(q + dq)
        q = _gather(out, rows, q)
        out, rows, t = q, None, target
        settled = None  # (b, *C) fingers the last step provably put within tol/2 (untaped only)
        for step in range(self.polish_steps):
            if settled is not None:  # frames whose every finger has settled need no tip test
                if self._few_left(settled):
                    return self._stragglers(_gather(out, rows, q), rows, settled, target, self.polish_steps - step,
                                            tol)
                shrunk = _shrink(~settled, out, rows, q, t, settled)
                if shrunk is None:
                    break
                out, rows, q, t, settled = shrunk
            x, jac = self.plant._fk_and_jacobian(q)  # (b, *C, 3), (b, *C, 3, n)
            err = t - x
            done = None
            if tol:
                done = (err * err).sum(-1) <= tol * tol
                if settled is not None:
                    done = done | settled
                if untaped and self._few_left(done):
                    return self._stragglers(_gather(out, rows, q), rows, done, target, self.polish_steps - step, tol)
                if untaped:
                    shrunk = _shrink(~done, out, rows, q, t, err, done, jac)
                    if shrunk is None:
                        break
                    out, rows, q, t, err, done, jac = shrunk
            moved = self._polish(q, jac, err, done)
            if tol and untaped and step + 1 < self.polish_steps:
                settled = _settled(self.plant, q, moved, jac, err, tol, done)
            q = moved
        return _gather(out, rows, q)

    def _fusable(self, q: torch.Tensor) -> bool:
        """Whether a (B, *C, W) batch takes the fused NumPy solve (:mod:`cortex_ik._fused`)."""
        return q.device.type == "cpu" and q.shape[0] <= FUSED_MAX_BATCH and self._engine() is not None

    def _engine(self) -> FusedSolve | None:
        """The fused solve of the current parameters (None where it does not apply: a GPU, a per-pair network...),
        rebuilt when a tensor it copied has changed."""
        if not self.fused:
            return None
        cache = self._fused_cache
        if cache is not None:
            engine = cache[1]
            if engine is None:
                if cache[0] == self._fused_id():
                    return None
            elif engine.serves(self._modules["plant"], self._modules["net"], self.step_size, self.damping):
                return engine
        plant, net = self.plant, self.net
        ok = (plant.lower.device.type == "cpu" and getattr(plant, "fast", True) and net.shared_context
              and net.n_outputs == plant.width and plant.lower.dtype in (torch.float32, torch.float64))
        engine = FusedSolve(plant, net, step_size=self.step_size, damping=self.damping) if ok else None
        self._fused_cache = (self._fused_id(), engine)
        return engine

    def _fused_id(self) -> tuple:
        """What decides whether the fused solve applies at all (for a cached refusal)."""
        return (id(self.plant), id(self.net), self.plant.lower.device, self.plant.lower.dtype, self.net.w.device)

    def _fused_forward(self, target, q0) -> torch.Tensor | None:
        """:meth:`forward` of a small, well-formed CPU batch without autograd, checked and solved in NumPy.

        None when anything is unusual (a wrong shape or dtype, a non-finite value, a large batch, a GPU tensor):
        the general path then runs, and raises its own errors.
        """
        start, cold = self.q0, q0 is None
        dtype = start.dtype
        if type(target) is not torch.Tensor or target.dtype != dtype or target.device.type != "cpu":
            return None
        if q0 is None:
            q0 = start
        elif type(q0) is not torch.Tensor or q0.dtype != dtype or q0.device.type != "cpu":
            return None
        engine = self._engine()
        if engine is None:
            return None
        if self._hand and engine.n_fingers == 1 and target.ndim in (1, 2) and target.shape[-1] == 3:
            target = target[..., None, :]  # a one-tip hand takes (B, 3) like a finger, as _inputs does
        shape, item = target.shape, engine.item
        single = len(shape) == len(item)
        if shape[len(shape) - len(item):] != item or not (single or len(shape) == len(item) + 1):
            return None
        n_b, n = 1 if single else shape[0], engine.n_actuated
        if n_b == 0 or n_b > FUSED_MAX_BATCH or q0.shape[-1] != n or q0.ndim > 2 or (q0.ndim == 2 and q0.shape[0] not in
                                                                         (1, n_b)):
            return None
        if target.requires_grad or q0.requires_grad:
            return None
        t_np = target.numpy().reshape(n_b, engine.n_fingers, 3)
        q_np = q0.numpy().reshape(-1, n)
        if not math.isfinite(t_np.sum() + q_np.sum()):  # a NaN or inf anywhere (or a sum past 1e308)
            return None
        out, converged = engine.solve_flat(q_np, t_np, self.solve_steps, self.polish_steps, self.tol, self.handoff)
        out = torch.from_numpy(out)
        if cold and not converged and self.restarts:  # a fingertip may have missed: restart it (the general code)
            t = target.reshape(n_b, *self.plant.chain_shape, 3)
            out = self._flat(self._restart(self._padded(out), t))
        return out[0] if single else out

    def _solve_fused(self, q: torch.Tensor, target: torch.Tensor, tol: float) -> torch.Tensor:
        engine = self._engine()
        shape = q.shape
        q_np = q.detach().numpy().reshape(shape[0], engine.n_fingers, -1)
        t_np = target.detach().numpy().reshape(shape[0], engine.n_fingers, 3)
        out, _ = engine.solve(q_np, t_np, self.solve_steps, self.polish_steps, tol, self.handoff)
        return torch.from_numpy(np.ascontiguousarray(out, dtype=q_np.dtype)).reshape(shape)

    def _restart_table(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(M, *C, W) postures spread over every finger's joint box and their (M, *C, 3) fingertips
        (:func:`cortex_ik.reach.posture_memory`), built once (for the plant's current device and dtype)."""
        lower, upper = self.plant.lower, self.plant.upper
        key = (lower.device, lower.dtype, lower.data_ptr(), lower._version, upper._version)
        if self._restart_cache is None or self._restart_cache[0] != key:
            self._restart_cache = (key, *posture_memory(self.plant, RESTART_TABLE))
        return self._restart_cache[1], self._restart_cache[2]

    def _seeds(self, target: torch.Tensor) -> torch.Tensor:
        """(restarts, b, *C, W): for each finger of each (b, *C, 3) target, the table postures whose fingertips are
        nearest it, nearest first."""
        return _nearest_postures(self._restart_table(), target, self.restarts)

    def _restart(self, q: torch.Tensor, target: torch.Tensor, run=None) -> torch.Tensor:
        """``q`` (B, *C, W) with each finger that misses its target (see ``restarts``) solved again from the table
        postures nearest it, the first answer that reaches it kept.
        ``run``: the recorded solve (with autograd), run once more from the chosen starts; without it the search's
        answers are returned."""
        if not self.restarts or self.polish_steps < 2 or torch.compiler.is_compiling():  # data-dependent: eager
            return q
        limit = max(RESTART_TOL_M, self.tol)
        with torch.no_grad():
            err = (target - self.plant._fk(q.detach())).norm(dim=-1)  # (B, *C)
            miss = err > limit
            if not bool(miss.any()):
                return q
            rows = _any_finger(miss).nonzero()[:, 0]
            t, missed = target[rows].detach(), miss[rows]
            best = chosen = q[rows].detach()
            taken = torch.zeros_like(missed)
            for seed in self._seeds(t):
                use = missed & ~taken
                sub = _any_finger(use).nonzero()[:, 0]
                if sub.numel() == 0:
                    continue
                use, ts = use[sub], t[sub]
                start = torch.where(use[..., None], seed[sub], best[sub])
                found = self._solve(start, ts, self.tol)
                hit = use & ((ts - self.plant._fk(found)).norm(dim=-1) <= limit)
                best = best.index_copy(0, sub, torch.where(hit[..., None], found, best[sub]))
                chosen = chosen.index_copy(0, sub, torch.where(hit[..., None], start, chosen[sub]))
                taken = taken.index_copy(0, sub, taken[sub] | hit)
            if not bool(taken.any()):
                return q
        if run is not None:
            best = torch.where(taken[..., None], run(chosen, target[rows]), q[rows])
        return q.index_copy(0, rows, best)

    def _movement(self, q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        every = self.exit_check_every if self.early_exit else 0
        qs, _, _, _, _ = rollout(self._moving_plant, self.net, target, q, self.settings, record=False,
                                 exit_check_every=every, perturbations=self.perturbations)
        return qs[-1]

    def _implicit(self, q_star: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """q* + G(JG)⁻¹(x_T − FK(q*)) with q* held fixed: ∂q/∂x = G(JG)⁻¹, a right inverse of J."""
        q_star = q_star.detach()
        x, jac = self.plant._fk_and_jacobian(q_star)
        g = self.net(q_star)  # (B, *C, n, 3)
        y = torch.linalg.solve(jac @ g, (target - x)[..., None])  # (B, *C, 3, 1)
        return self.plant.clamp(q_star + (g @ y)[..., 0])

    def forward(self, target, q0=None, *, mode: str | None = None) -> torch.Tensor:
        """Joint angles that put the fingertips on ``target``.

        Args:
            target: (B, 3) or (3,) fingertip targets of a finger, or (B, F, 3) / (F, 3) whole-hand frames in
                :attr:`tips` order; metres, base frame.
            q0: (n,) or (B, n) start postures, rad, :attr:`joint_names` order (default: the ``q0`` buffer).
            mode: ``"solve"`` or ``"movement"`` (default: the module's ``mode``).

        Returns:
            (B, n) joint angles, rad, inside the joint limits ((n,) for an unbatched target). An unreachable
            target gives the finite posture the loop stops at: for a hand frame the closest posture the
            loop finds, each finger on its own.

        Raises:
            ValueError: wrong shape, non-finite values, or an unknown mode.
        """
        mode = self.mode if mode is None else self._check_mode(mode)
        restart = mode == "solve" and q0 is None  # restarts are for cold solves (see ``restarts``)
        if mode == "solve" and self.gradient == "unrolled" and self.fused and self._untaped():
            q = self._fused_forward(target, q0)
            if q is not None:
                return q
        target, q, single = self._inputs(target, q0)
        if target.shape[0] == 0:  # an empty batch: nothing to solve
            return q.new_zeros(0, self.n_joints)
        if mode == "solve":
            tol = self.tol if self._untaped() else 0.0  # decided before the implicit mode's untaped inner loop
            def run(q, target):
                return self._solve(q, target, tol)
        else:
            run = self._movement
        if self.gradient == "implicit":
            with torch.no_grad():
                q = run(q, target)
                if restart:
                    q = self._restart(q, target)
            q = self._implicit(q, target)
        else:
            q = run(q, target) if not restart else self._restart(run(q, target), target,
                                                                      None if self._untaped() else run)
        q = self._flat(q)
        return q[0] if single else q

    def extra_repr(self) -> str:
        return (f"tips={self.tips}, mode={self.mode!r}, solve_steps={self.solve_steps}, "
                f"polish_steps={self.polish_steps}, restarts={self.restarts}, gradient={self.gradient!r}")
