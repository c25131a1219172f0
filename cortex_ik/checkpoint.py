"""Checkpoints: atomic, self-describing, and safe to load (``torch.load(weights_only=True)``).

A checkpoint is a plain dict of tensors, numbers, strings, lists and dicts, so loading it can never run
code. It records the run's config, the SHA-256 of the URDF it was trained on, the library and torch
versions, the network, and (for resuming) the learner, babbler and RNG states and the history.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import asdict
from pathlib import Path

import torch

from cortex_ik.direct import DirectNet
from cortex_ik.kinematics import DEFAULT_URDF, Finger, urdf_sha256

__all__ = ["FORMAT", "save_checkpoint", "load_checkpoint", "finger_and_net", "atomic_write_bytes"]

#: Identifies the layout; bump it when the layout changes.
FORMAT = "cortex_ik.checkpoint/1"
_REQUIRED = ("format", "config", "net", "net_args", "urdf_hash", "joint_names")


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, then rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _to_cpu(obj):
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu()
    if isinstance(obj, dict):
        return {k: _to_cpu(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_to_cpu(v) for v in obj]
    return obj


def save_checkpoint(path: str | Path, trainer, *, metrics: dict | None = None) -> None:
    """Save a :class:`~cortex_ik.training.Trainer`'s full state to ``path`` atomically."""
    import io

    from cortex_ik import __version__

    net, finger = trainer.net, trainer.finger
    state = {
        "format": FORMAT,
        "config": asdict(trainer.config),
        "net": net.state_dict(),
        "net_args": {"n_basis": net.n_basis, "shared_context": net.shared_context, "width": net.width},
        "urdf_hash": finger.urdf_hash,
        "urdf_name": finger.urdf_path.name,
        "tip": finger.tip,
        "joint_names": list(finger.joint_names),
        "versions": {"cortex_ik": __version__, "torch": torch.__version__},
        "movements": trainer.movements,
        "learner": trainer.learner.state_dict(),
        "babbler": trainer.babbler.state_dict(),
        "generator": trainer.generator.get_state(),
        "history": trainer.history,
        "last_loss": trainer.last_loss,
        "metrics": metrics or {},
    }
    buf = io.BytesIO()
    torch.save(_to_cpu(state), buf)
    atomic_write_bytes(path, buf.getvalue())


def load_checkpoint(path: str | Path) -> dict:
    """Load and check a checkpoint dict (on the CPU) without executing any code from it.

    Raises:
        ValueError: the file is missing, truncated, corrupt, or not a cortex_ik checkpoint.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"checkpoint: no such file {str(path)!r}")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # unpickling errors come in many types; all mean the same here
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
        raise ValueError(f"checkpoint: {str(path)!r} is truncated, corrupt or unsafe to load ({first})") from exc
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise ValueError(f"checkpoint: {str(path)!r} is not a {FORMAT} file")
    missing = [k for k in _REQUIRED if k not in ckpt]
    if missing:
        raise ValueError(f"checkpoint: {str(path)!r} lacks {', '.join(missing)}")
    return ckpt


def finger_and_net(ckpt: dict, *, urdf: str | Path | None = None, device=None, dtype=None):
    """Rebuild the :class:`Finger` and trained :class:`DirectNet` of a loaded checkpoint.

    Args:
        ckpt: from :func:`load_checkpoint`.
        urdf: the robot file; default the one named in the checkpoint's config, else the shipped finger.
            Its SHA-256 must equal the checkpoint's.
        device, dtype: where to build them (default: CPU, the dtype trained in).

    Raises:
        ValueError: the URDF differs from the one the checkpoint was trained on.
    """
    cfg = ckpt["config"]
    if urdf is None:
        urdf = Path(cfg.get("urdf", DEFAULT_URDF))
        if not urdf.is_file():
            urdf = DEFAULT_URDF
    urdf = Path(urdf)
    if not urdf.is_file():
        raise ValueError(f"urdf: no such file {str(urdf)!r}")
    digest = urdf_sha256(urdf)
    if digest != ckpt["urdf_hash"]:
        raise ValueError(
            f"urdf: {str(urdf)!r} (sha256 {digest[:12]}…) is not the URDF this checkpoint was trained on "
            f"(sha256 {ckpt['urdf_hash'][:12]}…)"
        )
    state = ckpt["net"]
    dtype = dtype or state["w"].dtype
    finger = Finger(urdf, ckpt.get("tip", cfg.get("tip")), device=device, dtype=dtype)
    net = DirectNet(finger.lower, finger.upper, device=device, dtype=dtype, **ckpt["net_args"])
    try:
        net.load_state_dict({k: v.to(dtype) if v.is_floating_point() else v for k, v in state.items()})
    except RuntimeError as exc:
        raise ValueError(f"checkpoint: network weights do not fit ({str(exc).splitlines()[0]})") from exc
    return finger, net
