"""Figures shared by the training script and the evaluation scripts (matplotlib, headless)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

__all__ = ["PLANE_COLOURS", "center_out_figure", "equal_aspect", "save_figure", "stick_points"]

#: Colour per protocol plane.
PLANE_COLOURS = {"back": "tab:blue", "middle": "tab:green", "front": "tab:red", "all": "tab:purple"}


def stick_points(finger, q):
    """(L, 3) numpy positions of every frame origin from the root to the tip at posture ``q`` (n,)."""
    import torch

    q = torch.as_tensor(q, dtype=finger.lower.dtype, device=finger.lower.device).reshape(1, -1)
    frames = finger._chain.forward_kinematics(q, end_only=False)
    pts = [frames[name].get_matrix()[0, :3, 3] for name in finger._chain.get_frame_names(exclude_fixed=False)]
    return torch.stack(pts).detach().cpu().numpy()


def save_figure(fig, path, *, dpi: int = 120, close: bool = True):
    """Write ``fig`` as a PNG atomically (rendered in memory, then :func:`~cortex_ik.checkpoint.atomic_write_bytes`).

    Returns:
        The path written.
    """
    import io
    from pathlib import Path

    from cortex_ik.checkpoint import atomic_write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format="png")
    atomic_write_bytes(path, buf.getvalue())
    if close:
        plt.close(fig)
    return Path(path)


def equal_aspect(ax) -> None:
    """Give a 3-D axes the same scale on x, y and z (millimetres look like millimetres)."""
    limits = [ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()]
    ax.set_box_aspect([hi - lo for lo, hi in limits])


def center_out_figure(result, planes, *, finger=None, title="Centre-out reaching"):
    """3-D fingertip paths of a batch of reaches, coloured by plane, with targets and the start stick figure.

    Args:
        result: a :class:`~cortex_ik.reach.ReachResult` for B targets.
        planes: B plane labels ("back", "middle", "front").
        finger: if given, the start posture is drawn as a stick diagram.

    Returns:
        The matplotlib Figure (mm axes, palm frame).
    """
    x = result.x.detach().cpu().numpy() * 1000.0  # (T, B, 3) mm
    tgt = result.target.detach().cpu().numpy() * 1000.0
    fig = plt.figure(figsize=(6.4, 5.6))
    ax = fig.add_subplot(projection="3d")
    seen = set()
    for b, plane in enumerate(planes):
        colour = PLANE_COLOURS.get(plane, "k")
        label = plane if plane not in seen else None
        seen.add(plane)
        ax.plot(x[:, b, 0], x[:, b, 1], x[:, b, 2], color=colour, lw=1.2, label=label)
        ax.scatter(*tgt[b], color=colour, marker="o", s=18, edgecolors="k", linewidths=0.4)
    if finger is not None:
        pts = stick_points(finger, result.q[0, 0])[1:] * 1000.0  # from the first joint (the palm is off-scale)
        ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "-o", color="0.3", ms=3, lw=2, label="start posture")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    equal_aspect(ax)
    ax.xaxis.set_major_locator(MaxNLocator(3))
    ax.view_init(elev=12, azim=-25)  # look along −x: the flexion (y–z) plane faces the reader
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    return fig
