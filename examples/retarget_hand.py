"""Retarget whole-hand fingertip frames onto the Shadow hand: ``python examples/retarget_hand.py [--checkpoint C]``.

The everyday use of a learned hand IK: a stream of fingertip positions (from a human hand tracker, a grasp
planner, a teleoperation glove) becomes a stream of robot joint angles, frame after frame, each solve
warm-started from the last posture. Two sequences are made in the hand's own workspace:

* **pinch**: the thumb and index fingertips close onto each other, the other fingers still; in the last quarter
  both are sent to one point between them (a human pinch presses the pads together);
* **power grasp**: every fingertip follows its finger's path from open to closed; the last quarter of the frames
  is pushed 15 % further from the palm, as human fingertips often lie outside a robot's workspace.

Each frame goes through :class:`cortex_ik.DirectIK` (hybrid solve: 8 DIRECT steps, then 4 damped least-squares
steps with λ = 5 mm, which keep an unreachable target's posture steady; all five fingers in one call). A frame
the robot cannot reach exactly comes back as the closest posture the loop finds, finite and inside the joint
limits, and each fingertip's residual is reported — never an error, never NaN. Writes ``<out>/retarget.csv``
(frame, sequence, every joint, each fingertip's residual in mm) and ``<out>/retarget.png`` (targets against
reached fingertips, residuals and joint angles over the frames).

Without ``--checkpoint`` a hand model is babbled first (4,000 movements, about 10 s on a CPU).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout without installing

import torch  # noqa: E402

from cortex_ik._validate import run_cli  # noqa: E402
from cortex_ik.checkpoint import atomic_write_bytes  # noqa: E402
from cortex_ik.ik import DirectIK  # noqa: E402

#: Fingertip residual, mm, above which a frame counts as out of reach.
REACHED_MM = 0.1
#: The layer's solve: DIRECT steps, then damped least-squares steps (λ = the DLS baseline's 5 mm).
SOLVER = {"solve_steps": 8, "polish_steps": 4, "damping": 0.005}


def quick_layer(movements: int = 4000) -> DirectIK:
    """A hand layer babbled on the shipped Shadow hand."""
    from cortex_ik.hand import SHADOW_HAND_URDF
    from cortex_ik.training import BabbleConfig, Trainer

    trainer = Trainer(BabbleConfig(urdf=str(SHADOW_HAND_URDF), movements=movements, eval_points=1))
    trainer.run()
    return DirectIK(trainer.hand, trainer.net, q0=trainer.hand.pack(trainer.q0), **SOLVER)


def _contact_posture(hand, q0: torch.Tensor, a: int, b: int, iterations: int = 300) -> torch.Tensor:
    """Fingers a and b of posture q0 (F, W) brought together: damped Gauss–Newton toward their moving midpoint."""
    from cortex_ik.controllers import damped_step

    q = q0.clone()
    for _ in range(iterations):
        x, jac = hand.fk_and_jacobian(q)
        meet = 0.5 * (x[a] + x[b])
        for f in (a, b):
            q[f] = q[f] + 0.2 * damped_step(jac[f], meet - x[f], 0.005)
        q = hand.clamp(q)
    return q


@torch.no_grad()
def sequences(layer: DirectIK, frames: int = 40) -> dict[str, torch.Tensor]:
    """The pinch and the power grasp, (frames, F, 3) fingertip targets each, metres, base frame."""
    hand = layer.hand
    q0 = hand.unpack(layer.q0)  # (F, W)
    s = (0.5 - 0.5 * torch.cos(torch.linspace(0.0, math.pi, frames, dtype=q0.dtype)))[:, None, None]  # 0 → 1
    th, ff = hand.tips.index("rh_thtip"), hand.tips.index("rh_fftip")
    contact = _contact_posture(hand, q0, th, ff)
    pinch = hand.fk(q0 + s * (contact - q0))  # reachable: fingertips of postures on the way
    touch = 0.5 * (pinch[-1, th] + pinch[-1, ff])
    last = frames - frames // 4  # the last quarter presses the two fingertips onto one point, as a human pinch does
    pinch[last:, th] = pinch[last:, ff] = touch
    # power grasp: every finger from slightly flexed (not the straight, singular posture) to 80 % of its flexion
    opened, closed = q0.clone(), q0.clone()
    for i, finger in enumerate(hand.fingers):
        for j, name in enumerate(finger.joint_names):
            if name.endswith(("J3", "J2", "J1")) and not name.startswith("rh_TH"):
                opened[i, j], closed[i, j] = math.radians(10.0), 0.8 * float(finger.upper[j])
    closed[th, :5] = q0[th, :5] + torch.tensor([0.0, 0.35, 0.0, 0.3, 0.4], dtype=q0.dtype)
    grasp = hand.fk(hand.clamp(opened + s * (closed - opened)))
    grasp[last:] = grasp[last:] * 1.15  # human fingertips further out than the robot's reach
    return {"pinch": pinch, "power grasp": grasp}


@torch.no_grad()
def retarget(layer: DirectIK, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, float]:
    """Each frame solved from the previous frame's posture: angles (T, n), residuals (T, F) mm, seconds."""
    hand = layer.hand
    q = layer.q0
    out, residual = [], []
    t0 = time.perf_counter()
    for frame in frames:
        q = layer(frame, q)
        out.append(q)
    seconds = time.perf_counter() - t0
    angles = torch.stack(out)  # (T, n)
    residual = (hand.fk(hand.unpack(angles)) - frames).norm(dim=-1) * 1000.0
    return angles, residual, seconds


