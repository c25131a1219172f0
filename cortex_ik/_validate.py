"""Input checks shared by the public functions: one place, one message style.

Every check raises ``ValueError`` naming the argument, what was expected and what was received.
Shape and dtype checks read only tensor metadata; :func:`check_finite` reads values (a host sync on
CUDA), so hot loops call it once at their entry, never per step.
"""

from __future__ import annotations

import torch


def as_float_tensor(name: str, value, *, dtype=None, device=None) -> torch.Tensor:
    """Return ``value`` as a floating-point tensor, refusing integer, boolean and complex data."""
    if isinstance(value, torch.Tensor):
        t = value
    else:
        try:
            t = torch.as_tensor(value)
        except (TypeError, ValueError, RuntimeError) as exc:
            raise ValueError(f"{name}: expected a real-valued tensor, got {type(value).__name__}") from exc
        if not t.is_floating_point() and not t.is_complex() and t.dtype != torch.bool:
            t = t.to(dtype or torch.get_default_dtype())
    if not t.is_floating_point():
        raise ValueError(f"{name}: expected a floating-point tensor, got dtype {t.dtype}")
    if dtype is not None or device is not None:
        t = t.to(dtype=dtype or t.dtype, device=device or t.device)
    return t


def check_last_dim(name: str, t: torch.Tensor, size: int, what: str = "") -> None:
    """Require ``t`` of shape (..., size)."""
    if t.ndim < 1 or t.shape[-1] != size:
        hint = f" ({what})" if what else ""
        raise ValueError(f"{name}: expected shape (..., {size}){hint}, got {tuple(t.shape)}")


def check_finite(name: str, t: torch.Tensor) -> None:
    """Require every entry of ``t`` to be finite (no NaN, no inf)."""
    if not bool(torch.isfinite(t).all()):
        bad = int((~torch.isfinite(t)).sum())
        raise ValueError(f"{name}: expected finite values, got {bad} NaN/inf entr{'y' if bad == 1 else 'ies'}")


def check_positive(name: str, value: float, *, allow_zero: bool = False) -> None:
    """Require a finite positive (or non-negative) scalar option."""
    ok = value >= 0 if allow_zero else value > 0
    if not (isinstance(value, (int, float)) and value == value and abs(value) != float("inf") and ok):
        need = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{name}: expected a finite {need} number, got {value!r}")
