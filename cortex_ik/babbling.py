"""Motor babbling: the Endogenous Random Generator (ERG) and the learners it trains.

B babbling fingers act in parallel. Each action–perception cycle draws a random joint displacement
θ^R from the current posture θ, kept inside the joint limits, perceives the fingertip displacement
Δx = FK(θ + θ^R) − FK(θ), and moves on: θ ← θ + θ^R, a random walk through the workspace rather
than independent samples (Gentili et al. 2011, section II.B). A learner then fits the DIRECT map so
that G(θ)Δx ≈ θ^R, loss ‖G(θ)Δx − θ^R‖².

For an isotropic θ^R the least-squares solution of that regression is G = J⁺ (the minimum-norm
inverse), which is why babbling recovers the pseudoinverse without ever computing a Jacobian.

A hand babbles every finger at once: the babbler's postures are (B, F, W) (each finger random-walks in its own
joint box; padded slots stay at 0), and the learners fit a hand network (one network per finger, stacked along
the finger axis) in the same calls: the least-squares learner solves every finger's normal equations in one
batched Cholesky factorisation.
"""

from __future__ import annotations

import math
from contextlib import contextmanager

import torch

from cortex_ik._validate import (
    as_float_tensor,
    check_finite,
    check_int,
    check_interval,
    check_last_dim,
    check_positive,
)
from cortex_ik.direct import DirectNet, FourierPositionModel

__all__ = [
    "Babbler",
    "PlantBabbler",
    "babble_loss",
    "GradientLearner",
    "LeastSquaresLearner",
    "HybridLearner",
    "make_learner",
    "LEARNERS",
]

#: Learner names accepted by :func:`make_learner` and ``train/babble.py --learner``.
LEARNERS = ("lstsq", "adam", "sgd", "lstsq-adam")
#: Row strips :class:`LeastSquaresLearner` accumulates the lower triangle of ΦᵀΦ in (one product each; 4 gave the
#: fewest milliseconds at a hand's 5 × 1152 features and the finger's 960 on a 2-core CPU).
GRAM_STRIPS = 4


