"""Reach a list of fingertip targets from the command line: ``python eval/reach.py``.

``python eval/reach.py --checkpoint C --targets T.csv --out O.csv [--controller direct|pinv|dls]
[--start q4,q3,q2,q1]`` reads ``T.csv`` (a header with ``x,y,z`` in metres, the URDF root frame; other columns
are ignored), reaches every target from the start posture with the GO-gated controller (the trained network,
the Moore–Penrose pseudoinverse or damped least squares; :func:`cortex_ik.reach.reach`), and writes ``O.csv``,
one row per target in the input order, with the columns::

    x,y,z,<joint names>,tip_x,tip_y,tip_z,error_mm,reached,steps,peak_joint_speed

(final joint angles in rad, fingertip in metres, ``error_mm`` the final fingertip–target distance,
``reached`` true/false, ``steps`` the integration steps until the finger settled, ``peak_joint_speed`` in
rad/s). An unreachable target is not an error: it comes back ``reached=false`` with finite numbers.

``--start`` is in degrees, one per joint in chain order (default: the protocol's q0 for the 4-joint
finger; write ``--start=-5,10,60,30`` when the first value is negative). ``--urdf`` replaces the robot file
recorded in the checkpoint; it must be the same file (its SHA-256 is checked). The pinv and dls baselines
need no trained network: without ``--checkpoint`` they use ``--urdf`` (default the shipped finger) and ``--tip``.

Bad input (a missing or corrupt checkpoint or CSV, a non-numeric or non-finite cell, a wrong ``--start``) gives
a one-line error and exit status 2; ``O.csv`` is written to a temporary name and renamed, so it is either
complete or absent (or the previous version).
"""

from __future__ import annotations

import io
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout without installing

import torch  # noqa: E402

from cortex_ik._validate import ArgumentParser, parse_floats, read_csv_columns, run_cli  # noqa: E402
from cortex_ik.checkpoint import atomic_write_bytes, finger_and_net, load_checkpoint  # noqa: E402
from cortex_ik.kinematics import DEFAULT_TIP, DEFAULT_URDF, Finger  # noqa: E402
from cortex_ik.reach import DirectController, DLSController, PinvController, reach  # noqa: E402

PROG = "reach.py"
CONTROLLERS = ("direct", "pinv", "dls")
TARGET_COLUMNS = ("x", "y", "z")


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description=__doc__.splitlines()[0], allow_abbrev=False)
    p.add_argument("--checkpoint", type=Path, default=None,
                   help="checkpoint.pt from train/babble.py (required for --controller direct)")
    p.add_argument("--targets", type=Path, required=True, help="CSV with a header x,y,z (metres)")
    p.add_argument("--out", type=Path, required=True, help="output CSV, one row per target")
    p.add_argument("--controller", choices=CONTROLLERS, default="direct",
                   help="the learned map G (default), the pseudoinverse J+ or damped least squares")
    p.add_argument("--start", default=None, metavar="Q_DEG",
                   help="start posture, comma-separated degrees in joint order (default: the protocol's q0)")
    p.add_argument("--urdf", type=Path, default=None,
                   help="robot file (default: the checkpoint's, hash-checked; without a checkpoint the shipped finger)")
    p.add_argument("--tip", default=None, help=f"tip link without a checkpoint (default {DEFAULT_TIP})")
    return p


def load_finger_and_controller(args) -> tuple[Finger, object]:
    """The finger and controller the options ask for (float64 on the CPU for the baselines' own finger)."""
    if args.checkpoint is None:
        if args.controller == "direct":
            raise ValueError("--checkpoint: required for --controller direct (pinv and dls can do without)")
        finger = Finger(args.urdf or DEFAULT_URDF, args.tip or DEFAULT_TIP, dtype=torch.float64)
        net = None
    else:
        if args.tip is not None:
            raise ValueError("--tip: the tip comes from the checkpoint; drop --tip or --checkpoint")
        ckpt = load_checkpoint(args.checkpoint)
        finger, net = finger_and_net(ckpt, urdf=args.urdf)
        net.eval().requires_grad_(False)
    if args.controller == "direct":
        return finger, DirectController(net)
    if args.controller == "pinv":
        return finger, PinvController(finger)
    return finger, DLSController(finger)


def start_posture(args, finger: Finger) -> torch.Tensor | None:
    """``--start`` in rad (None: reach's default); each angle must lie within its joint's limits."""
    if args.start is None:
        return None
    deg = parse_floats("--start", args.start, finger.n_joints)
    q = torch.tensor(deg, dtype=torch.float64).deg2rad().to(finger.lower)
    tol = 1e-9
    rows = zip(finger.joint_names, q.tolist(), deg, finger.lower.tolist(), finger.upper.tolist(), strict=True)
    for name, v, d, lo, hi in rows:
        if not lo - tol <= v <= hi + tol:
            raise ValueError(
                f"--start: {name} = {d:g}° is outside its limits [{math.degrees(lo):g}°, {math.degrees(hi):g}°]"
            )
    return q


def result_csv(targets: torch.Tensor, joint_names: list[str], result) -> str:
    """The output table as CSV text (floats written exactly, ``repr``-style)."""
    header = ["x", "y", "z", *joint_names, "tip_x", "tip_y", "tip_z", "error_mm", "reached", "steps",
              "peak_joint_speed"]
    buf = io.StringIO()
    buf.write(",".join(header) + "\n")
    q, tip = result.final_q.double().cpu(), result.final_x.double().cpu()
    err, reached = result.error_mm.double().cpu(), result.reached.cpu()
    steps, peak = result.steps.cpu(), result.peak_joint_speed.double().cpu()
    for b in range(targets.shape[0]):
        cells = [*targets[b].tolist(), *q[b].tolist(), *tip[b].tolist(), float(err[b])]
        row = [repr(float(v)) for v in cells]
        row += ["true" if bool(reached[b]) else "false", str(int(steps[b])), repr(float(peak[b]))]
        buf.write(",".join(row) + "\n")
    return buf.getvalue()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.out.is_dir():
        raise ValueError(f"--out: {str(args.out)!r} is a folder; expected a CSV file name")
    targets = read_csv_columns(args.targets, TARGET_COLUMNS, name="--targets")  # (B, 3) float64, finite
    finger, controller = load_finger_and_controller(args)
    q0 = start_posture(args, finger)
    with torch.no_grad():
        result = reach(finger, controller, targets.to(finger.lower), q0)
    atomic_write_bytes(args.out, result_csv(targets, finger.joint_names, result).encode())
    n_reached = int(result.reached.sum())
    print(f"{PROG}: {n_reached}/{targets.shape[0]} targets reached ({controller.name}); "
          f"max error {float(result.error_mm.max()):.4f} mm -> {args.out}")
    return 0


def cli(argv: list[str] | None = None) -> int:
    """``main`` with bad input turned into a one-line error and exit status 2."""
    return run_cli(main, PROG, argv)


if __name__ == "__main__":
    sys.exit(cli())
