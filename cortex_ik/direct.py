"""The DIRECT network: a learned map G(θ) from fingertip displacements to joint rotations.

Gentili et al. (2011), section II.B, equations (3)–(4): for actuator dimension i, workspace dimension
j, basis unit k and joint m,

    g_ij(θ) = Σ_k (A_ijk / Σ_k' A_ijk') (w_ijk + Σ_m c_ijkm z_ijkm)        (3)
    c_ijkm(θ) = (θ_m − μ_ijkm) / σ_ijkm                                  (4)

with A_ijk = exp(−½ Σ_m c_ijkm²) a Gaussian "context field" over the joint configuration. Each basis
unit is a local linear model of g_ij around its centre μ; the normalised activations blend them.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from cortex_ik._validate import as_float_tensor, check_finite, check_int, check_last_dim

__all__ = ["DirectNet", "PositionModel", "FourierPositionModel", "POSITION_MODELS", "POSITION_BASES",
           "forward_model_net", "position_model_net", "stack_networks"]

_SIGMA_FLOOR = 1e-4  # rad; keeps c = (θ − μ)/σ finite whatever the raw parameter does


def _inv_softplus(y: torch.Tensor) -> torch.Tensor:
    return y + torch.log(-torch.expm1(-y))


def _joint_box(lower, upper, joint_mask, factory: dict) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Checked (n,) or (F, W) joint limits and their (default all-True) mask of real joints, for a network's box."""
    lower = as_float_tensor("lower", lower).to(**factory)
    upper = as_float_tensor("upper", upper).to(**factory)
    if lower.ndim == 0 or lower.ndim > 2:
        lower, upper = lower.reshape(-1), upper.reshape(-1)
    check_finite("lower", lower)
    check_finite("upper", upper)
    if joint_mask is None:
        mask = torch.ones(lower.shape, dtype=torch.bool, device=lower.device)
    else:
        mask = torch.as_tensor(joint_mask, device=lower.device)
        if mask.dtype != torch.bool or mask.shape != lower.shape:
            raise ValueError(f"joint_mask: expected a bool tensor of shape {tuple(lower.shape)}, "
                             f"got {mask.dtype} {tuple(mask.shape)}")
    if (lower.numel() == 0 or lower.shape != upper.shape or not bool((upper > lower)[mask].all())
            or not bool(mask.any(-1).all())):
        raise ValueError(f"lower, upper: expected equal shapes with upper > lower, got {lower} and {upper}")
    return lower, upper, mask


def _checked_posture(model, q) -> torch.Tensor:
    """A network's (..., n) or hand's (..., F, W) postures, checked and in its dtype and device (``model.w``'s)."""
    q = as_float_tensor("q", q)
    check_last_dim("q", q, model.n_joints, "joint angles, rad")
    if model.chain_shape and (q.ndim < 2 or q.shape[-2] != model.chain_shape[0]):
        raise ValueError(f"q: expected shape (..., {model.chain_shape[0]}, {model.n_joints}) (one row per finger, "
                         f"rad), got {tuple(q.shape)}")
    return q.to(model.w)


def _checked_fingers_posture(model, q, fingers: torch.Tensor) -> torch.Tensor:
    """``fingers_forward``'s (..., F', W) postures of the fingers ``fingers`` of a hand's model, checked and in its
    dtype and device."""
    if not model.chain_shape:
        raise ValueError("fingers_forward: expected a hand's model (one with a finger axis)")
    q = as_float_tensor("q", q)
    check_last_dim("q", q, model.n_joints, "joint angles, rad")
    if q.ndim < 2 or q.shape[-2] != fingers.numel():
        raise ValueError(f"q: expected shape (..., {fingers.numel()}, {model.n_joints}) (one row per finger "
                         f"named in fingers), got {tuple(q.shape)}")
    return q.to(model.w)


def _check_finger_index(model, index, what: str) -> None:
    """``finger(index)``'s index: a hand's (``what`` names the object in the error, "network" or "model")."""
    if not model.chain_shape:
        raise ValueError(f"finger: this is a single finger's {what}; it has no finger axis")
    if not (isinstance(index, int) and 0 <= index < model.chain_shape[0]):
        raise ValueError(f"finger: expected an index in [0, {model.chain_shape[0]}), got {index!r}")