class Babbler:
    """The ERG: ``batch`` fingers (or hands) random-walking through the joint space.

    Args:
        finger: the plant, a :class:`~cortex_ik.kinematics.Finger` or a :class:`~cortex_ik.hand.Hand`.
        batch: B, fingers (hands) babbling in parallel (one movement each per cycle).
        step_rad: each joint's displacement is uniform in [−step_rad, step_rad].
        generator: a seeded torch.Generator for reproducible babbling (on the finger's device).
        q_init: (B, *C, n) or (*C, n) start postures; default uniform inside the limits.

    Displacements that would leave the limits are reflected (the joint moves the other way by the same
    amount), so every |θ^R_m| keeps its distribution and the walk never sticks to a limit.
    """

    def __init__(self, finger, batch: int = 100, *, step_rad: float = 0.1, generator=None, q_init=None):
        if not (hasattr(finger, "fk") and hasattr(finger, "chain_shape")):
            raise ValueError(f"finger: expected a Finger or Hand, got {type(finger).__name__}")
        check_int("batch", batch)
        check_positive("step_rad", step_rad)
        if generator is not None and not isinstance(generator, torch.Generator):
            raise ValueError(f"generator: expected a torch.Generator or None, got {type(generator).__name__}")
        self.finger, self.batch, self.step_rad = finger, batch, float(step_rad)
        self.generator = generator
        lo, hi = finger.lower, finger.upper
        item = (*finger.chain_shape, finger.width)
        if q_init is None:
            u = torch.rand(batch, *item, generator=generator, dtype=lo.dtype, device=lo.device)
            q_init = lo + u * (hi - lo)
        q_init = as_float_tensor("q_init", q_init).to(dtype=lo.dtype, device=lo.device)
        check_last_dim("q_init", q_init, finger.width, "start joint angles, rad")
        ok = tuple(q_init.shape[-len(item):]) == item and (
            q_init.ndim == len(item) or (q_init.ndim == len(item) + 1 and q_init.shape[0] in (1, batch)))
        if not ok:
            raise ValueError(f"q_init: expected shape {item} or {(batch, *item)}, got {tuple(q_init.shape)}")
        check_finite("q_init", q_init)
        self.q = finger.clamp(q_init.expand(batch, *item).clone())
        self.x = finger.fk(self.q)
        self.movements = 0

    def state_dict(self) -> dict:
        """Postures and movement count (the generator's state is saved by its owner)."""
        return {"q": self.q.clone(), "movements": self.movements}

    def load_state_dict(self, state: dict) -> None:
        self.q = state["q"].to(self.q)
        self.x = self.finger.fk(self.q)
        self.movements = int(state["movements"])

    @torch.no_grad()
    def cycle(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One action–perception cycle of every finger.

        Returns:
            ``q`` (B, *C, n) posture before the movement, rad; ``dq`` (B, *C, n) the random displacement θ^R,
            rad; ``dx`` (B, *C, 3) the fingertip displacement it caused, metres.
        """
        lo, hi = self.finger.lower, self.finger.upper
        q = self.q
        u = torch.rand(q.shape, generator=self.generator, dtype=q.dtype, device=q.device)
        dq = (2.0 * u - 1.0) * self.step_rad  # (B, *C, n)
        outside = (q + dq > hi) | (q + dq < lo)
        dq = torch.where(outside, -dq, dq)
        q_next = self.finger.clamp(q + dq)  # only bites when a joint's range is below step_rad
        dq = q_next - q
        x_next = self.finger._fk(q_next)
        dx = x_next - self.x
        self.q, self.x = q_next, x_next
        self.movements += self.batch
        return q, dq, dx

    def peek(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """What the next :meth:`cycle` will return, bit for bit, without moving: the postures, the movement count
        and the generator are as before the call."""
        q, x, movements = self.q, self.x, self.movements
        if self.generator is None:  # torch's default generator of the device, forked and restored
            cuda = [q.device] if q.device.type == "cuda" else []
            with torch.random.fork_rng(devices=cuda):
                out = self.cycle()
        else:
            rng = self.generator.get_state()
            try:
                out = self.cycle()
            finally:
                self.generator.set_state(rng)
        self.q, self.x, self.movements = q, x, movements
        return out


def _check_batch(net: DirectNet, q, dq, dx) -> None:
    """Shapes of a babbling minibatch: q, dq (B, *F, n), dx (B, *F, 3); metadata only, no host sync."""
    item = (*net.chain_shape, net.n_joints)
    for name, t in (("q", q), ("dq", dq), ("dx", dx)):
        if not isinstance(t, torch.Tensor) or not t.is_floating_point():
            raise ValueError(f"{name}: expected a floating-point tensor, got {getattr(t, 'dtype', type(t).__name__)}")
    ok = (q.ndim == len(item) + 1 and tuple(q.shape[1:]) == item
          and tuple(dq.shape) == (*q.shape[:-1], net.n_outputs) and tuple(dx.shape) == (*q.shape[:-1], net.n_space))
    if not ok:
        shape = ", ".join(["B", *map(str, net.chain_shape)])
        raise ValueError(f"q, dq, dx: expected shapes ({shape}, {net.n_joints}), ({shape}, {net.n_outputs}), "
                         f"({shape}, {net.n_space}), got {tuple(q.shape)}, {tuple(dq.shape)}, {tuple(dx.shape)}")


def babble_loss(net: DirectNet, q: torch.Tensor, dq: torch.Tensor, dx: torch.Tensor) -> torch.Tensor:
    """Mean over the batch of ‖G(θ)Δx − θ^R‖², rad² (summed over a hand's fingers)."""
    pred = (net(q) @ dx[..., None])[..., 0]  # (B, *F, n)
    err = ((pred - dq) ** 2).sum(-1)  # (B, *F)
    return err.reshape(err.shape[0], -1).sum(-1).mean()


class GradientLearner:
    """Gradient descent on ‖G(θ)Δx − θ^R‖² over μ, σ, w and z.

    ``optimizer="sgd"`` with a batch of 1 is the paper's one-movement-at-a-time regime; ``"adam"`` on
    minibatches is the practical variant.
    """

    #: Default step sizes: (w, z) in rad/m per unit gradient; the context field (μ, σ) moves ``context_scale``
    #: times slower, since its gradients are larger and a wandering centre forgets what it learned.
    DEFAULT_LR = {"adam": 0.2, "sgd": 5000.0}
    DEFAULT_CONTEXT_SCALE = {"adam": 0.02, "sgd": 1e-4}

    def __init__(
        self,
        net: DirectNet,
        *,
        optimizer: str = "adam",
        lr: float | None = None,
        context_scale: float | None = None,
    ):
        if not isinstance(net, DirectNet):
            raise ValueError(f"net: expected a DirectNet, got {type(net).__name__}")
        if optimizer not in ("sgd", "adam"):
            raise ValueError(f"optimizer: expected 'sgd' or 'adam', got {optimizer!r}")
        self.net = net
        lr = self.DEFAULT_LR[optimizer] if lr is None else lr
        scale = self.DEFAULT_CONTEXT_SCALE[optimizer] if context_scale is None else context_scale
        check_positive("lr", lr)
        check_positive("context_scale", scale, allow_zero=True)
        groups = [{"params": [net.w, net.z], "lr": lr}, {"params": [net.mu, net.raw_sigma], "lr": lr * scale}]
        cls = torch.optim.Adam if optimizer == "adam" else torch.optim.SGD
        self.optimizer = cls(groups, lr=lr)

    def step(self, q: torch.Tensor, dq: torch.Tensor, dx: torch.Tensor, *, solve: bool = True) -> torch.Tensor:
        """One update on a babbling minibatch; returns the loss before it (a detached scalar tensor).

        ``solve`` is accepted for a uniform learner interface; a gradient step always updates the network.
        """
        _check_batch(self.net, q, dq, dx)
        self.optimizer.zero_grad(set_to_none=True)
        loss = babble_loss(self.net, q, dq, dx)
        loss.backward()
        self.optimizer.step()
        return loss.detach()

    def loss(self, q: torch.Tensor, dq: torch.Tensor, dx: torch.Tensor) -> torch.Tensor:
        """The loss :meth:`step` would return on this minibatch now, bit for bit, without the update."""
        _check_batch(self.net, q, dq, dx)
        with torch.enable_grad():  # the step's own forward pass
            return babble_loss(self.net, q, dq, dx).detach()

    def sync(self) -> None:
        """Nothing to do: every step updates the network."""

    def state_dict(self) -> dict:
        return {"optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.optimizer.load_state_dict(state["optimizer"])


@contextmanager
def intra_op_threads(n: int | None):
    """Run the block with ``n`` torch intra-op threads (None: as set), then restore the setting."""
    old = torch.get_num_threads()
    if n is None or n == old:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def _feature_layouts(net: DirectNet) -> list[tuple[slice | torch.Tensor, int]] | None:
    """``[(fingers, m)]`` for a hand network whose fingers have fewer joints than its widest: the fingers of each
    joint count (a slice where they are consecutive, else an index tensor) and their m = 1 + n_f real basis slots of
    the 1 + W (each feature is (space, unit, slot); a finger's real joints are its first n_f, as
    :class:`~cortex_ik.direct.DirectNet` lays them out); None without a finger axis or for a network not laid out in
    such slots (a :class:`~cortex_ik.direct.FourierPositionModel`, solved whole, its padded features 0 by the
    ridge)."""
    if len(net.chain_shape) != 1 or not isinstance(net, DirectNet):
        return None
    layouts: dict[int, list[int]] = {}
    for f, row in enumerate(net.joint_mask.tolist()):
        layouts.setdefault(1 + sum(row), []).append(f)
    return [(_rows(fingers, net.w.device), m) for m, fingers in layouts.items()]


def _rows(fingers: list[int], device) -> slice | torch.Tensor:
    """An index of the fingers ``fingers`` (ascending): a slice where they are consecutive (a view, no gather)."""
    if fingers == list(range(fingers[0], fingers[-1] + 1)):
        return slice(fingers[0], fingers[-1] + 1)
    return torch.tensor(fingers, device=device)


def _count(fingers: slice | torch.Tensor) -> int:
    return fingers.stop - fingers.start if isinstance(fingers, slice) else fingers.numel()


class LeastSquaresLearner:
    """Exact ridge regression for (w, z) with the context field (μ, σ) fixed.

    The model is linear in (w, z) once μ, σ are fixed (DESIGN.md), so the learner accumulates the normal
    equations ΦᵀΦ and ΦᵀΘ^R over every movement seen and solves them after each minibatch: after N
    movements (w, z) is the ridge solution on all N, exactly. Memory is O(F²) with F = 3·K·(1+n),
    independent of N. A hand network's fingers are solved together, one batched factorisation per joint count, each
    over its real features only (the Shadow hand's 4-joint fingers at 960², its 5-joint ones at 1152²). Only the lower
    triangle of :attr:`gram` is accumulated (the solve and :meth:`state_dict` read no other); its strict upper
    triangle holds whatever a loaded state put there.

    Args:
        net: the network (its w and z are overwritten).
        ridge: Tikhonov weight relative to the mean diagonal of ΦᵀΦ over the features the finger has (scale-free).
        forgetting: factor in (0, 1] applied to the accumulated statistics before each minibatch
            (1 = remember everything; below 1 lets μ, σ adapt without stale statistics).
        adapt_lr: if > 0, an Adam step of this size on μ, σ after each solve ("slowly adapted" context).
        threads: torch intra-op threads for the normal equations' products and factorisations, the learner's only
            large operations (None: torch's setting). A loop of small tensors runs best on one thread while these
            use every core; the answers may then differ in the last bits from a one-thread run.
    """

    def __init__(self, net: DirectNet, *, ridge: float = 1e-3, forgetting: float = 1.0, adapt_lr: float = 0.0,
                 threads: int | None = None):
        if not isinstance(net, (DirectNet, FourierPositionModel)):
            raise ValueError(f"net: expected a DirectNet or FourierPositionModel, got {type(net).__name__}")
        if adapt_lr > 0 and not isinstance(net, DirectNet):
            raise ValueError("adapt_lr: a FourierPositionModel has no centres or widths to adapt; expected 0")
        check_positive("ridge", ridge)
        check_interval("forgetting", forgetting, 0.0, 1.0, open_low=True)
        check_positive("adapt_lr", adapt_lr, allow_zero=True)
        if threads is not None:
            check_int("threads", threads)
        self.threads = threads
        self.net, self.ridge, self.forgetting, self.adapt_lr = net, float(ridge), float(forgetting), float(adapt_lr)
        n_out = 1 if net.shared_context else net.n_outputs
        n_feat = net.linear_parameters().shape[-1]
        factory = {"dtype": net.w.dtype, "device": net.w.device}
        f = net.chain_shape
        self.gram = torch.zeros(*f, n_out, n_feat, n_feat, **factory)  # ΦᵀΦ per (finger and) output group
        self.moment = torch.zeros(*f, n_out, n_feat, net.n_outputs, **factory)  # ΦᵀΘ^R
        mask = net.feature_mask()  # (*F, n_feat)
        self._padded = not bool(mask.all())
        self._n_real = mask.sum(-1).to(net.w.dtype)[..., None]  # (*F, 1) features each finger really has
        # a hand's fingers of fewer joints than its widest are solved at their own size (their padded features'
        # coefficients are 0 either way): the Shadow hand's three 4-joint fingers 960² instead of 1152²
        self._layouts = _feature_layouts(net) if self._padded else None
        self.context_optimizer = (
            torch.optim.Adam([net.mu, net.raw_sigma], lr=adapt_lr) if adapt_lr > 0 else None
        )
        self.stale = False  # accumulated statistics not yet solved into the network
        self._work = None  # the solve's matrix, reused

    def step(self, q: torch.Tensor, dq: torch.Tensor, dx: torch.Tensor, *, solve: bool = True) -> torch.Tensor:
        """Add a minibatch to the normal equations and re-solve; returns the loss before the update.

        With ``solve=False`` the normal equations are only accumulated and the network keeps its (w, z) until a
        later step solves them (or :meth:`sync`): the result at the next solve is the same, and the returned
        loss is then the loss under the last solution. A trainer that reads the network only at evaluation
        points solves only at them (``cortex_ik.training.Trainer``; on a command plant also just before, for the
        loss it records).
        """
        _check_batch(self.net, q, dq, dx)
        solve = solve or self.context_optimizer is not None  # the context's step needs the current (w, z)
        with torch.no_grad():
            feats = self.net.features(q, dx)  # (B, *F, g, X), g = 1 (shared) or n
            loss = self._loss_of(feats, dq)
            if self.forgetting != 1.0:
                self.gram.mul_(self.forgetting)
                self.moment.mul_(self.forgetting)
            # ΦᵀΦ += Σ_b φ_b φ_bᵀ and ΦᵀΘ^R += Σ_b φ_b Δθ_bᵀ, in-place batched GEMMs over every (finger, group)
            n_feat, groups = feats.shape[-1], feats.shape[-2]
            flat = feats.reshape(feats.shape[0], -1, n_feat).transpose(0, 1)  # (*F·g, B, X)
            targets = dq.reshape(dq.shape[0], -1, 1, dq.shape[-1]).expand(-1, -1, groups, -1)
            targets = targets.reshape(dq.shape[0], -1, dq.shape[-1]).transpose(0, 1)  # (*F·g, B, n)
            gram = self.gram.view(-1, n_feat, n_feat)
            with intra_op_threads(self.threads):
                # only the lower triangle, the one the Cholesky solve and the checkpoint read: row strip r gets its
                # columns up to its own last row (2/3 of the full product's arithmetic, bit for bit its numbers)
                for r in range(GRAM_STRIPS):
                    top, bottom = n_feat * r // GRAM_STRIPS, n_feat * (r + 1) // GRAM_STRIPS
                    if bottom > top:
                        rows = flat[:, :, top:bottom].transpose(1, 2)
                        gram[:, top:bottom, :bottom].baddbmm_(rows, flat[:, :, :bottom])
                self.moment.view(-1, n_feat, dq.shape[-1]).baddbmm_(flat.transpose(1, 2), targets.to(flat.dtype))
            self.stale = True
            if solve:
                self.sync()
        if self.context_optimizer is not None:
            self.context_optimizer.zero_grad(set_to_none=True)
            babble_loss(self.net, q, dq, dx).backward()
            self.net.w.grad = self.net.z.grad = None
            self.context_optimizer.step()
        return loss

    @torch.no_grad()
    def loss(self, q: torch.Tensor, dq: torch.Tensor, dx: torch.Tensor) -> torch.Tensor:
        """The loss :meth:`step` would return on this minibatch now (under the network's current (w, z)), bit for bit,
        without adding it to the normal equations."""
        _check_batch(self.net, q, dq, dx)
        return self._loss_of(self.net.features(q, dx), dq)

    def _loss_of(self, feats: torch.Tensor, dq: torch.Tensor) -> torch.Tensor:
        """Mean over the batch of ‖G(θ)Δx − θ^R‖² from the minibatch's features (B, *F, g, X), as :func:`babble_loss`
        but through the linear form the learner solves."""
        theta = self.net.linear_parameters()  # (*F, n, X)
        pred = torch.einsum("...gx,...ix->...gi", feats, theta)  # (B, *F, g, n)
        pred = pred[..., 0, :] if self.net.shared_context else torch.diagonal(pred, dim1=-2, dim2=-1)
        err = ((pred - dq) ** 2).sum(-1)  # (B, *F)
        return err.reshape(err.shape[0], -1).sum(-1).mean()

    @torch.no_grad()
    def sync(self) -> None:
        """Write the ridge solution of everything accumulated so far into the network (if not already there)."""
        if self.stale:
            self.net.set_linear_parameters(self.solve())
            self.stale = False

    def solve(self) -> torch.Tensor:
        """(*F, n, X) the ridge solution of the accumulated normal equations."""
        diag = torch.diagonal(self.gram, dim1=-2, dim2=-1)  # (*F, g, X)
        scale = diag.sum(-1) / self._n_real if self._padded else diag.mean(-1)
        scale = scale.clamp_min(torch.finfo(self.gram.dtype).tiny)
        if self._layouts is not None:
            return self._outputs(self._solve_layouts(scale))
        if self._work is None:
            self._work = torch.empty_like(self.gram)  # kept: a fresh matrix this size costs more than the copy
        a = self._work.copy_(self.gram)
        a.diagonal(dim1=-2, dim2=-1).add_((self.ridge * scale)[..., None])  # ΦᵀΦ + ridge·scale·I
        with intra_op_threads(self.threads):
            chol, info = torch.linalg.cholesky_ex(a)
            # L⁻ᵀ(L⁻¹ b), two triangular solves: what cholesky_solve computes, 3-4x faster for a hand's batch of
            # factors (5 × 1152², 13 against 42 ms here)
            sol = torch.linalg.solve_triangular(chol.mT, torch.linalg.solve_triangular(chol, self.moment, upper=False),
                                                upper=True)  # (*F, g, X, n)
        return self._outputs(sol)

    def _solve_layouts(self, scale: torch.Tensor) -> torch.Tensor:
        """(F, g, X, n) the solution of a hand's normal equations, the fingers of each feature layout solved
        together over their real features only (0 on the padded ones), ``scale`` (F, g) the ridge's."""
        n_f, g, n_feat, n = self.moment.shape
        slots = self.net.n_joints + 1
        su = n_feat // slots  # (space, unit) pairs
        gram = self.gram.view(n_f, g, su, slots, su, slots)
        moment = self.moment.view(n_f, g, su, slots, n)
        sol = torch.zeros_like(moment)
        if self._work is None:  # one matrix per layout, reused: the copy into it is a strided one, not a gather
            self._work = [gram.new_empty(_count(fingers), g, su * m, su * m) for fingers, m in self._layouts]
        with intra_op_threads(self.threads):
            for (fingers, m), a in zip(self._layouts, self._work, strict=True):
                k = a.shape[0]
                # the real rows and columns, in order (so the lower triangle, the one accumulated, stays the lower one)
                a.view(k, g, su, m, su, m).copy_(gram[fingers, :, :, :m, :, :m])
                a.diagonal(dim1=-2, dim2=-1).add_((self.ridge * scale[fingers])[..., None])
                chol, _ = torch.linalg.cholesky_ex(a)
                b = moment[fingers, :, :, :m].reshape(k, g, su * m, n)
                x = torch.linalg.solve_triangular(chol.mT, torch.linalg.solve_triangular(chol, b, upper=False),
                                                  upper=True)
                sol[fingers, :, :, :m] = x.reshape(k, g, su, m, n)
        return sol.view(n_f, g, n_feat, n)

    def _outputs(self, sol: torch.Tensor) -> torch.Tensor:
        """(*F, n, X) the coefficients of each output from the (*F, g, X, n) solution of the normal equations."""
        if self.net.shared_context:
            return sol[..., 0, :, :].transpose(-1, -2)  # (*F, n, X)
        return torch.diagonal(sol, dim1=-3, dim2=-1).transpose(-1, -2)  # (*F, n, X): output i from group i

    def state_dict(self) -> dict:
        """The normal equations; ΦᵀΦ is symmetric, so only one triangle is kept (half the bytes of the largest thing
        in a checkpoint): the lower one (``gram_tril``), the only one :meth:`step` accumulates and the one the
        Cholesky solve reads, which is what makes a resumed run's solutions bit for bit those of the run that went
        on."""
        rows, cols = self._tril()
        state = {"gram_tril": self.gram[..., rows, cols], "moment": self.moment.clone()}  # indexing copies
        if self.context_optimizer is not None:
            state["context_optimizer"] = self.context_optimizer.state_dict()
        return state

    @staticmethod
    def saved_gram(state: dict) -> torch.Tensor | None:
        """The full ΦᵀΦ of a saved :meth:`state_dict` (any layout), or None if it holds none."""
        if "gram" in state:
            return state["gram"]
        key = LeastSquaresLearner._packed_key(state)
        if key is None:
            return None
        packed = state[key]
        m = packed.shape[-1]
        n = int(round((math.sqrt(8 * m + 1) - 1) / 2))
        gram = packed.new_zeros(*packed.shape[:-1], n, n)
        LeastSquaresLearner._unpack(gram, packed, key)
        return gram

    @staticmethod
    def _packed_key(state: dict) -> str | None:
        """The key of a saved state's packed ΦᵀΦ: ``gram_tril``, or ``gram_triu`` (before 2026-12-21); None if
        neither (the full ``gram`` of older checkpoints)."""
        return next((k for k in ("gram_tril", "gram_triu") if k in state), None)

    @staticmethod
    def _unpack(gram: torch.Tensor, packed: torch.Tensor, key: str) -> None:
        """Fill both triangles of ``gram`` from a packed ``gram_tril`` or ``gram_triu`` (the layout before
        2026-12-21), the saved one written last so that it holds the diagonal and its own side exactly."""
        n = gram.shape[-1]
        rows, cols = (torch.tril_indices if key == "gram_tril" else torch.triu_indices)(n, n, device=gram.device)
        gram[..., cols, rows] = packed
        gram[..., rows, cols] = packed

    def _tril(self) -> tuple[torch.Tensor, torch.Tensor]:
        n = self.gram.shape[-1]
        return tuple(torch.tril_indices(n, n, device=self.gram.device))

    def load_state_dict(self, state: dict) -> None:
        key = self._packed_key(state)
        if key is not None:
            self._unpack(self.gram, state[key].to(self.gram), key)
        else:  # checkpoints before the packed layout
            self.gram.copy_(state["gram"])
        self.moment.copy_(state["moment"])
        self.stale = False  # a checkpoint holds the solved network
        if self.context_optimizer is not None and "context_optimizer" in state:
            self.context_optimizer.load_state_dict(state["context_optimizer"])


class HybridLearner:
    """Least squares for the first ``switch_after`` movements, then Adam on every parameter.

    The exact ridge solution gives w, z for the initial context field in a few hundred movements; Adam then
    lets the centres and widths move, which is where the paper's per-(i, j) context fields pay off (each (i, j)
    pair can place its units where its own g_ij varies). Measured on the Shadow finger, per-(i, j), 210,000
    movements: ‖JG − I‖ 0.445 → 0.40 and open-loop error 1.15 → 0.75 mm (a shared field gains little).

    Args:
        net: the network.
        switch_after: movements fitted by least squares before Adam takes over.
        ridge: the least-squares phase's relative Tikhonov weight.
        lr: Adam's step size for w, z (default 0.01); μ, σ move ``context_scale`` times slower (default 0.1).
    """

    def __init__(self, net: DirectNet, *, switch_after: int = 10_000, ridge: float = 1e-3, lr: float | None = None,
                 context_scale: float = 0.1):
        check_int("switch_after", switch_after, minimum=0)
        self.switch_after = switch_after
        self.seen = 0
        self.least_squares = LeastSquaresLearner(net, ridge=ridge)
        self.adam = GradientLearner(net, optimizer="adam", lr=0.01 if lr is None else lr, context_scale=context_scale)

    def step(self, q: torch.Tensor, dq: torch.Tensor, dx: torch.Tensor, *, solve: bool = True) -> torch.Tensor:
        """One update, by least squares until ``switch_after`` movements, then by Adam; the loss before it."""
        if self.seen < self.switch_after:
            loss = self.least_squares.step(q, dq, dx, solve=solve)
        else:
            self.least_squares.sync()  # Adam starts from the least-squares solution
            loss = self.adam.step(q, dq, dx)
        self.seen += q.shape[0]
        return loss

    def loss(self, q: torch.Tensor, dq: torch.Tensor, dx: torch.Tensor) -> torch.Tensor:
        """The loss :meth:`step` would return on this minibatch now, without the update (past the switch, the
        least-squares phase is solved into the network first, as the step would)."""
        if self.seen < self.switch_after:
            return self.least_squares.loss(q, dq, dx)
        self.least_squares.sync()
        return self.adam.loss(q, dq, dx)

    def sync(self) -> None:
        """Solve the least-squares phase into the network if it is behind."""
        self.least_squares.sync()

    def state_dict(self) -> dict:
        return {"seen": self.seen, "least_squares": self.least_squares.state_dict(), "adam": self.adam.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.seen = int(state["seen"])
        self.least_squares.load_state_dict(state["least_squares"])
        self.adam.load_state_dict(state["adam"])


def make_learner(name: str, net: DirectNet, *, lr: float | None = None, **kwargs):
    """A learner by name: ``"lstsq"`` (:class:`LeastSquaresLearner`), ``"adam"``, ``"sgd"`` or ``"lstsq-adam"``.

    ``kwargs`` go to the learner (``ridge``… for lstsq, ``context_scale`` for the gradient learners,
    ``switch_after`` and ``ridge`` for :class:`HybridLearner`).
    """
    if name == "lstsq":
        return LeastSquaresLearner(net, **kwargs)
    if name == "lstsq-adam":
        return HybridLearner(net, lr=lr, **kwargs)
    if name in ("adam", "sgd"):
        return GradientLearner(net, optimizer=name, lr=lr, **kwargs)
    raise ValueError(f"learner: expected one of {', '.join(LEARNERS)}, got {name!r}")


class PlantBabbler:
    """The ERG on a plant known only through its senses: random command changes, held, then sensed.

    Each cycle every instance draws a command change Δu^R, uniform in ±``step`` per command (reflected at the
    command ranges, as :class:`Babbler` reflects at the joint limits), holds u + Δu^R for ``hold_s`` seconds and
    senses again: the movement's displacement is Δx = x(after the hold) − x(before it), and θ is the sensed joints
    before it. The learner fits G(θ)Δx ≈ Δu^R. The hold is what copes with the dynamics: a weak servo with
    friction takes time to arrive (and a little is still creeping when the next movement starts; that shows as
    noise, which the least-squares fit averages out). Every instance starts at its own random command.

    Args:
        plant: a :class:`~cortex_ik.plant.Plant` of batch B.
        step: the largest command change per command and movement (the command's units: rad for a joint, the
            sum of the coupled angles for a tendon).
        hold_s: seconds each babbling command is held.
        generator: a seeded torch.Generator.
    """

    def __init__(self, plant, *, step: float = 0.1, hold_s: float = 0.3, generator=None):
        check_positive("step", step)
        check_positive("hold_s", hold_s)
        if generator is not None and not isinstance(generator, torch.Generator):
            raise ValueError(f"generator: expected a torch.Generator or None, got {type(generator).__name__}")
        self.plant, self.step_size, self.hold_s, self.generator = plant, float(step), float(hold_s), generator
        self.batch = plant.batch
        lo, hi = plant.command_lower, plant.command_upper
        u = torch.rand(self.batch, *lo.shape, generator=generator, dtype=lo.dtype).to(lo.device)
        self.c = lo + u * (hi - lo)
        plant.reset(self.c)
        self.theta, self.x = plant.sense()
        self.movements = 0

    @property
    def q(self) -> torch.Tensor:
        """(B, F, W) the sensed joints now (the posture the next movement starts from)."""
        return self.theta

    def state_dict(self) -> dict:
        """Commands, plant state and movement count (the generator's state is saved by its owner)."""
        state = {"commands": self.c.clone(), "movements": self.movements}
        if self.plant.can_capture():
            state["plant_state"] = torch.as_tensor(self.plant.get_state())
        return state

    def load_state_dict(self, state: dict) -> None:
        self.c = state["commands"].to(self.c)
        if "plant_state" in state:
            self.plant.set_state(state["plant_state"].numpy())
        else:
            self.plant.reset(self.c)
        self.theta, self.x = self.plant.sense()
        self.movements = int(state["movements"])

    @torch.no_grad()
    def cycle(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One movement of every instance.

        Returns:
            ``theta`` (B, F, W) sensed joints before it, rad; ``du`` (B, F, U) the command change; ``dx`` (B, F, 3)
            the sensed fingertip displacement, metres.
        """
        lo, hi = self.plant.command_lower, self.plant.command_upper
        c = self.c
        u = torch.rand(c.shape, generator=self.generator, dtype=c.dtype).to(c.device)
        du = (2.0 * u - 1.0) * self.step_size * self.plant.command_mask
        outside = (c + du > hi) | (c + du < lo)
        du = torch.where(outside, -du, du)
        c_next = self.plant.clamp(c + du)
        du = c_next - c
        self.plant.apply(c_next, self.hold_s)
        theta_next, x_next = self.plant.sense()
        theta, dx = self.theta, x_next - self.x
        self.c, self.theta, self.x = c_next, theta_next, x_next
        self.movements += self.batch
        return theta, du, dx
