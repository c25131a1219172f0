"""Helpers shared by the evaluation scripts: arguments, loading a run, atomic outputs, the CLI wrapper.

``run_cli`` and ``ArgumentParser`` are the library's (one-line errors, exit status 2 on bad input)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))  # run from a checkout without installing

from cortex_ik._validate import ArgumentParser, run_cli  # noqa: E402, F401  (re-exported for the scripts)
from cortex_ik.checkpoint import atomic_write_bytes, finger_and_net, load_checkpoint, write_json  # noqa: E402, F401

__all__ = [
    "add_io_arguments",
    "checkpoint_path",
    "load_run",
    "start_of",
    "mcp_column",
    "save_figure",
    "write_text",
    "write_json",
    "run_cli",
    "ArgumentParser",
    "fmt",
]

def add_io_arguments(parser: argparse.ArgumentParser, *, out_default: str) -> None:
    """Add ``--checkpoint PATH`` | ``--run DIR`` (exactly one) and ``--out DIR`` to ``parser``."""
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--checkpoint", type=Path, help="checkpoint.pt written by train/babble.py")
    src.add_argument("--run", type=Path, help="run folder of train/babble.py (uses RUN/checkpoint.pt)")
    parser.add_argument("--out", type=Path, default=Path(out_default), help="output folder")

def checkpoint_path(args: argparse.Namespace) -> Path:
    """The checkpoint file named by ``--checkpoint`` or ``--run``.

    Raises:
        ValueError: ``--run`` is not a folder holding ``checkpoint.pt``.
    """
    if args.checkpoint is not None:
        return Path(args.checkpoint)
    run = Path(args.run)
    if not run.is_dir():
        raise ValueError(f"run: no such folder {str(run)!r}")
    path = run / "checkpoint.pt"
    if not path.is_file():
        raise ValueError(f"run: {str(run)!r} holds no checkpoint.pt")
    return path

def load_run(path: str | Path):
    """Load a checkpoint and rebuild its finger and network (CPU, the trained dtype).

    Returns:
        ``(ckpt, finger, net)`` with the network in eval mode and its parameters frozen.

    Raises:
        ValueError: missing, corrupt or foreign checkpoint, or a URDF mismatch.
    """
    ckpt = load_checkpoint(path)
    finger, net = finger_and_net(ckpt)
    net.eval().requires_grad_(False)
    return ckpt, finger, net

def start_of(ckpt: dict, finger):
    """(n,) the one finger's start posture recorded in the checkpoint (``--start``), rad; the paper's q0 if none."""
    import torch

    from cortex_ik import protocol

    start = ckpt.get("start_rad")
    if isinstance(start, torch.Tensor) and start.shape == (finger.n_joints,):
        return start.to(dtype=finger.lower.dtype)
    return protocol.start_posture(dtype=finger.lower.dtype)


def mcp_column(finger) -> int:
    """The column of the finger's MCP flexion joint, by name (``…J3``, as the Shadow fingers name it); else 1."""
    return next((i for i, name in enumerate(finger.joint_names) if name.upper().endswith("J3")), 1)


def save_figure(fig, path: str | Path, *, dpi: int = 120) -> Path:
    """Save a matplotlib figure as PNG atomically and close it (:func:`cortex_ik.figures.save_figure`)."""
    from cortex_ik.figures import save_figure as _save

    return _save(fig, path, dpi=dpi)

def write_text(path: str | Path, text: str) -> Path:
    """Write UTF-8 text atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))
    return Path(path)


def check_hold_gain(value: float | None) -> None:
    """``--hold-gain`` of eval/reach.py and eval/plant_suite.py: None (the default) or a finite number >= 1."""
    if value is not None and not 1 <= value < math.inf:
        raise ValueError(f"--hold-gain: expected a finite number >= 1, got {value:g}")


def fmt(value: float, digits: int = 3) -> str:
    """A number for a Markdown table: fixed digits, or scientific when tiny; 'n/a' when not finite."""
    value = float(value)
    if not math.isfinite(value):
        return "n/a"
    if value != 0 and abs(value) < 10 ** (-digits):
        return f"{value:.2e}"
    return f"{value:.{digits}f}"