class DirectNet(nn.Module):
    """Radial-basis network G(θ): (..., n) joint angles → (..., n, 3) joint rotation per unit displacement.

    (Or (..., U, 3) command change per unit displacement, with ``output_mask``: the network of a command plant.)

    Args:
        lower, upper: (n,) joint limits in rad; the centres are initialised inside them. (F, W) limits make a
            *hand* network: F independent networks, one per finger, stacked along a leading finger axis and
            padded to W joints (see ``joint_mask``); it maps (..., F, W) postures to (..., F, W, 3).
        joint_mask: (F, W) bool, True on each finger's real joints (default: all); padded joints have
            ``lower = upper = 0``, are held at 0 and take no part in any finger's network.
        output_mask: (F, U) bool (or (U,) for one finger), True on each finger's real outputs, when the network's
            outputs are not its inputs: on a command plant G(θ) maps a fingertip displacement to a change of the
            U commands, with θ the sensed joints (passive ones included). Default: the outputs are the joints
            (``joint_mask``). Padded outputs have zero rows of w and z, which every learner keeps.
        n_basis: K, the number of Gaussian units per context field.
        n_space: workspace dimensions (3).
        shared_context: if True, one set of K centres and widths serves every (i, j) pair (μ_km, σ_km),
            n·3 times fewer context parameters and activations than the paper's per-(i, j) fields
            (μ_ijkm, σ_ijkm); w_ijk and z_ijkm stay per (i, j) in both cases.
        width: σ at initialisation, as a multiple of each joint's range divided by K^(1/n)
            (the mean spacing of K points in the joint box).
        generator: torch.Generator for the initialisation (seeds the Sobol scramble).
        device, dtype: factory arguments.

    Parameters (learnable), with ``*F`` the finger axis of a hand network: ``mu`` (*F, n, 3, K, n) or
    (*F, K, n); ``raw_sigma`` of the same shape with ``sigma = softplus(raw_sigma) + 1e-4``; ``w`` (*F, n, 3, K);
    ``z`` (*F, n, 3, K, n).

    Initialisation (:meth:`reset_parameters`): the centres are a scrambled Sobol sample of the joint box,
    the same K points for every (i, j) (so a fresh per-(i, j) network equals a fresh shared one); σ is
    ``width × range / K^(1/n)`` per joint; w = z = 0, so G = 0 and the untrained finger does not move. Each
    finger of a hand network draws its own sample in its own joint box; a padded joint's centres are 0 and its
    coordinate c is 0 at every posture, so it changes no activation and, with its rows and columns of w and z at
    0 (which every learner keeps), a hand network's finger equals the finger's own network (:meth:`finger`).

    Activations are normalised with a log-domain softmax over k, so far from every centre they stay
    finite instead of dividing 0 by 0.
    """

    def __init__(
        self,
        lower,
        upper,
        *,
        joint_mask=None,
        output_mask=None,
        n_basis: int = 64,
        n_space: int = 3,
        shared_context: bool = True,
        width: float = 1.0,
        generator: torch.Generator | None = None,
        device=None,
        dtype=None,
    ):
        super().__init__()
        factory = {"device": device, "dtype": dtype or torch.get_default_dtype()}
        lower, upper, mask = _joint_box(lower, upper, joint_mask, factory)
        if output_mask is None:
            out_mask = mask
        else:
            out_mask = torch.as_tensor(output_mask, device=lower.device)
            if (out_mask.dtype != torch.bool or out_mask.shape[:-1] != lower.shape[:-1] or out_mask.shape[-1] == 0
                    or not bool(out_mask.any(-1).all())):
                want = ", ".join([*map(str, lower.shape[:-1]), "U"])
                raise ValueError(f"output_mask: expected a bool tensor of shape ({want}) with an output per finger, "
                                 f"got {out_mask.dtype} {tuple(out_mask.shape)}")
        check_int("n_basis", n_basis)
        check_int("n_space", n_space)
        if generator is not None and not isinstance(generator, torch.Generator):
            raise ValueError(f"generator: expected a torch.Generator or None, got {type(generator).__name__}")
        if not (isinstance(width, (int, float)) and not isinstance(width, bool) and math.isfinite(width) and width > 0):
            raise ValueError(f"width: expected a finite positive number, got {width!r}")
        n = lower.shape[-1]
        self.chain_shape: tuple[int, ...] = tuple(lower.shape[:-1])  # () or (F,)
        self.n_joints, self.n_space, self.n_basis = n, n_space, n_basis
        self.n_outputs = int(out_mask.shape[-1])  # U: the rows of G (= n_joints unless output_mask says otherwise)
        self.shared_context = bool(shared_context)
        self.width = float(width)
        self.register_buffer("lower", torch.where(mask, lower, torch.zeros_like(lower)))
        self.register_buffer("upper", torch.where(mask, upper, torch.zeros_like(upper)))
        self.register_buffer("joint_mask", mask)
        if output_mask is not None:  # only then: a network whose outputs are its joints keeps its state_dict keys
            self.register_buffer("output_mask", out_mask)
        f, u = self.chain_shape, self.n_outputs
        ctx = (*f, n_basis, n) if self.shared_context else (*f, u, n_space, n_basis, n)
        self.mu = nn.Parameter(torch.empty(ctx, **factory))
        self.raw_sigma = nn.Parameter(torch.empty(ctx, **factory))
        self.w = nn.Parameter(torch.empty(*f, u, n_space, n_basis, **factory))
        self.z = nn.Parameter(torch.empty(*f, u, n_space, n_basis, n, **factory))
        p = "f" if f else ""  # the einsum letter of the finger axis, if any
        self._eq_local = f"...{p}km,{p}ijkm->...{p}ijk"
        self._eq_blend = f"...{p}k,...{p}ijk->...{p}ij"
        self.reset_parameters(generator=generator)

    @property
    def n_fingers(self) -> int | None:
        """F for a hand network, None for a single finger's."""
        return self.chain_shape[0] if self.chain_shape else None

    @torch.no_grad()
    def reset_parameters(self, generator: torch.Generator | None = None) -> None:
        """Sobol centres in the joint box, σ from their spacing, w = z = 0 (see the class docstring)."""
        lower = self.lower.reshape(-1, self.n_joints)  # (F', n), F' = 1 for a single finger
        upper = self.upper.reshape(-1, self.n_joints)
        mask = self.joint_mask.reshape(-1, self.n_joints)
        centres = torch.zeros(lower.shape[0], self.n_basis, self.n_joints, dtype=lower.dtype, device=lower.device)
        sigma = torch.ones_like(centres)
        for f in range(lower.shape[0]):
            real = int(mask[f].sum())  # padded joints come last
            seed = int(torch.randint(0, 2**31 - 1, (1,), generator=generator).item())
            sobol = torch.quasirandom.SobolEngine(real, scramble=True, seed=seed)
            u = sobol.draw(self.n_basis, dtype=torch.float64).to(lower)  # (K, n_f) in [0, 1)
            span = upper[f, :real] - lower[f, :real]
            centres[f, :, :real] = lower[f, :real] + u * span
            sigma[f, :, :real] = (self.width * span / self.n_basis ** (1.0 / real)).expand(self.n_basis, real)
        raw = _inv_softplus(sigma - _SIGMA_FLOOR)
        if not bool(torch.isfinite(raw).all()):
            raise ValueError(f"width: {self.width!r} gives widths σ that {self.raw_sigma.dtype} cannot hold")
        centres = centres.reshape(*self.chain_shape, self.n_basis, self.n_joints)
        raw = raw.reshape(*self.chain_shape, self.n_basis, self.n_joints)
        if not self.shared_context:
            expand = (*self.chain_shape, self.n_outputs, self.n_space, self.n_basis, self.n_joints)
            centres = centres[..., None, None, :, :].expand(expand)
            raw = raw[..., None, None, :, :].expand(expand)
        self.mu.copy_(centres)
        self.raw_sigma.copy_(raw)
        self.w.zero_()
        self.z.zero_()

    @property
    def sigma(self) -> torch.Tensor:
        """Widths σ > 0 of the Gaussian units, rad (shape of ``mu``)."""
        return F.softplus(self.raw_sigma) + _SIGMA_FLOOR

    @sigma.setter
    def sigma(self, value: torch.Tensor) -> None:
        value = torch.as_tensor(value, dtype=self.raw_sigma.dtype, device=self.raw_sigma.device)
        if not bool((value > _SIGMA_FLOOR).all()):
            raise ValueError(f"sigma: expected every width > {_SIGMA_FLOOR} rad")
        with torch.no_grad():
            self.raw_sigma.copy_(_inv_softplus(value.expand_as(self.raw_sigma) - _SIGMA_FLOOR))

    def _check(self, q) -> torch.Tensor:
        return _checked_posture(self, q)

    def context(self, q) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalised activations and local coordinates of the context field, equation (4).

        Args:
            q: (..., n) joint angles, rad.

        Returns:
            ``phi``: (..., K) if shared else (..., n, 3, K), the normalised activations A/ΣA;
            ``c``: (..., K, n) if shared else (..., n, 3, K, n), the coordinates (θ_m − μ)/σ
            (with a hand network's finger axis before K, or before the first n).
        """
        q = self._check(q)
        if self.shared_context:
            c = (q[..., None, :] - self.mu) / self.sigma  # (..., K, n)
        else:
            c = (q[..., None, None, None, :] - self.mu) / self.sigma  # (..., n, 3, K, n)
        log_a = -0.5 * (c * c).sum(-1)  # squared distance: no sqrt at 0
        return torch.softmax(log_a, dim=-1), c

    def forward(self, q) -> torch.Tensor:
        """G(θ), equation (3).

        Args:
            q: (..., n) joint angles, rad, or (..., F, W) for a hand network (cast to the module's dtype and
                device).

        Returns:
            (..., n, 3) joint rotation (rad) per metre of fingertip displacement ((..., F, W, 3) for a hand).

        A shared-context network evaluates equation (3) in the factored form of :meth:`_g_factored` (a few
        batched matrix products over the fingers, no (B, n, 3, K) intermediate: 4–5× faster than the direct
        form at 4096 postures, and as fast at 18); per-(i, j) networks use :meth:`_g_direct`.
        """
        q = self._check(q)
        if self.shared_context:
            return self._g_factored(q)
        return self._g_direct(q)

    def _g_direct(self, q: torch.Tensor) -> torch.Tensor:
        """Equation (3) as written: activations, local coordinates, blend. (..., n) → (..., n, 3)."""
        phi, c = self.context(q)
        if self.shared_context:
            local = self.w + torch.einsum(self._eq_local, c, self.z)  # (..., *F, n, 3, K)
            return torch.einsum(self._eq_blend, phi, local)
        local = self.w + (c * self.z).sum(-1)  # (..., *F, n, 3, K)
        return (phi * local).sum(-1)

    def _cached(self, name: str, build):
        """``build()``, kept under attribute ``name`` while no gradient is being recorded and no parameter has
        changed (their version counters), so a reaching loop under ``torch.no_grad`` computes a parameter-side
        product once per movement, not once per step."""
        params = (self.mu, self.raw_sigma, self.w, self.z)
        key = tuple((p.data_ptr(), p._version) for p in params)
        caching = not torch.is_grad_enabled() and not torch.compiler.is_compiling()
        if caching and getattr(self, name, (None,))[0] == key:
            return getattr(self, name)[1]
        value = build()
        if caching:
            setattr(self, name, (key, value))
        return value

    def _factors(self) -> tuple[torch.Tensor, ...]:
        """The parameter side of :meth:`_g_factored`, finger-major (F = 1 for a single finger's network; cached,
        :meth:`_cached`)."""
        return self._cached("_factor_cache", self._build_factors)

    def _build_factors(self) -> tuple[torch.Tensor, ...]:
        n, u, n_space, k = self.n_joints, self.n_outputs, self.n_space, self.n_basis
        one = not self.chain_shape
        mu = self.mu[None] if one else self.mu  # (F, K, n)
        sigma = self.sigma[None] if one else self.sigma
        w = self.w[None] if one else self.w  # (F, U, 3, K)
        z = self.z[None] if one else self.z  # (F, U, 3, K, n)
        n_f = mu.shape[0]
        inv2 = sigma.reciprocal().square()  # (F, K, n): s_km²
        zs = z / sigma[:, None, None]  # (F, U, 3, K, n): z_ijkm s_km
        a = w - (zs * mu[:, None, None]).sum(-1)  # (F, U, 3, K)
        factors = (
            inv2.mT,  # (F, n, K)
            (mu * inv2).mT,  # (F, n, K)
            (mu * mu * inv2).sum(-1)[:, None, :],  # (F, 1, K)
            a.reshape(n_f, u * n_space, k).mT,  # (F, K, U·3)
            zs.permute(0, 3, 4, 1, 2).reshape(n_f, k, n * u * n_space),  # (F, K, n_m·U·3)
        )
        return factors

    def _g_factored(self, q: torch.Tensor) -> torch.Tensor:
        """Equation (3) of a shared context field as batched (F, B, K) × (F, K, ·) products.

        With s_km = 1/σ_km,

            log A_k = −½ (θ²·s_k² − 2 θ·(μ_k s_k²) + Σ_m μ_km² s_km²)
            g_ij    = Σ_k φ_k (w_ijk − Σ_m μ_km s_km z_ijkm) + Σ_m θ_m Σ_k φ_k s_km z_ijkm,   φ = softmax_k(log A)

        Equal to :meth:`_g_direct` to rounding (the expanded square cancels a little: ~1e-14 relative in
        float64). q: (..., *F, n) → (..., *F, U, 3); the fingers are the batch axis of every product.
        """
        n, u, n_space = self.n_joints, self.n_outputs, self.n_space
        quad, bias, blend = self._g_blend()
        n_f = quad.shape[0]
        lead = q.shape[: q.ndim - 1 - len(self.chain_shape)]
        qf = q.reshape(-1, n_f, n).transpose(0, 1)  # (F, B, n)
        phi = torch.softmax(torch.cat([qf * qf, qf], dim=-1) @ quad + bias, dim=-1)  # (F, B, K)
        both = phi @ blend  # (F, B, U·3 + n_m·U·3): [G₀ | H] in one product
        cols = u * n_space
        h = both[..., cols:].reshape(n_f, -1, n, cols)  # (F, B, n_m, U·3)
        g = both[..., :cols] + (qf[..., :, None] * h).sum(-2)  # Σ_m θ_m h_m (elementwise: n_m is small)
        return g.transpose(0, 1).reshape(*lead, *self.chain_shape, u, n_space)

    def _g_blend(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`_factors` laid out for :meth:`_g_factored`'s two products: ``quad`` (F, 2n, K) and ``bias``
        (F, 1, K), so that [θ², θ] @ quad + bias = log A, and ``blend`` = [a | zs] (F, K, U·3 + n·U·3) (cached like
        them)."""
        return self._cached("_blend_cache", self._build_blend)

    def _build_blend(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        inv2_t, mu_inv2_t, mu2, a_t, zs_p = self._factors()
        return torch.cat([-0.5 * inv2_t, mu_inv2_t], dim=-2), -0.5 * mu2, torch.cat([a_t, zs_p], dim=-1)

    def features(self, q, dx) -> torch.Tensor:
        """Regressors of the linear-in-(w, z) model: Δθ_i = ⟨features_i, (w_i, z_i)⟩.

        Args:
            q: (B, *F, n) joint angles, rad. dx: (B, *F, 3) fingertip displacements, metres.

        Returns:
            (B, *F, n, 3·K·(1+n)) if per-(i, j), or (B, *F, 1, 3·K·(1+n)) if shared (the same for every i).
            The parameter vector of output i is ``torch.cat([w[..., i, :, :, None], z[..., i, :, :, :]], -1)``
            flattened, as :meth:`linear_parameters` lays it out.
        """
        dx = as_float_tensor("dx", dx)
        check_last_dim("dx", dx, self.n_space, "fingertip displacements, metres")
        q = self._check(q)
        item = len(self.chain_shape) + 1
        if q.ndim != item + 1 or tuple(dx.shape) != (*q.shape[:-1], self.n_space):
            shape = ", ".join(["B", *map(str, self.chain_shape)])
            raise ValueError(f"q, dx: expected shapes ({shape}, {self.n_joints}) and ({shape}, {self.n_space}), got "
                             f"{tuple(q.shape)} and {tuple(dx.shape)}")
        dx = dx.to(self.w)
        phi, c = self.context(q)
        ones = torch.ones_like(c[..., :1])
        basis = torch.cat([ones, c], dim=-1)  # (B, *F, [n, 3,] K, 1+n)
        if self.shared_context:
            f = dx[..., :, None, None] * (phi[..., None] * basis)[..., None, :, :]  # (B, *F, 3, K, 1+n)
            return f.reshape(*f.shape[:-3], 1, -1)
        f = dx[..., None, :, None, None] * phi[..., None] * basis  # (B, *F, U, 3, K, 1+n)
        return f.reshape(*f.shape[:-4], self.n_outputs, -1)

    @torch.no_grad()
    def set_linear_parameters(self, theta: torch.Tensor) -> None:
        """Write (*F, n, 3·K·(1+n)) solved coefficients back into w and z (see :meth:`features`)."""
        theta = as_float_tensor("theta", theta)
        n_feat = self.n_space * self.n_basis * (1 + self.n_joints)
        if tuple(theta.shape) != (*self.chain_shape, self.n_outputs, n_feat):
            raise ValueError(f"theta: expected shape {(*self.chain_shape, self.n_outputs, n_feat)}, "
                             f"got {tuple(theta.shape)}")
        theta = theta.reshape(*theta.shape[:-1], self.n_space, self.n_basis, 1 + self.n_joints)
        self.w.copy_(theta[..., 0])
        self.z.copy_(theta[..., 1:])

    def linear_parameters(self) -> torch.Tensor:
        """(*F, n, 3·K·(1+n)) the current (w, z), laid out as :meth:`features` expects."""
        return torch.cat([self.w[..., None], self.z], dim=-1).reshape(*self.chain_shape, self.n_outputs, -1)

    def feature_mask(self) -> torch.Tensor:
        """(*F, 3·K·(1+n)) bool: True on the features a finger really has (its padded joints' are always 0)."""
        basis = torch.cat([self.joint_mask.new_ones(*self.chain_shape, 1), self.joint_mask], dim=-1)  # (*F, 1+n)
        return basis[..., None, None, :].expand(*self.chain_shape, self.n_space, self.n_basis, -1).reshape(
            *self.chain_shape, -1)

    def finger(self, index: int) -> DirectNet:
        """Finger ``index`` of a hand network as its own single-finger network (a copy, its real joints only)."""
        _check_finger_index(self, index, "network")
        n = int(self.joint_mask[index].sum())
        outputs = getattr(self, "output_mask", None)
        u = n if outputs is None else int(outputs[index].sum())
        net = DirectNet(self.lower[index, :n], self.upper[index, :n], n_basis=self.n_basis, n_space=self.n_space,
                        output_mask=None if outputs is None else outputs.new_ones(u),
                        shared_context=self.shared_context, width=self.width, device=self.w.device,
                        dtype=self.w.dtype)
        with torch.no_grad():
            if self.shared_context:
                net.mu.copy_(self.mu[index, :, :n])
                net.raw_sigma.copy_(self.raw_sigma[index, :, :n])
            else:
                net.mu.copy_(self.mu[index, :u, :, :, :n])
                net.raw_sigma.copy_(self.raw_sigma[index, :u, :, :, :n])
            net.w.copy_(self.w[index, :u])
            net.z.copy_(self.z[index, :u, :, :, :n])
        return net

    def extra_repr(self) -> str:
        kind = "shared" if self.shared_context else "per-(i,j)"
        fingers = f"n_fingers={self.chain_shape[0]}, " if self.chain_shape else ""
        return f"{fingers}n_joints={self.n_joints}, n_space={self.n_space}, n_basis={self.n_basis}, context={kind}"


class PositionModel(DirectNet):
    """A forward model of where the fingertip is, x(θ) ≈ P(θ), whose Jacobian A(θ) = ∂P/∂θ is the forward model.

    The same network as :class:`DirectNet` (equations (3)–(4), one shared context field) with one input
    dimension and the three fingertip coordinates as outputs: P_l(θ) = Σ_k φ_k(θ) (w_lk + Σ_m c_km z_lkm), a blend
    of local linear models of the fingertip's position. It learns from what babbling sees, the posture and the
    fingertip there, by the same least-squares learner (``features(q, ones)`` against the seen x): K(1+n)
    features per finger, against 3·K(1+n) for G and n·K(1+n) for a forward model of displacements (Δx ≈ A Δθ).
    A smooth position is what such a blend fits well, and its derivative is then close to the kinematics' own
    Jacobian; its damped inverse (:class:`~cortex_ik.controllers.ForwardModelController`) restores the large gains
    near a singularity that a smooth G cannot have.

    Calling the model returns A(θ) (..., 3, n) m/rad (a hand's (..., F, 3, W)), as a forward model of
    displacements does, so every controller that takes a forward model takes this one; :meth:`position` gives
    P(θ). Both are differentiable in θ and in the parameters.

    Args:
        lower, upper, joint_mask, n_basis, width, generator, device, dtype: as for :class:`DirectNet`.
    """

    def __init__(self, lower, upper, *, joint_mask=None, n_basis: int = 64, width: float = 1.0,
                 generator: torch.Generator | None = None, device=None, dtype=None):
        lower_t = as_float_tensor("lower", lower)
        shape = (*lower_t.shape[:-1], 3) if lower_t.ndim == 2 else (3,)
        outputs = torch.ones(shape, dtype=torch.bool, device=device)
        super().__init__(lower, upper, joint_mask=joint_mask, output_mask=outputs, n_basis=n_basis, n_space=1,
                         shared_context=True, width=width, generator=generator, device=device, dtype=dtype)

    def position(self, q) -> torch.Tensor:
        """P(θ): (..., n) joint angles, rad → (..., 3) fingertip, metres (a hand's (..., F, W) → (..., F, 3))."""
        return super().forward(q)[..., 0]

    def forward(self, q) -> torch.Tensor:
        """A(θ) = ∂P/∂θ, (..., n) → (..., 3, n) m/rad, in closed form.

        With s_km = c_km/σ_km = (θ_m − μ_km)/σ_km² and L_lk = w_lk + Σ_m c_km z_lkm the local models,
        ∂φ_k/∂θ_m = φ_k (s̄_m − s_km) with s̄_m = Σ_k φ_k s_km, so

            A_lm = Σ_k φ_k z_lkm / σ_km − Σ_k φ_k L_lk s_km + P_l s̄_m,

        evaluated as batched (F, B, K) × (F, K, ·) products over the fingers, as :meth:`DirectNet._g_factored`
        evaluates equation (3) (s_km is linear in θ_m, so its sums split into θ_m Σ_k (·)/σ_km² − Σ_k (·) μ_km/σ_km²).
        """
        return self._jacobian_of(self._check(q), self._jacobian_factors())

    def fingers_forward(self, q, fingers: torch.Tensor) -> torch.Tensor:
        """:meth:`forward` of some of a hand's fingers: ``q`` (..., F', W) the postures of fingers ``fingers``
        (an (F',) index into the finger axis) → (..., F', 3, W), ``forward`` of the whole hand's postures at those
        fingers, from the products of those fingers only (what a limit-aware plan needs where only some fingers
        are blocked)."""
        q = _checked_fingers_posture(self, q, fingers)
        factors = tuple(f.index_select(0, fingers) for f in self._jacobian_factors())
        return self._jacobian_of(q, factors)

    def _jacobian_of(self, q: torch.Tensor, factors: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """:meth:`forward` of checked postures (..., F, n) from :meth:`_jacobian_factors` (or some fingers' rows)."""
        n = self.n_joints
        quad, mu2, a_lk, phi_side, zs_m, s_cat = factors
        n_f, k = quad.shape[0], self.n_basis
        lead = q.shape[: q.ndim - 1 - len(self.chain_shape)]
        qf = q.reshape(-1, n_f, n).transpose(0, 1)  # (F, B, n)
        b = qf.shape[1]
        phi = torch.softmax(-0.5 * (torch.cat([qf * qf, qf], dim=-1) @ quad + mu2), dim=-1)  # (F, B, K)
        sums = phi @ phi_side  # (F, B, 3n + 2n): Σ_k φ_k z_lkm/σ_km, then Σ_k φ_k (1/σ², μ/σ²)_km
        direct = sums[..., : 3 * n].reshape(n_f, b, n, 3).transpose(-1, -2)  # (F, B, 3, n)
        bar = sums[..., 3 * n:]  # (F, B, 2n)
        local = a_lk + (qf @ zs_m).reshape(n_f, b, 3, k)  # (F, B, 3, K): L_lk
        pl = phi[:, :, None, :] * local  # φ_k L_lk
        pos = pl.sum(-1)  # (F, B, 3)
        moments = (pl.reshape(n_f, b * 3, k) @ s_cat).reshape(n_f, b, 3, 2 * n)  # Σ_k φ_k L_lk (1/σ², μ/σ²)_km
        spread = qf[..., None, :] * moments[..., :n] - moments[..., n:]  # Σ_k φ_k L_lk s_km
        s_bar = qf * bar[..., :n] - bar[..., n:]  # (F, B, n): Σ_k φ_k s_km
        jac = direct - spread + pos[..., :, None] * s_bar[..., None, :]  # (F, B, 3, n)
        return jac.transpose(0, 1).reshape(*lead, *((n_f,) if self.chain_shape else ()), 3, n)

    def _jacobian_factors(self) -> tuple[torch.Tensor, ...]:
        """The parameter side of :meth:`forward`: :meth:`_factors` and three more, laid out for its products
        (cached like them, :meth:`_cached`)."""
        return self._cached("_jacobian_cache", self._build_jacobian_factors)

    def _build_jacobian_factors(self) -> tuple[torch.Tensor, ...]:
        inv2_t, mu_inv2_t, mu2, a_t, zs_p = self._factors()
        n_f, k, n = inv2_t.shape[0], self.n_basis, self.n_joints
        zs_m = zs_p.reshape(n_f, k, n, 3).permute(0, 2, 3, 1).reshape(n_f, n, 3 * k)  # (F, n, 3·K): z_lkm/σ_km
        s_cat = torch.cat([inv2_t, mu_inv2_t], dim=-2).mT.contiguous()  # (F, K, 2n): 1/σ², μ/σ²
        return (torch.cat([inv2_t, -2.0 * mu_inv2_t], dim=-2),  # (F, 2n, K): [θ², θ] → Σ_m (θ² − 2θμ)/σ²
                mu2, a_t.mT[:, None].contiguous(),  # (F, 1, 3, K) a_lk
                torch.cat([zs_p, s_cat], dim=-1), zs_m, s_cat)  # (F, K, 3n + 2n)

    def _jacobian_direct(self, q) -> torch.Tensor:
        """:meth:`forward` from the context field as written (the reference the factored form is tested against)."""
        q = self._check(q)
        phi, c = self.context(q)  # (..., *F, K), (..., *F, K, n)
        sigma = self.sigma  # (*F, K, n)
        s = c / sigma
        w, z = self.w[..., 0, :], self.z[..., 0, :, :]  # (*F, 3, K), (*F, 3, K, n)
        local = w + torch.einsum("...km,...lkm->...lk", c, z)  # (..., *F, 3, K)
        pl = phi[..., None, :] * local  # (..., *F, 3, K): φ_k L_lk
        s_bar = (phi[..., None] * s).sum(-2)  # (..., *F, n)
        direct = torch.einsum("...k,...lkm->...lm", phi, z / sigma[..., None, :, :])  # (..., *F, 3, n)
        return direct - pl @ s + pl.sum(-1)[..., :, None] * s_bar[..., None, :]

    def finger(self, index: int) -> PositionModel:
        """Finger ``index`` of a hand's model as its own single-finger :class:`PositionModel` (a copy)."""
        own = super().finger(index)
        model = PositionModel(own.lower, own.upper, n_basis=self.n_basis, width=self.width, device=own.w.device,
                              dtype=own.w.dtype)
        model.load_state_dict(own.state_dict())
        return model

    def extra_repr(self) -> str:
        fingers = f"n_fingers={self.chain_shape[0]}, " if self.chain_shape else ""
        return f"{fingers}n_joints={self.n_joints}, n_basis={self.n_basis}, outputs=fingertip position"


class FourierPositionModel(nn.Module):
    """A forward model of where the fingertip is, x(θ) ≈ P(θ) = W φ(θ), over a product of Fourier terms in the joints.

    φ(θ) is every product, one factor per joint, of (1, cos hθ_m, sin hθ_m), h = 1 … H (``order``), each term taken
    about the middle of the joint's range and scaled to order one over it (:meth:`_factors`; the same span): (2H + 1)^n
    features per finger (81 for four joints and H = 1, 243 for five). The fingertip of a chain of revolute joints is
    exactly such a sum with H = 1 (each joint's rotation enters its link's pose through cos θ_m and sin θ_m once),
    whatever the links' lengths and axes, so babbling learns it to the ridge's bias over the whole joint box, the
    edges included, where :class:`PositionModel`'s local linear models extrapolate (docs/hands.md, "The position
    model's basis"). What it assumes is revolute joints: a mimic joint turning m times its driver needs H ≥ m, and
    a prismatic joint is only approximated. It learns by the same least-squares learner as :class:`PositionModel`
    (``features(q, ones)`` against the seen x), and presents the same interface: calling it gives A(θ) = ∂P/∂θ
    (..., 3, n) m/rad (a hand's (..., F, 3, W)), :meth:`position` gives P(θ).

    Args:
        lower, upper: (n,) joint limits in rad, or (F, W) for a hand's model (padded joints ``lower = upper = 0``).
        joint_mask: (F, W) bool, True on each finger's real joints (padded joints come last; default: all).
        order: H, the highest harmonic per joint.
        device, dtype: factory arguments.

    Parameters: ``w`` (*F, 3, (2H + 1)^n), the coefficients of each fingertip coordinate.
    """

    #: Class-level markers of the interface the learners and loops read (the same as PositionModel's).
    shared_context = True
    n_space = 1

    def __init__(self, lower, upper, *, joint_mask=None, order: int = 1, device=None, dtype=None):
        super().__init__()
        factory = {"device": device, "dtype": dtype or torch.get_default_dtype()}
        lower, upper, mask = _joint_box(lower, upper, joint_mask, factory)
        check_int("order", order)
        n = lower.shape[-1]
        n_feat = (2 * order + 1) ** n
        if n_feat > 50_000:
            raise ValueError(f"order: {order} gives (2·{order} + 1)^{n} = {n_feat} features per finger; "
                             f"use a smaller order (or the Gaussian basis) for {n} joints")
        self.chain_shape: tuple[int, ...] = tuple(lower.shape[:-1])
        self.n_joints, self.order, self.n_outputs = n, int(order), 3
        self.register_buffer("lower", torch.where(mask, lower, torch.zeros_like(lower)))
        self.register_buffer("upper", torch.where(mask, upper, torch.zeros_like(upper)))
        self.register_buffer("joint_mask", mask)
        # derived from the limits and the order, so not saved: a checkpoint holds the limits, the mask and w
        self.register_buffer("harmonics", torch.arange(1, order + 1, **factory), persistent=False)
        half = torch.where(mask, (upper - lower) / 2, torch.zeros_like(lower))[..., None] * self.harmonics  # (*F, n, H)
        real = half > 0
        self.register_buffer("centre", torch.where(mask, (upper + lower) / 2, torch.zeros_like(lower)),
                             persistent=False)
        self.register_buffer("cos_scale", torch.where(real, 1.0 - torch.cos(half.clamp(max=math.pi)), 1.0),
                             persistent=False)
        self.register_buffer("sin_scale", torch.where(real, torch.sin(half.clamp(max=math.pi / 2)), 1.0),
                             persistent=False)
        per = 2 * order + 1
        digits = torch.arange(n_feat, device=lower.device)
        powers = per ** torch.arange(n - 1, -1, -1, device=lower.device)
        const = (digits[:, None] // powers) % per == 0  # (X, n): joint m's factor is the constant one
        self.register_buffer("_feature_mask", (const | mask[..., None, :]).all(-1), persistent=False)
        self.w = nn.Parameter(torch.zeros(*self.chain_shape, 3, n_feat, **factory))

    @property
    def n_features(self) -> int:
        """(2H + 1)^n, the features per finger (a hand's padded joints' are 0)."""
        return self.w.shape[-1]

    def _check(self, q) -> torch.Tensor:
        return _checked_posture(self, q)

    def _factors(self, q: torch.Tensor, derivative: bool, fingers: torch.Tensor | None = None):
        """Per joint (..., n, 2H + 1): (1, (1 − cos hu)/c_h, sin hu / s_h) with u = θ − (lower + upper)/2, the same
        span as (1, cos hθ, sin hθ); c_h and s_h are each term's largest value over the joint's range, so every
        feature is of order one there and the learner's relative ridge weighs them alike (a joint of a small range
        has cos θ within a few per cent of 1). With ``derivative`` also their θ-derivatives; ``fingers`` picks a
        hand's rows of the joints' centres and scales (q then holds those fingers only)."""
        centre, cos_scale, sin_scale = self.centre, self.cos_scale, self.sin_scale
        if fingers is not None:
            centre, cos_scale, sin_scale = (t.index_select(0, fingers) for t in (centre, cos_scale, sin_scale))
        hu = (q - centre)[..., None] * self.harmonics  # (..., n, H)
        c, s = torch.cos(hu), torch.sin(hu)
        one = torch.ones_like(hu[..., :1])
        b = torch.cat([one, (1.0 - c) / cos_scale, s / sin_scale], dim=-1)
        if not derivative:
            return b, None
        return b, torch.cat([torch.zeros_like(one), self.harmonics * s / cos_scale, self.harmonics * c / sin_scale],
                            dim=-1)

    @staticmethod
    def _product(factors: list[torch.Tensor]) -> torch.Tensor:
        """(..., P^n) the outer product of n (..., P) factors, the first joint's index slowest."""
        out = factors[0]
        for b in factors[1:]:
            out = (out[..., :, None] * b[..., None, :]).flatten(-2)
        return out

    def _phi(self, q: torch.Tensor) -> torch.Tensor:
        b, _ = self._factors(q, False)
        return self._product(list(b.unbind(-2)))

    def _dphi(self, q: torch.Tensor, fingers: torch.Tensor | None = None) -> torch.Tensor:
        """(..., n, P^n): ∂φ/∂θ_m, joint m's factor replaced by its derivative."""
        b, db = self._factors(q, True, fingers)
        n = self.n_joints
        eye = torch.eye(n, dtype=torch.bool, device=q.device)  # (m, j): joint j's factor in ∂φ/∂θ_m
        stacked = torch.where(eye[:, :, None], db[..., None, :, :], b[..., None, :, :])  # (..., n, n, P)
        return self._product(list(stacked.unbind(-2)))

    def feature_mask(self) -> torch.Tensor:
        """(*F, (2H + 1)^n) bool: True on the features a finger really has (those with the constant factor at every
        padded joint; the others repeat them, a padded joint being held at 0)."""
        return self._feature_mask

    def features(self, q, dx) -> torch.Tensor:
        """Regressors of x ≈ W φ(θ): (B, *F, 1, (2H + 1)^n), 0 on :meth:`feature_mask`'s padded ones; ``dx`` is the
        constant input (B, *F, 1) of ones the learner passes for a position model."""
        q = self._check(q)
        return (self._phi(q) * self.feature_mask().to(q.dtype))[..., None, :]

    def linear_parameters(self) -> torch.Tensor:
        """(*F, 3, (2H + 1)^n) the coefficients, laid out as :meth:`features`."""
        return self.w

    def set_linear_parameters(self, theta: torch.Tensor) -> None:
        """Write (*F, 3, (2H + 1)^n) solved coefficients into w."""
        theta = as_float_tensor("theta", theta)
        if tuple(theta.shape) != tuple(self.w.shape):
            raise ValueError(f"theta: expected shape {tuple(self.w.shape)}, got {tuple(theta.shape)}")
        self.w.copy_(theta)

    def position(self, q) -> torch.Tensor:
        """P(θ): (..., n) joint angles, rad → (..., 3) fingertip, metres (a hand's (..., F, W) → (..., F, 3))."""
        q = self._check(q)
        return (self._phi(q)[..., None, :] * self.w).sum(-1)

    def forward(self, q) -> torch.Tensor:
        """A(θ) = ∂P/∂θ = W ∂φ/∂θ: (..., n) → (..., 3, n) m/rad (a hand's (..., F, W) → (..., F, 3, W))."""
        q = self._check(q)
        return self.w @ self._dphi(q).mT

    def fingers_forward(self, q, fingers: torch.Tensor) -> torch.Tensor:
        """:meth:`forward` of some of a hand's fingers: ``q`` (..., F', W) the postures of fingers ``fingers`` (an
        (F',) index into the finger axis) → (..., F', 3, W)."""
        q = _checked_fingers_posture(self, q, fingers)
        return self.w.index_select(0, fingers) @ self._dphi(q, fingers).mT

    def finger(self, index: int) -> FourierPositionModel:
        """Finger ``index`` of a hand's model as its own single-finger model (a copy, its real joints only)."""
        _check_finger_index(self, index, "model")
        n = int(self.joint_mask[index].sum())
        model = FourierPositionModel(self.lower[index, :n], self.upper[index, :n], order=self.order,
                                     device=self.w.device, dtype=self.w.dtype)
        with torch.no_grad():
            keep = self.feature_mask()[index]  # the real features, in the order a finger of n joints lays them out
            model.w.copy_(self.w[index][:, keep])
        return model

    def extra_repr(self) -> str:
        fingers = f"n_fingers={self.chain_shape[0]}, " if self.chain_shape else ""
        return (f"{fingers}n_joints={self.n_joints}, order={self.order}, features={self.n_features}, "
                f"outputs=fingertip position")


#: The models of where the fingertip is (``reach(..., internal_model=)``, a URDF run's forward model).
POSITION_MODELS = (PositionModel, FourierPositionModel)
#: The bases of a babbled position model (``BabbleConfig.position_basis``): PositionModel's Gaussian units, or
#: FourierPositionModel's products of Fourier terms.
POSITION_BASES = ("gaussian", "fourier")


def position_model_net(basis: str, lower, upper, *, joint_mask=None, order: int = 1, device=None, **kwargs):
    """A babbled position model: a :class:`PositionModel` (``basis`` "gaussian"; ``kwargs`` its n_basis, width,
    generator, dtype) or a :class:`FourierPositionModel` of ``order`` ("fourier"; of ``kwargs`` only dtype)."""
    if basis == "fourier":
        return FourierPositionModel(lower, upper, joint_mask=joint_mask, order=order, device=device,
                                    dtype=kwargs.get("dtype"))
    if basis != "gaussian":
        raise ValueError(f"basis: expected one of {', '.join(POSITION_BASES)}, got {basis!r}")
    return PositionModel(lower, upper, joint_mask=joint_mask, device=device, **kwargs)


def forward_model_net(kind: str, lower, upper, *, n_space: int, joint_mask=None, device=None,
                      basis: str = "gaussian", order: int = 1, **kwargs):
    """The network of a babbled forward model: a position model (``kind`` "position", :func:`position_model_net` of
    ``basis`` and ``order``), else a model of displacements, a :class:`DirectNet` with one shared context field and 3
    outputs over ``n_space`` inputs (Δx ≈ A(θ)Δu). ``lower``/``upper`` are (F, n); ``kwargs`` are
    :class:`DirectNet`'s (n_basis, width, ...)."""
    if kind == "position":
        return position_model_net(basis, lower, upper, joint_mask=joint_mask, order=order, device=device, **kwargs)
    outputs = torch.ones(lower.shape[0], 3, dtype=torch.bool, device=device)
    return DirectNet(lower, upper, joint_mask=joint_mask, n_space=n_space, output_mask=outputs, shared_context=True,
                     device=device, **kwargs)


@torch.no_grad()
def stack_networks(nets) -> DirectNet:
    """Hand networks of one layout side by side along the finger axis, as one network (copy c's finger i is finger
    c·F + i, a copy of its parameters): G of the stack at (..., c·F + i, W) is network c's G of finger i, the same
    products finger by finger. :meth:`cortex_ik.hand.Hand.repeated` is the matching plant; together they run
    several networks' reaches in one loop (the training's batched evaluations).

    Raises:
        ValueError: no networks, a network without a finger axis, or networks of different classes or layouts.
    """
    nets = list(nets)
    if not nets:
        raise ValueError("nets: expected one or more networks, got none")
    first = nets[0]
    if isinstance(first, FourierPositionModel):
        return _stack_fourier(nets)
    layout = ("chain_shape", "n_joints", "n_outputs", "n_space", "n_basis", "shared_context", "width")
    for i, net in enumerate(nets):
        if not isinstance(net, DirectNet) or not net.chain_shape:
            raise ValueError(f"nets[{i}]: expected a hand's DirectNet (one with a finger axis), got {net!r}")
        if type(net) is not type(first) or any(getattr(net, a) != getattr(first, a) for a in layout):
            raise ValueError(f"nets[{i}]: its class or layout differs from nets[0]'s")

    def cat(name):
        return torch.cat([getattr(net, name) for net in nets])

    factory = {"generator": torch.Generator().manual_seed(0), "device": first.w.device, "dtype": first.w.dtype}
    if isinstance(first, PositionModel):
        out = PositionModel(cat("lower"), cat("upper"), joint_mask=cat("joint_mask"), n_basis=first.n_basis,
                            width=first.width, **factory)
    else:
        outputs = cat("output_mask") if hasattr(first, "output_mask") else None
        out = DirectNet(cat("lower"), cat("upper"), joint_mask=cat("joint_mask"), output_mask=outputs,
                        n_basis=first.n_basis, n_space=first.n_space, shared_context=first.shared_context,
                        width=first.width, **factory)
    for name in ("mu", "raw_sigma", "w", "z"):
        getattr(out, name).copy_(cat(name))
    return out


@torch.no_grad()
def _stack_fourier(nets) -> FourierPositionModel:
    """:func:`stack_networks` of :class:`FourierPositionModel` hands."""
    first = nets[0]
    for i, net in enumerate(nets):
        if (not isinstance(net, FourierPositionModel) or not net.chain_shape
                or (net.n_joints, net.order) != (first.n_joints, first.order)):
            raise ValueError(f"nets[{i}]: its class or layout differs from nets[0]'s")

    def cat(name):
        return torch.cat([getattr(net, name) for net in nets])

    out = FourierPositionModel(cat("lower"), cat("upper"), joint_mask=cat("joint_mask"), order=first.order,
                               device=first.w.device, dtype=first.w.dtype)
    out.w.copy_(cat("w"))
    return out
