"""Figures shared by the training script and the evaluation scripts (matplotlib, headless)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

__all__ = ["PLANE_COLOURS", "FINGER_COLOURS", "center_out_figure", "hand_figure", "equal_aspect", "save_figure",
           "stick_points"]

#: Colour per protocol plane.
PLANE_COLOURS = {"back": "tab:blue", "middle": "tab:green", "front": "tab:red", "all": "tab:purple",
                 "posture": "tab:purple"}
#: Colours of a hand's fingers, in tip order.
FINGER_COLOURS = ("tab:red", "tab:orange", "tab:green", "tab:blue", "tab:purple", "tab:brown", "tab:pink",
                  "tab:olive", "tab:cyan", "tab:gray")


def stick_points(finger, q):
    """(L, 3) numpy positions of every frame origin from the root to the tip at posture ``q`` (n,)."""
    return finger.frame_points(q).detach().cpu().numpy()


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


def center_out_figure(result, planes, *, finger=None, title="Centre-out reaching", finger_index=None):
    """3-D fingertip paths of a batch of reaches, coloured by plane, with targets and the start stick figure.

    Args:
        result: a :class:`~cortex_ik.reach.ReachResult` for B targets (of a finger, or of a hand with
            ``finger_index`` naming the finger to draw).
        planes: B plane labels ("back", "middle", "front").
        finger: if given, the start posture is drawn as a stick diagram.
        finger_index: the finger of a hand's result.

    Returns:
        The matplotlib Figure (mm axes, palm frame).
    """
    xs, target, qs = result.x, result.target, result.q
    if finger_index is not None:
        xs, target, qs = xs[..., finger_index, :], target[..., finger_index, :], qs[..., finger_index, :]
        if finger is not None:
            qs = qs[..., : finger.n_joints]
    x = xs.detach().cpu().numpy() * 1000.0  # (T, B, 3) mm
    tgt = target.detach().cpu().numpy() * 1000.0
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
        pts = stick_points(finger, qs[0, 0])[1:] * 1000.0  # from the first joint (the palm is off-scale)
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


def hand_figure(hand, result, *, title: str = "Every finger's centre-out reaches"):
    """The hand at its start posture with every finger's fingertip paths and targets, in 3-D.

    Args:
        hand: the :class:`~cortex_ik.hand.Hand`.
        result: a :class:`~cortex_ik.reach.ReachResult` of the hand (every finger reaching its own targets).
        title: figure title.

    Returns:
        The matplotlib Figure: a whole-hand view and a view along the palm normal, mm, base frame.
    """
    import numpy as np

    x = result.x.detach().cpu().numpy() * 1000.0  # (T, B, F, 3)
    tgt = result.target.detach().cpu().numpy() * 1000.0  # (B, F, 3)
    fingers = getattr(hand, "fingers", None)  # None: a command plant, known only by its sensed fingertips
    q0 = result.q[0, 0] if fingers is not None else None  # (F, W)
    fig = plt.figure(figsize=(12.5, 6.0))
    views = ((18, -60, "whole hand"), (0, -90, "along the base frame's y axis (the Shadow palm side)"))
    for k, (elev, azim, name) in enumerate(views):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        pts = []
        for f, tip in enumerate(hand.tips):
            colour = FINGER_COLOURS[f % len(FINGER_COLOURS)]
            if fingers is not None:
                finger = fingers[f]
                stick = stick_points(finger, q0[f, : finger.n_joints]) * 1000.0
                ax.plot(stick[:, 0], stick[:, 1], stick[:, 2], "-o", color="0.35", ms=2.5, lw=2.0)
                pts.append(stick)
            for b in range(x.shape[1]):
                ax.plot(x[:, b, f, 0], x[:, b, f, 1], x[:, b, f, 2], color=colour, lw=1.0,
                        label=tip if b == 0 else None)
            ax.scatter(tgt[:, f, 0], tgt[:, f, 1], tgt[:, f, 2], color=colour, s=10, edgecolors="k", linewidths=0.3)
            pts += [x[:, :, f].reshape(-1, 3), tgt[:, f]]
        pts = np.concatenate(pts)
        lo, hi = pts.min(0), pts.max(0)
        centre, half = (lo + hi) / 2, (hi - lo).max() / 2 * 1.05
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=elev, azim=azim)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_zlabel("z (mm)")
        ax.set_title(name, fontsize=10)
        if k == 0:
            ax.legend(loc="upper left", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return fig
