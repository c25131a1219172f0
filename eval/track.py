"""Follow a fingertip path in time: ``python eval/track.py --checkpoint C (--path P.csv | --shape S) --out O.csv``.

``P.csv`` has a header with ``t,x,y,z`` (seconds, strictly increasing from 0; metres, the base link's frame); or
``--shape circle|eight|triangle`` builds one through the start fingertip in the y–z plane (``--size`` mm: the
circle's diameter, the eight's width, the triangle's side; ``--frequency`` Hz; ``--duration`` s, default two laps).
The finger (``--tip`` of a hand checkpoint) follows it from the start posture with the path fed forward
(:func:`cortex_ik.tracking.track`, the reaching loop with the path as its target schedule: each 5 ms control step
aims at where the path will be at its end). ``O.csv`` has one row per path sample::

    t,x,y,z,<joint names>,tip_x,tip_y,tip_z,error_mm

(the path point, the joint angles in rad, the fingertip in metres, their distance in mm). The RMS error after
the first 0.5 s is printed. ``--controller pinv|dls`` track with the baselines in the same loop. eval/reach.py's
perturbations apply (:mod:`cortex_ik.perturb`, no re-learning): ``--clamp JOINT[=DEG]`` (a joint of the tracking
finger), ``--tool [TIP:]DX,DY,DZ`` (its end follows the path, ``--shape`` builds the path through its start, and
``tip_*`` report it), ``--delay MS``, ``--noise MM --seed N``, ``--rotate DEG``.

A checkpoint of a command plant (``train/babble.py --mjcf`` or ``--plant``) tracks in the plant: the loop of
:func:`cortex_ik.plant_reach.reach_plant` with the path as its target schedule and its velocity fed forward
(:class:`cortex_ik.plant_reach.PathTarget`), from sensing alone; ``O.csv`` then has a column per command (as
sent), and eval/reach.py's ``--clamp``, ``--delay``, ``--noise`` and ``--rotate`` apply (``--controller mujoco``:
the simulator's Jacobian; ``pinv``/``dls``: the URDF's, ``--urdf``).

Bad input (a path without ``t`` or with non-increasing ``t``, a non-finite cell, an unknown tip or shape, a bad
size or frequency) gives a one-line error and exit status 2; nothing is written.
"""

from __future__ import annotations

import io
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout without installing

import torch  # noqa: E402

from cortex_ik._validate import ArgumentParser, read_csv_columns, run_cli  # noqa: E402
from cortex_ik.checkpoint import atomic_write_bytes, hand_and_net, load_checkpoint, plant_kind  # noqa: E402
from cortex_ik.controllers import DirectController, DLSController, PinvController  # noqa: E402
from cortex_ik.perturb import apply_plant_changes  # noqa: E402
from cortex_ik.tracking import SHAPES, check_path, interpolate, shape_path, track  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from reach import (  # noqa: E402
    add_perturbation_arguments,
    perturbations_from,
    plant_controller,
    plant_perturbations,
    vision_lag,
)

PROG = "track.py"


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description=__doc__.splitlines()[0], allow_abbrev=False)
    p.add_argument("--checkpoint", type=Path, required=True, help="checkpoint.pt of train/babble.py")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--path", type=Path, help="CSV with a header t,x,y,z (s, metres)")
    src.add_argument("--shape", choices=SHAPES, help="a built-in path through the start fingertip")
    p.add_argument("--out", type=Path, required=True, help="output CSV, one row per path sample")
    p.add_argument("--size", type=float, default=10.0, help="--shape size, mm")
    p.add_argument("--frequency", type=float, default=0.5, help="--shape laps per second, Hz")
    p.add_argument("--duration", type=float, default=None, help="--shape duration, s (default: two laps)")
    p.add_argument("--tip", default=None, help="the fingertip of a hand checkpoint that follows the path")
    p.add_argument("--controller", choices=("direct", "pinv", "dls", "mujoco", "forward", "corrected", "position"),
                   default=None,
                   help="the learned map (default on a URDF), the URDF pseudoinverse or DLS; on command plants also "
                        "the simulator's Jacobian (mujoco), the learned forward model inverted (forward: the "
                        "default there when the run babbled one), G corrected by it (corrected) or the run's position "
                        "model carried onto the commands (position)")
    p.add_argument("--urdf", type=Path, default=None,
                   help="command plants, --controller pinv|dls: the URDF (default robots/shadow_hand.urdf)")
    add_perturbation_arguments(p)
    p.add_argument("--iterations", type=int, default=1, help="DIRECT corrections per 5 ms control step")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.out.is_dir():
        raise ValueError(f"--out: {str(args.out)!r} is a folder; expected a CSV file name")
    ckpt = load_checkpoint(args.checkpoint)
    if plant_kind(ckpt) != "urdf":
        return plant_track(args, ckpt)
    if args.controller in ("mujoco", "forward", "corrected", "position"):
        raise ValueError(f"--controller {args.controller}: needs a checkpoint trained on a command plant")
    args.controller = args.controller or "direct"
    if args.urdf is not None:
        raise ValueError("--urdf: only for a checkpoint trained on a command plant (its pinv and dls baselines); a "
                         "URDF checkpoint names its own robot")
    hand, net, q0 = hand_and_net(ckpt)
    net.eval().requires_grad_(False)
    f = tip_index(args.tip, hand.tips)
    finger = hand.fingers[f]
    start = q0[f, : finger.n_joints]
    for text in args.clamp:
        joint = text.partition("=")[0].strip()
        if joint in hand.joint_names and joint not in finger.joint_names:
            raise ValueError(f"--clamp: {joint!r} is not a joint of the tracking finger {finger.tip!r} "
                             f"({', '.join(finger.joint_names)})")
    perturbations = perturbations_from(args, finger)  # checked against the tracking finger (one-line errors)
    seen = apply_plant_changes(finger, perturbations)  # with a tool, its end is what follows the path
    if args.path is not None:
        table = read_csv_columns(args.path, ("t", "x", "y", "z"), name="--path")
        times, points = check_path(table[:, 0], table[:, 1:])
    else:
        times, points = shape_path(args.shape, seen.fk(start), size_m=args.size / 1000.0,
                                   frequency_hz=args.frequency, duration_s=args.duration)
    if args.controller == "direct":
        controller = DirectController(net.finger(f))
    else:
        controller = (PinvController if args.controller == "pinv" else DLSController)(finger)
    with torch.no_grad():
        result = track(finger, controller, times, points, start, iterations=args.iterations,
                       perturbations=perturbations)
    q = interpolate(result.t, result.q, times.to(result.t))
    x = interpolate(result.t, result.x, times.to(result.t))
    write_samples(args.out, times, points.to(x), finger.joint_names, q, x, controller.name)
    return 0


