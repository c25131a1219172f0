"""Every figure of the library, matplotlib, headless.

The paper's figures from our own runs (Gentili et al. 2011, Fig. 2–4) take plain arrays (numpy or torch;
positions in metres, times in seconds, angles in rad); the evaluation scripts in ``eval/`` compute the numbers and
save the figures. Fig. 2A (:func:`center_out_3d`) is also the figure of a one-finger run of ``train/babble.py``;
:func:`hand_figure` is that of a hand's run. Plotted units: millimetres, degrees, mm/s, m/s².
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = [
    "PLANE_COLOURS",
    "FINGER_COLOURS",
    "JOINT_LABELS",
    "CONTROLLER_COLOURS",
    "stick_points",
    "save_figure",
    "equal_aspect",
    "center_out_3d",
    "hand_figure",
    "learning_curves",
    "kinematics_figure",
    "singularity_figure",
    "triangle_figure",
    "vision_figure",
]

#: Colour per protocol plane.
PLANE_COLOURS = {"back": "tab:blue", "middle": "tab:green", "front": "tab:red", "all": "tab:purple",
                 "posture": "tab:purple"}
#: Colours of a hand's fingers, in tip order.
FINGER_COLOURS = ("tab:red", "tab:orange", "tab:green", "tab:blue", "tab:purple", "tab:brown", "tab:pink",
                  "tab:olive", "tab:cyan", "tab:gray")
#: Joint order everywhere: FFJ4, FFJ3, FFJ2, FFJ1.
JOINT_LABELS = ("FFJ4 (ab/ad)", "FFJ3 (MCP)", "FFJ2 (PIP)", "FFJ1 (DIP)")
#: Colour per controller in the comparison figures.
CONTROLLER_COLOURS = {"direct": "tab:green", "pinv": "tab:red", "dls": "tab:blue"}
_CONTROLLER_NAMES = {"direct": "learned map (DIRECT)", "pinv": "pseudoinverse J⁺", "dls": "damped least squares"}


def _np(a) -> np.ndarray:
    if hasattr(a, "detach"):
        a = a.detach().cpu().numpy()
    return np.asarray(a, dtype=np.float64)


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


def equal_aspect(ax, pts) -> None:
    """The same scale on x, y and z of a 3-D axes (millimetres look like millimetres), in a cube around ``pts``.

    Args:
        ax: a 3-D matplotlib axes.
        pts: (N, 3) the points the cube must hold (with a 5 % margin), in the axes' units.
    """
    pts = _np(pts)
    lo, hi = pts.min(0), pts.max(0)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2 * 1.05
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, strict=True):
        setter(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))


def _finish_3d(ax, pts: np.ndarray) -> None:
    """Equal mm scale around ``pts`` (N, 3), the common view, and axis labels."""
    equal_aspect(ax, pts)
    ax.view_init(elev=18, azim=-35)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")


def center_out_3d(x, target, planes, *, stick=None, title: str = "Centre-out reaching"):
    """Fig. 2A: the centre-out fingertip paths in 3-D, coloured by plane, with the three planes and the start posture.

    Args:
        x: (T, B, 3) fingertip positions, metres.
        target: (B, 3) targets, metres.
        planes: B plane labels ("back", "middle", "front").
        stick: optional (L, 3) frame origins of the start posture, metres (:func:`stick_points`).
        title: figure title.

    Returns:
        The Figure (palm frame, mm): the finger with every path, and the paths and targets alone (zoom).
    """
    x, tgt = _np(x) * 1e3, _np(target) * 1e3
    fig = plt.figure(figsize=(13, 6.2))
    panels = [(fig.add_subplot(1, 2, 1, projection="3d"), True), (fig.add_subplot(1, 2, 2, projection="3d"), False)]
    for ax, whole in panels:
        _center_out_axes(ax, x, tgt, planes, stick if whole else None)
        ax.set_title(f"finger at q0 and the {len(planes)} paths" if whole else "paths and targets (zoom)",
                     fontsize=10)
    panels[1][0].legend(loc="upper left", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _center_out_axes(ax, x, tgt, planes, stick) -> None:
    # translucent plane patches (planes normal to x) spanning the targets
    pad = 4.0
    y0, y1 = tgt[:, 1].min() - pad, tgt[:, 1].max() + pad
    z0, z1 = tgt[:, 2].min() - pad, tgt[:, 2].max() + pad
    yy, zz = np.meshgrid([y0, y1], [z0, z1])
    for plane in ("back", "middle", "front"):
        idx = [b for b, p in enumerate(planes) if p == plane]
        if not idx:
            continue
        px = float(np.mean(tgt[idx, 0]))
        ax.plot_surface(np.full_like(yy, px), yy, zz, color=PLANE_COLOURS[plane], alpha=0.10, linewidth=0)
    seen = set()
    for b, plane in enumerate(planes):
        colour = PLANE_COLOURS.get(plane, "k")
        label = f"{plane} plane" if plane not in seen else None
        seen.add(plane)
        ax.plot(x[:, b, 0], x[:, b, 1], x[:, b, 2], color=colour, lw=1.4, label=label)
        ax.scatter(*tgt[b], color=colour, marker="o", s=22, edgecolors="k", linewidths=0.5)
    ax.scatter(*x[0, 0], color="k", marker="*", s=60, label="start p0")
    pts = [x.reshape(-1, 3), tgt]
    if stick is not None:
        s = _np(stick) * 1e3
        s = s[np.linalg.norm(s, axis=1) > 0] if len(s) > 2 else s  # from the knuckle: drop the palm origin
        ax.plot(s[:, 0], s[:, 1], s[:, 2], "-o", color="0.35", ms=3, lw=2.5, label="start posture q0")
        pts.append(s)
    _finish_3d(ax, np.concatenate(pts))


def hand_figure(hand, result, *, title: str = "Every finger's centre-out reaches"):
    """The hand at its start posture with every finger's fingertip paths and targets, in 3-D.

    Args:
        hand: the :class:`~cortex_ik.hand.Hand`.
        result: a :class:`~cortex_ik.reach.ReachResult` of the hand (every finger reaching its own targets).
        title: figure title.

    Returns:
        The matplotlib Figure: a whole-hand view and a view along the palm normal, mm, base frame.
    """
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
        equal_aspect(ax, np.concatenate(pts))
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


def _band(ax, m, mean, sd, colour, label, floor):
    ax.plot(m, mean, color=colour, lw=1.6, label=label)
    ax.fill_between(m, np.maximum(mean - sd, floor), mean + sd, color=colour, alpha=0.2, lw=0)


def learning_curves(movements, errors_mm, planes, phases: dict, paper: dict, *, title: str = "Learning"):
    """Fig. 2B–E: mean reach error ± SD against babbling movements (all targets and per plane), and phase bars.

    Args:
        movements: (E,) babbling movements at each evaluation.
        errors_mm: (E, B) closed-loop reach error per evaluation and target, mm.
        planes: B plane labels.
        phases: ``{"early"|"middle"|"late": {"mean_mm", "sd_mm"}}`` over all targets (ours).
        paper: the same layout with the paper's values.
        title: figure title.

    Returns:
        The Figure: four curve panels on a log error axis (SD band clipped at the axis floor) and a bar panel.
    """
    m, err = _np(movements), _np(errors_mm)
    floor = max(float(np.nanmin(err[err > 0])) / 3 if (err > 0).any() else 1e-6, 1e-7)
    fig, axes = plt.subplots(1, 5, figsize=(17, 3.8), gridspec_kw={"width_ratios": [1, 1, 1, 1, 1.15]})
    groups = [("all targets", list(range(err.shape[1])), "k")]
    for plane in ("back", "middle", "front"):
        idx = [b for b, p in enumerate(planes) if p == plane]
        if idx:
            groups.append((f"{plane} plane", idx, PLANE_COLOURS[plane]))
    for ax, (name, idx, colour) in zip(axes[:4], groups, strict=False):
        sub = err[:, idx]
        _band(ax, m, sub.mean(1), sub.std(1), colour, f"{name} (n={len(idx)})", floor)
        ax.set_yscale("log")
        ax.set_ylim(bottom=floor)
        total = float(m.max()) if m.size else 1.0
        for k in (1, 2):
            ax.axvline(total * k / 3, color="0.6", lw=0.8, ls=":")
        ax.set_xlabel("babbling movements")
        ax.set_title(name)
        ax.grid(alpha=0.3, which="both", lw=0.4)
    for ax in axes[len(groups):4]:
        ax.set_visible(False)
    axes[0].set_ylabel("reach error (mm), mean ± SD")
    ax = axes[4]
    names = ["early", "middle", "late"]
    pos = np.arange(3)
    for off, table, colour, label in ((-0.2, paper, "0.6", "paper"), (0.2, phases, "tab:green", "ours")):
        mean = np.array([table[p]["mean_mm"] for p in names], dtype=float)
        sd = np.array([table[p]["sd_mm"] for p in names], dtype=float)
        lower = np.minimum(sd, mean - np.maximum(mean * 0.05, floor))  # keep the bar's error inside the log axis
        ax.bar(pos + off, mean, 0.38, color=colour, label=label, yerr=[np.maximum(lower, 0), sd], capsize=3)
        for xi, v, s in zip(pos + off, mean, sd, strict=True):
            ax.text(xi, v * 1.15 + s, f"{v:.3g}\n±{s:.2g}", ha="center", va="bottom", fontsize=7)
    ax.set_yscale("log")
    ax.set_ylim(bottom=floor, top=max(20.0, float(np.nanmax(err)) * 3))
    ax.set_xticks(pos, names)
    ax.set_ylabel("reach error (mm)")
    ax.set_title("phases: mean ± SD")
    ax.legend(fontsize=8, loc="upper right")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def kinematics_figure(t, q, x, *, fit=None, all_t=None, all_x=None, title: str = "Kinematics"):
    """Fig. 3: joint angles, fingertip position, speed and acceleration against time for one movement.

    Args:
        t: (T,) times, s.
        q: (T, n) joint angles, rad.
        x: (T, 3) fingertip positions, metres.
        fit: optional ``{"t0_s", "tau_s", "r2"}`` sigmoid fit of the normalised displacement (overlaid).
        all_t, all_x: optional (T,) and (T, B, 3) every movement, for the normalised speed-profile panel.
        title: figure title.

    Returns:
        The Figure (2 × 3 panels).
    """
    from cortex_ik import metrics

    t, q, x = _np(t), _np(q), _np(x)
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.2))
    ax = axes[0, 0]
    for j in range(q.shape[1]):
        ax.plot(t, np.degrees(q[:, j]), lw=1.5, label=JOINT_LABELS[j] if j < len(JOINT_LABELS) else f"q{j}")
    ax.set_ylabel("joint angle (deg)")
    ax.set_title("joint angles")
    ax.legend(fontsize=8)
    ax = axes[0, 1]
    for k, name in enumerate("xyz"):
        ax.plot(t, (x[:, k] - x[0, k]) * 1e3, lw=1.5, label=f"{name} − {name}₀")
    ax.set_ylabel("fingertip displacement (mm)")
    ax.set_title("fingertip position")
    ax.legend(fontsize=8)
    ax = axes[0, 2]
    s = metrics.normalised_displacement(x)
    ax.plot(t, s, color="k", lw=1.8, label="normalised displacement")
    if fit is not None:
        sig = 1.0 / (1.0 + np.exp(-(t - fit["t0_s"]) / fit["tau_s"]))
        ax.plot(t, sig, "--", color="tab:orange", lw=1.4, label=f"sigmoid fit, R² = {fit['r2']:.4f}")
    ax.set_ylabel("progress along start→end line")
    ax.set_title("sigmoid displacement")
    ax.legend(fontsize=8, loc="lower right")
    ax = axes[1, 0]
    ax.plot(t, metrics.tip_speed(t, x) * 1e3, color="tab:purple", lw=1.8)
    ax.set_ylabel("fingertip speed (mm/s)")
    ax.set_title("speed")
    ax = axes[1, 1]
    ax.plot(t, metrics.tip_acceleration(t, x, tangential=True), color="tab:brown", lw=1.8)
    ax.axhline(0, color="0.6", lw=0.8)
    ax.set_ylabel("tangential acceleration (m/s²)")
    ax.set_title("acceleration")
    ax = axes[1, 2]
    if all_t is not None and all_x is not None:
        at, ax_all = _np(all_t), _np(all_x)
        for b in range(ax_all.shape[1]):
            v = metrics.tip_speed(at, ax_all[:, b])
            if v.max() > 0:
                ax.plot(at, v / v.max(), lw=0.9, alpha=0.7)
        ax.set_title(f"all {ax_all.shape[1]} movements: speed / peak")
        ax.set_ylabel("normalised speed")
    else:
        ax.set_visible(False)
    for a in axes.ravel():
        a.set_xlabel("time (s)")
        a.grid(alpha=0.3, lw=0.4)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def singularity_figure(results: dict, target_labels, best_x, dt: float, *, title: str = "Singular region"):
    """Fig. 4A: joint speeds against time per controller and target, and the distance to the best reachable point.

    Args:
        results: controller name → :class:`~cortex_ik.reach.ReachResult` over the same B targets.
        target_labels: B strings naming the targets.
        best_x: (B, 3) the best reachable point for each target, metres.
        dt: the integration step, s.
        title: figure title.

    Returns:
        The Figure: one row per target; one column of joint speeds per controller (shared y-axis per row),
        and a last column with each controller's fingertip distance to the best reachable point (mm, log).
    """
    names = list(results)
    best = _np(best_x)
    n_rows = len(target_labels)
    fig, axes = plt.subplots(n_rows, len(names) + 1, figsize=(4.0 * (len(names) + 1), 2.8 * n_rows), squeeze=False)
    for r in range(n_rows):
        top = 0.0
        for c, name in enumerate(names):
            res = results[name]
            q, t = _np(res.q[:, r]), _np(res.t)
            qd = np.diff(q, axis=0) / dt  # (T-1, n)
            ax = axes[r, c]
            for j in range(qd.shape[1]):
                ax.plot(t[1:], qd[:, j], lw=1.3, label=JOINT_LABELS[j] if j < len(JOINT_LABELS) else f"q{j}")
            peak = float(np.abs(qd).max()) if qd.size else 0.0
            top = max(top, peak)
            ax.set_title(f"{_CONTROLLER_NAMES.get(name, name)}\n{target_labels[r]}: peak {peak:.2f} rad/s", fontsize=9)
            ax.set_ylabel("joint speed (rad/s)")
            ax.grid(alpha=0.3, lw=0.4)
        for c in range(len(names)):
            axes[r, c].set_ylim(-1.08 * top, 1.08 * top)
        ax = axes[r, -1]
        for name in names:
            res = results[name]
            d = np.linalg.norm(_np(res.x[:, r]) - best[r], axis=-1) * 1e3
            ax.plot(_np(res.t), np.maximum(d, 1e-4), color=CONTROLLER_COLOURS.get(name), lw=1.5,
                    label=f"{name}: ends {d[-1]:.3f} mm away")
        ax.axhline(0.5, color="0.5", ls="--", lw=0.8)
        ax.set_yscale("log")
        ax.set_ylabel("distance to best reachable (mm)")
        ax.set_title(f"{target_labels[r]}: tip to best reachable point", fontsize=9)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3, lw=0.4, which="both")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def triangle_figure(x, vertices, *, stick=None, front_x=None, title: str = "Triangular loop"):
    """Fig. 4B: the fingertip path around the triangular loop, with the straight sides, in 3-D and two projections.

    Args:
        x: (T, 3) fingertip path, metres.
        vertices: (V, 3) the commanded vertices in order (the loop closes back at the first), metres.
        stick: optional (L, 3) start-posture frame origins, metres.
        front_x: optional x of the front plane, metres (drawn as a translucent plane).
        title: figure title.

    Returns:
        The Figure (mm).
    """
    x, v = _np(x) * 1e3, _np(vertices) * 1e3
    loop = np.concatenate([v, v[:1]])
    fig = plt.figure(figsize=(14, 4.8))
    ax = fig.add_subplot(1, 3, 1, projection="3d")
    pts = [x, v]
    if front_x is not None:
        pad = 4.0
        yy, zz = np.meshgrid([v[:, 1].min() - pad, v[:, 1].max() + pad], [v[:, 2].min() - pad, v[:, 2].max() + pad])
        ax.plot_surface(np.full_like(yy, front_x * 1e3), yy, zz, color=PLANE_COLOURS["front"], alpha=0.12, lw=0)
    ax.plot(loop[:, 0], loop[:, 1], loop[:, 2], "--", color="0.5", lw=1.2, label="straight sides")
    ax.plot(x[:, 0], x[:, 1], x[:, 2], color="tab:green", lw=1.8, label="fingertip path")
    ax.scatter(v[:, 0], v[:, 1], v[:, 2], color="k", s=25)
    for k, p in enumerate(v):
        ax.text(p[0], p[1], p[2], f" V{k}", fontsize=8)
    if stick is not None:
        s = _np(stick) * 1e3
        ax.plot(s[:, 0], s[:, 1], s[:, 2], "-o", color="0.35", ms=3, lw=2.5, label="start posture")
        pts.append(s)
    _finish_3d(ax, np.concatenate(pts))
    ax.legend(fontsize=8, loc="upper left")
    # the triangle's own plane: u along V0→V1, w the part of V0→V2 orthogonal to it
    u = (v[1] - v[0]) / np.linalg.norm(v[1] - v[0])
    w = (v[2] - v[0]) - np.dot(v[2] - v[0], u) * u
    w = w / np.linalg.norm(w)
    views = [
        (lambda p: ((p - v[0]) @ w, (p - v[0]) @ u), "toward V2 (mm)", "along V0→V1 (mm)", "in the triangle's plane"),
        (lambda p: (p[:, 1], p[:, 2]), "y (mm)", "z (mm)", "y–z (side view)"),
    ]
    for k, (proj, xl, yl, name) in enumerate(views):
        a = fig.add_subplot(1, 3, k + 2)
        lx, ly = proj(loop)
        px, py = proj(x)
        vx, vy = proj(v)
        a.plot(lx, ly, "--", color="0.5", lw=1.2, label="straight sides")
        a.plot(px, py, color="tab:green", lw=1.8, label="fingertip path")
        a.scatter(vx, vy, color="k", s=20, zorder=3)
        for n in range(len(v)):
            a.annotate(f"V{n}", (vx[n], vy[n]), textcoords="offset points", xytext=(4, 4), fontsize=8)
        if k == 0:
            a.legend(fontsize=8)
        a.set_xlabel(xl)
        a.set_ylabel(yl)
        a.set_aspect("equal", adjustable="datalim")
        a.set_title(name)
        a.grid(alpha=0.3, lw=0.4)
    fig.suptitle(title)
    fig.tight_layout()
    return fig



def vision_figure(maps: list[dict], tips: list[str], *, goal_mm: float = 0.5,
                  title: str = "The map without vision"):
    """Each finger's error, planned once against closed on a learned model without vision (``eval/starts.py``).

    Args:
        maps: ``eval/starts.py``'s map rows: ``{"controller", "open_loop_mm": {tip: mm}, "blind_mm": {tip: mm} or
            None}``; one bar pair per controller that has a blind number (the open loop alone otherwise).
        tips: the fingers, in order. goal_mm: a dashed line at this error.
    """
    fig, ax = plt.subplots(figsize=(max(6.0, 1.6 * len(tips) + 2.5), 4.2))
    bars = []
    for m in maps:
        bars.append((f"{m['controller']}, planned once", m["open_loop_mm"], "///"))
        if m.get("blind_mm") is not None:
            bars.append((f"{m['controller']}, without vision", m["blind_mm"], ""))
    width = 0.8 / max(1, len(bars))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    x = np.arange(len(tips))
    for k, (label, values, hatch) in enumerate(bars):
        heights = [max(float(values[t]), 1e-4) for t in tips]  # log axis: a zero drawn at its floor
        ax.bar(x - 0.4 + width * (k + 0.5), heights, width, label=label, hatch=hatch, edgecolor="0.2", lw=0.4,
               color=colours[(k // 2) % len(colours)], alpha=0.55 if hatch else 0.95)
    ax.axhline(goal_mm, color="k", ls="--", lw=1.0, label=f"{goal_mm:g} mm")
    ax.set_yscale("log")
    ax.set_xticks(x, tips, fontsize=8)
    ax.set_ylabel("mean error over 18 targets (mm)")
    ax.grid(axis="y", alpha=0.3, lw=0.4)
    ax.legend(fontsize=7, ncol=2)
    ax.set_title(title)
    fig.tight_layout()
    return fig