def figure(layer: DirectIK, results: dict):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cortex_ik.figures import FINGER_COLOURS

    hand = layer.hand
    fig = plt.figure(figsize=(15, 4.2 * len(results)))
    for row, (name, (frames, angles, residual)) in enumerate(results.items()):
        reached = hand.fk(hand.unpack(angles)).numpy() * 1e3
        tgt = frames.numpy() * 1e3
        ax = fig.add_subplot(len(results), 3, 3 * row + 1, projection="3d")
        for f, tip in enumerate(hand.tips):
            c = FINGER_COLOURS[f % len(FINGER_COLOURS)]
            ax.plot(*tgt[:, f].T, "--", color=c, lw=1.0)
            ax.plot(*reached[:, f].T, "-", color=c, lw=1.8, label=tip)
        ax.set_title(f"{name}: targets (dashed) and reached fingertips", fontsize=10)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_zlabel("z (mm)")
        ax.legend(fontsize=7, loc="upper left")
        ax = fig.add_subplot(len(results), 3, 3 * row + 2)
        for f, tip in enumerate(hand.tips):
            ax.semilogy(residual[:, f].clamp_min(1e-6).numpy(), color=FINGER_COLOURS[f % len(FINGER_COLOURS)],
                        label=tip)
        ax.axhline(REACHED_MM, color="0.5", ls=":", lw=1)
        ax.set_xlabel("frame")
        ax.set_ylabel("fingertip residual (mm)")
        ax.set_title("residual: 0 where reachable, the distance to the workspace where not", fontsize=10)
        ax = fig.add_subplot(len(results), 3, 3 * row + 3)
        ax.plot(torch.rad2deg(angles).numpy(), lw=1.0)
        ax.set_xlabel("frame")
        ax.set_ylabel("joint angle (deg)")
        ax.set_title(f"all {angles.shape[1]} joints, inside their limits", fontsize=10)
    fig.tight_layout()
    return fig


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", type=Path, default=None, help="a hand checkpoint of train/babble.py")
    p.add_argument("--out", type=Path, default=Path("runs/retarget"), help="output folder")
    p.add_argument("--frames", type=int, default=40, help="frames per sequence")
    args = p.parse_args(argv)
    if args.frames < 2:
        raise ValueError(f"--frames: expected at least 2, got {args.frames}")
    torch.set_num_threads(1)
    if args.checkpoint is None:
        layer = quick_layer()
    else:
        layer = DirectIK.from_checkpoint(args.checkpoint, **SOLVER)
        if layer.hand is None or "rh_thtip" not in layer.tips or "rh_fftip" not in layer.tips:
            raise ValueError(f"--checkpoint: expected a Shadow hand checkpoint with rh_thtip and rh_fftip, got "
                             f"tips {layer.tips}")
    results, lines = {}, ["frame,sequence," + ",".join(layer.joint_names) + ","
                          + ",".join(f"residual_mm_{t}" for t in layer.tips)]
    for name, frames in sequences(layer, args.frames).items():
        angles, residual, seconds = retarget(layer, frames)
        inside = bool(((layer.hand.unpack(angles) >= layer.hand.lower - 1e-12)
                       & (layer.hand.unpack(angles) <= layer.hand.upper + 1e-12)).all())
        assert bool(torch.isfinite(angles).all()) and inside
        results[name] = (frames, angles, residual)
        far = (residual > REACHED_MM).any(-1)
        print(f"{name:12s}: {frames.shape[0]} frames in {seconds * 1e3:.0f} ms ({frames.shape[0] / seconds:,.0f} "
              f"frames/s, one at a time, warm-started); reachable frames: max residual "
              f"{float(residual[~far].max()) if (~far).any() else float('nan'):.4f} mm; {int(far.sum())} frames out "
              f"of reach, residual up to {float(residual.max()):.2f} mm")
        for k in range(frames.shape[0]):
            cells = [str(k), name, *map(repr, angles[k].tolist()), *map(repr, residual[k].tolist())]
            lines.append(",".join(cells))
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(args.out / "retarget.csv", ("\n".join(lines) + "\n").encode())
    from cortex_ik.figures import save_figure

    save_figure(figure(layer, results), args.out / "retarget.png")
    print(f"wrote {args.out / 'retarget.csv'} and {args.out / 'retarget.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main, "retarget_hand.py"))