def tip_index(tip: str | None, tips: list[str]) -> int:
    """The finger that follows the path: ``--tip`` (needed when the checkpoint drives several), else the only one."""
    if tip is None:
        if len(tips) > 1:
            raise ValueError(f"--tip: this checkpoint drives {len(tips)} fingers; name one of {', '.join(tips)}")
        return 0
    if tip not in tips:
        raise ValueError(f"--tip: {tip!r} is not a fingertip of this checkpoint ({', '.join(tips)})")
    return tips.index(tip)


def write_samples(out: Path, times: torch.Tensor, points: torch.Tensor, names: list[str], values: torch.Tensor,
                  x: torch.Tensor, label: str) -> None:
    """O.csv (``t,x,y,z,<names>,tip_x,tip_y,tip_z,error_mm``, one row per path sample) and the printed summary."""
    err = (x - points).norm(dim=-1) * 1000.0
    buf = io.StringIO()
    buf.write(",".join(["t", "x", "y", "z", *names, "tip_x", "tip_y", "tip_z", "error_mm"]) + "\n")
    for k in range(times.numel()):
        cells = [float(times[k]), *points[k].tolist(), *values[k].tolist(), *x[k].tolist(), float(err[k])]
        buf.write(",".join(repr(float(v)) for v in cells) + "\n")
    atomic_write_bytes(out, buf.getvalue().encode())
    late = times > 0.5
    rms = float(err[late].pow(2).mean().sqrt()) if bool(late.any()) else float("nan")
    print(f"{PROG}: {times.numel()} samples over {float(times[-1]):.2f} s ({label}); RMS error after "
          f"0.5 s {rms:.5f} mm, max {float(err.max()):.4f} mm -> {out}")


def plant_track(args, ckpt: dict) -> int:
    """eval/track.py on a command plant: the loop of :func:`cortex_ik.plant_reach.reach_plant` with the path as its
    target schedule (fed forward), from the plant's start state; clamp, delay, noise and rotation apply."""
    from cortex_ik.checkpoint import plant_and_net
    from cortex_ik.plant_reach import PathTarget, reach_plant
    from cortex_ik.reach import ReachSettings
    from cortex_ik.tracking import interpolate

    plant, net = plant_and_net(ckpt, batch=1)
    net.eval().requires_grad_(False)
    f = tip_index(args.tip, plant.tips)
    if args.tool is not None:
        raise ValueError("--tool: not supported on a physics plant; clamp, delay, noise and rotation are")
    plant.reset()
    state = plant.get_state()
    x0 = plant.sense()[1]  # (1, F, 3)
    if args.path is not None:
        table = read_csv_columns(args.path, ("t", "x", "y", "z"), name="--path")
        times, points = check_path(table[:, 0], table[:, 1:])
    else:
        times, points = shape_path(args.shape, x0[0, f], size_m=args.size / 1000.0, frequency_hz=args.frequency,
                                   duration_s=args.duration)
    times, points = times.to(x0), points.to(x0)
    controller = plant_controller(args, ckpt, plant, net, prefer_position=False)
    path = PathTarget(times, points, f, x0)
    settings = ReachSettings(max_duration=float(times[-1]))
    with torch.no_grad():
        result = reach_plant(plant, controller, path.target(_Start(x0, plant)), settings=settings,
                             start_state=state, perturbations=[path, *plant_perturbations(args, plant)],
                             lag_s=vision_lag(args, plant))
    c = interpolate(result.t, plant.unpack_commands(result.commands[:, 0]), times)
    x = interpolate(result.t, result.x[:, 0, f], times)
    write_samples(args.out, times, points, plant.command_names, c, x, f"{controller.name}, {plant.kind} plant")
    return 0


class _Start:
    """The loop state at t = 0, for the path's first target."""

    def __init__(self, x0, plant):
        self.target, self.t, self.dt = x0, 0.0, float(getattr(plant.raw, "control_period", 0.005))


def cli(argv: list[str] | None = None) -> int:
    return run_cli(main, PROG, argv)


if __name__ == "__main__":
    sys.exit(cli())
