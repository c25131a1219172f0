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

__all__ = ["DirectNet"]

_SIGMA_FLOOR = 1e-4  # rad; keeps c = (θ − μ)/σ finite whatever the raw parameter does
#: Batches at least this large of a shared-context network use the factored evaluation (faster there;
#: below it the direct form's fewer kernel launches win).
FACTORED_MIN_BATCH = 64


def _inv_softplus(y: torch.Tensor) -> torch.Tensor:
    return y + torch.log(-torch.expm1(-y))


class DirectNet(nn.Module):
    """Radial-basis network G(θ): (..., n) joint angles → (..., n, 3) joint rotation per unit displacement.

    Args:
        lower, upper: (n,) joint limits in rad; the centres are initialised inside them.
        n_basis: K, the number of Gaussian units per context field.
        n_space: workspace dimensions (3).
        shared_context: if True, one set of K centres and widths serves every (i, j) pair (μ_km, σ_km),
            n·3 times fewer context parameters and activations than the paper's per-(i, j) fields
            (μ_ijkm, σ_ijkm); w_ijk and z_ijkm stay per (i, j) in both cases.
        width: σ at initialisation, as a multiple of each joint's range divided by K^(1/n)
            (the mean spacing of K points in the joint box).
        generator: torch.Generator for the initialisation (seeds the Sobol scramble).
        device, dtype: factory arguments.

    Parameters (learnable): ``mu`` (n, 3, K, n) or (K, n); ``raw_sigma`` of the same shape with
    ``sigma = softplus(raw_sigma) + 1e-4``; ``w`` (n, 3, K); ``z`` (n, 3, K, n).

    Initialisation (:meth:`reset_parameters`): the centres are a scrambled Sobol sample of the joint box,
    the same K points for every (i, j) (so a fresh per-(i, j) network equals a fresh shared one); σ is
    ``width × range / K^(1/n)`` per joint; w = z = 0, so G = 0 and the untrained finger does not move.

    Activations are normalised with a log-domain softmax over k, so far from every centre they stay
    finite instead of dividing 0 by 0.
    """

    def __init__(
        self,
        lower,
        upper,
        *,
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
        lower = as_float_tensor("lower", lower).to(**factory).reshape(-1)
        upper = as_float_tensor("upper", upper).to(**factory).reshape(-1)
        check_finite("lower", lower)
        check_finite("upper", upper)
        if lower.numel() == 0 or lower.shape != upper.shape or not bool((upper > lower).all()):
            raise ValueError(f"lower, upper: expected equal shapes with upper > lower, got {lower} and {upper}")
        check_int("n_basis", n_basis)
        check_int("n_space", n_space)
        if generator is not None and not isinstance(generator, torch.Generator):
            raise ValueError(f"generator: expected a torch.Generator or None, got {type(generator).__name__}")
        if not (isinstance(width, (int, float)) and not isinstance(width, bool) and math.isfinite(width) and width > 0):
            raise ValueError(f"width: expected a finite positive number, got {width!r}")
        n = lower.numel()
        self.n_joints, self.n_space, self.n_basis = n, n_space, n_basis
        self.shared_context = bool(shared_context)
        self.width = float(width)
        self.register_buffer("lower", lower)
        self.register_buffer("upper", upper)
        ctx = (n_basis, n) if self.shared_context else (n, n_space, n_basis, n)
        self.mu = nn.Parameter(torch.empty(ctx, **factory))
        self.raw_sigma = nn.Parameter(torch.empty(ctx, **factory))
        self.w = nn.Parameter(torch.empty(n, n_space, n_basis, **factory))
        self.z = nn.Parameter(torch.empty(n, n_space, n_basis, n, **factory))
        self.reset_parameters(generator=generator)

    @torch.no_grad()
    def reset_parameters(self, generator: torch.Generator | None = None) -> None:
        """Sobol centres in the joint box, σ from their spacing, w = z = 0 (see the class docstring)."""
        seed = int(torch.randint(0, 2**31 - 1, (1,), generator=generator).item())
        sobol = torch.quasirandom.SobolEngine(self.n_joints, scramble=True, seed=seed)
        u = sobol.draw(self.n_basis, dtype=torch.float64).to(self.lower)  # (K, n) in [0, 1)
        span = self.upper - self.lower
        centres = self.lower + u * span  # (K, n)
        sigma = (self.width * span / self.n_basis ** (1.0 / self.n_joints)).expand_as(centres)
        raw = _inv_softplus(sigma - _SIGMA_FLOOR)
        if not bool(torch.isfinite(raw).all()):
            raise ValueError(f"width: {self.width!r} gives widths σ that {self.raw_sigma.dtype} cannot hold")
        if not self.shared_context:
            centres = centres.expand(self.n_joints, self.n_space, -1, -1)
        self.mu.copy_(centres)
        self.raw_sigma.copy_(raw if self.shared_context else raw.expand_as(self.raw_sigma))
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
        q = as_float_tensor("q", q)
        check_last_dim("q", q, self.n_joints, "joint angles, rad")
        return q.to(self.w)

    def context(self, q) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalised activations and local coordinates of the context field, equation (4).

        Args:
            q: (..., n) joint angles, rad.

        Returns:
            ``phi``: (..., K) if shared else (..., n, 3, K), the normalised activations A/ΣA;
            ``c``: (..., K, n) if shared else (..., n, 3, K, n), the coordinates (θ_m − μ)/σ.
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
            q: (..., n) joint angles, rad (cast to the module's dtype and device).

        Returns:
            (..., n, 3) joint rotation (rad) per metre of fingertip displacement.

        A shared-context network evaluates batches of :data:`FACTORED_MIN_BATCH` or more with
        :meth:`_g_factored` (the same equation as a few matrix products, 4–5× faster at 4096); smaller
        batches and per-(i, j) networks with :meth:`_g_direct`. The branch depends on shapes only.
        """
        q = self._check(q)
        if self.shared_context and q[..., 0].numel() >= FACTORED_MIN_BATCH:
            return self._g_factored(q.reshape(-1, self.n_joints)).reshape(*q.shape[:-1], self.n_joints, self.n_space)
        return self._g_direct(q)

    def _g_direct(self, q: torch.Tensor) -> torch.Tensor:
        """Equation (3) as written: activations, local coordinates, blend. (..., n) → (..., n, 3)."""
        phi, c = self.context(q)
        if self.shared_context:
            local = self.w + torch.einsum("...km,ijkm->...ijk", c, self.z)  # (..., n, 3, K)
            return torch.einsum("...k,...ijk->...ij", phi, local)
        local = self.w + (c * self.z).sum(-1)  # (..., n, 3, K)
        return (phi * local).sum(-1)

    def _g_factored(self, q: torch.Tensor) -> torch.Tensor:
        """Equation (3) of a shared context field as (B, K) × (K, ·) products, no (B, n, 3, K) intermediate.

        With s_km = 1/σ_km,

            log A_k = −½ (θ²·s_k² − 2 θ·(μ_k s_k²) + Σ_m μ_km² s_km²)
            g_ij    = Σ_k φ_k (w_ijk − Σ_m μ_km s_km z_ijkm) + Σ_m θ_m Σ_k φ_k s_km z_ijkm,   φ = softmax_k(log A)

        Equal to :meth:`_g_direct` to rounding (the expanded square cancels a little: ~1e-14 relative in
        float64). q: (B, n) → (B, n, 3).
        """
        n, n_space, k = self.n_joints, self.n_space, self.n_basis
        inv2 = self.sigma.reciprocal().square()  # (K, n)
        mu = self.mu  # (K, n)
        log_a = -0.5 * ((q * q) @ inv2.T - 2.0 * (q @ (mu * inv2).T) + (mu * mu * inv2).sum(-1))  # (B, K)
        phi = torch.softmax(log_a, dim=-1)  # (B, K)
        zs = self.z / self.sigma  # (n, 3, K, n): z_ijkm s_km
        a = self.w - (zs * mu).sum(-1)  # (n, 3, K)
        g = phi @ a.reshape(n * n_space, k).T  # (B, n·3)
        h = phi @ zs.permute(2, 3, 0, 1).reshape(k, n * n * n_space)  # (B, n_m · n·3)
        g = g + (q[:, None, :] @ h.reshape(-1, n, n * n_space))[:, 0]  # Σ_m θ_m h_m
        return g.reshape(-1, n, n_space)

    def features(self, q, dx) -> torch.Tensor:
        """Regressors of the linear-in-(w, z) model: Δθ_i = ⟨features_i, (w_i, z_i)⟩.

        Args:
            q: (B, n) joint angles, rad. dx: (B, 3) fingertip displacements, metres.

        Returns:
            (B, n, 3·K·(1+n)) if per-(i, j), or (B, 1, 3·K·(1+n)) if shared (the same for every i).
            The parameter vector of output i is ``torch.cat([w[i, :, :, None], z[i]], -1).reshape(-1)``.
        """
        dx = as_float_tensor("dx", dx)
        check_last_dim("dx", dx, self.n_space, "fingertip displacements, metres")
        q = self._check(q)
        if q.ndim != 2 or dx.shape != (q.shape[0], self.n_space):
            raise ValueError(f"q, dx: expected shapes (B, {self.n_joints}) and (B, {self.n_space}), got "
                             f"{tuple(q.shape)} and {tuple(dx.shape)}")
        dx = dx.to(self.w)
        phi, c = self.context(q)
        ones = torch.ones_like(c[..., :1])
        basis = torch.cat([ones, c], dim=-1)  # (B, [n, 3,] K, 1+n)
        if self.shared_context:
            f = dx[:, :, None, None] * (phi[..., None] * basis)[:, None]  # (B, 3, K, 1+n)
            return f.reshape(f.shape[0], 1, -1)
        f = dx[:, None, :, None, None] * phi[..., None] * basis  # (B, n, 3, K, 1+n)
        return f.reshape(f.shape[0], self.n_joints, -1)

    @torch.no_grad()
    def set_linear_parameters(self, theta: torch.Tensor) -> None:
        """Write (n, 3·K·(1+n)) solved coefficients back into w and z (see :meth:`features`)."""
        theta = as_float_tensor("theta", theta)
        n_feat = self.n_space * self.n_basis * (1 + self.n_joints)
        if tuple(theta.shape) != (self.n_joints, n_feat):
            raise ValueError(f"theta: expected shape ({self.n_joints}, {n_feat}), got {tuple(theta.shape)}")
        theta = theta.reshape(self.n_joints, self.n_space, self.n_basis, 1 + self.n_joints)
        self.w.copy_(theta[..., 0])
        self.z.copy_(theta[..., 1:])

    def linear_parameters(self) -> torch.Tensor:
        """(n, 3·K·(1+n)) the current (w, z), laid out as :meth:`features` expects."""
        return torch.cat([self.w[..., None], self.z], dim=-1).reshape(self.n_joints, -1)

    def extra_repr(self) -> str:
        kind = "shared" if self.shared_context else "per-(i,j)"
        return f"n_joints={self.n_joints}, n_space={self.n_space}, n_basis={self.n_basis}, context={kind}"
