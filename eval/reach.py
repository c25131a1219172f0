"""Reach a list of fingertip targets from the command line: ``python eval/reach.py``.

``python eval/reach.py --checkpoint C --targets T.csv --out O.csv [--controller direct|pinv|dls]
[--start JOINT=DEG,...]`` reads ``T.csv`` (a header with ``x,y,z`` in metres, the base link's frame; other columns
are ignored), reaches every target from the start posture with the GO-gated controller (the trained network,
the Moore–Penrose pseudoinverse or damped least squares; :func:`cortex_ik.reach.reach`), and writes ``O.csv``,
one row per target in the input order. For a one-finger checkpoint the columns are::

    x,y,z,<joint names>,tip_x,tip_y,tip_z,error_mm,reached,steps,peak_joint_speed

(final joint angles in rad, fingertip in metres, ``error_mm`` the final fingertip–target distance,
``reached`` true/false, ``steps`` the integration steps until the finger settled, ``peak_joint_speed`` in
rad/s). An unreachable target is not an error: it comes back ``reached=false`` with finite numbers. A target the
movement ends farther than 0.1 mm from gets up to 4 corrective submovements (the library's default,
:data:`cortex_ik.reach.DEFAULT_SUBMOVEMENTS`; ``--submovements 0`` for one movement, ``--submovements N`` adds a
``submovements`` column); under a perturbation the reach is one movement.

A hand checkpoint (several tips) needs a ``tip`` column in ``T.csv`` naming the fingertip link that reaches
each row; that finger reaches it from the start posture while the others keep their start angles, and ``O.csv``
is ``tip,x,y,z,<every actuated joint, checkpoint order>,tip_x,tip_y,tip_z,error_mm,reached,steps,
peak_joint_speed`` (``steps`` and ``peak_joint_speed`` of the reaching finger).

``--start`` is in degrees, by URDF joint name (``--start rh_FFJ3=20,rh_FFJ2=45``; joints not named keep the
checkpoint's start posture), or one number per joint in order for a single finger (write ``--start=-5,10,60,30``
when the first value is negative). ``--urdf`` replaces the robot file recorded in the checkpoint; it must be
the same file (its SHA-256 is checked). The pinv and dls baselines need no trained network: without
``--checkpoint`` they use ``--urdf`` (default the shipped finger), ``--tip`` (comma-separated for a hand) and
``--base``. ``--controller forward`` reaches with the damped inverse of the forward model the run babbled beside
G (every hand run has one, a one-finger run with ``--forward-model``); ``--controller corrected`` with G corrected by
that forward model, G + A⁺(I − A G) (:class:`cortex_ik.controllers.CorrectedController`; on command plants too).

A checkpoint of a command plant (``train/babble.py --mjcf`` or ``--plant``) re-creates its plant (the model file's
SHA-256 is checked; ``--mjcf``/``--plant`` name a moved one) and reaches every row in it from its start state,
from sensing alone (:func:`cortex_ik.plant_reach.reach_plant`); ``O.csv`` is then ``tip,x,y,z,<command names>,
tip_x,tip_y,tip_z,error_mm,reached,steps,peak_speed`` (the commands as sent last, ``peak_speed`` of the fingertip in
m/s; ``--submovements N`` adds ``submovements``). There too a finger that ends farther than 0.1 mm makes up to 4
corrective submovements by default: it moves its commands to those of the remembered command vector whose fingertip
lay nearest the target and closes the loop again. The memory is the one the run babbled
(:func:`cortex_ik.checkpoint.babbled_posture_memory`, 1,024 of its movements); a run saved before 2026-12-24 has
none, so it reaches in one movement unless ``--submovements N`` asks for a memory sensed once
(:func:`cortex_ik.plant_reach.plant_posture_memory`, 1,024 command vectors held 2 s).
``--controller position`` (the default there when the run babbled a position model of the sensed joints, as it
does by default) carries that model onto the commands through the joints' response to them, which the run fitted
while it babbled and saved in its checkpoint (a run saved before 2026-12-24 has none; it is then learned from a
posture memory sensed once, about 6 s on the Shadow hand), and pseudo-inverts the product
(:func:`cortex_ik.plant_reach.position_controller`); ``forward`` (the default for a run without a position model)
inverts the forward model babbled alongside the network, ``direct`` is the DIRECT network G, ``mujoco`` uses the
simulator's own site Jacobian, ``pinv``/``dls`` the URDF's (``--urdf``, default robots/shadow_hand.urdf), each
mapped onto the actuators. ``--clamp`` locks an actuator (or the joint servo of a named joint); ``--tool`` is not
supported there. Under ``--delay`` or ``--noise`` the efference copy runs the commands through each finger's servo
lag, measured from sensing (a step response, :func:`cortex_ik.plant_reach.measure_lag`); without a position model
the default controller there is ``direct`` (the forward model's larger gains are less stable with delayed vision;
``position``'s are the pseudoinverse's). ``--trace DIR`` (MuJoCo)
writes ``meta.json``, ``initial_state.csv`` and ``commands.csv`` (DESIGN.md): replaying those commands from that
state with MuJoCo alone gives the reported fingertips. Each row's commands end where its reach ended
(``meta.json``'s ``end_steps``): with submovements a row that reached holds on while the others correct.

Perturbations, all on the same checkpoint (no re-learning; :mod:`cortex_ik.perturb`): ``--clamp JOINT[=DEG]``
(repeatable; the joint locked at its start angle or at DEG), ``--tool [TIP:]DX,DY,DZ`` (a rigid tool on the tip
link, offset in metres in that link's frame; ``tip_*`` then report the tool's end), ``--delay MS`` (vision reports
the fingertip as it was MS ago), ``--noise MM`` with ``--seed N`` (Gaussian noise per axis and control step on the
sensed fingertip), ``--rotate DEG`` (the sensed displacement rotated about the base's x axis).

``--no-vision`` reaches without vision: the loop sees each fingertip where the run's learned position model puts
it at the sensed joint angles (:func:`cortex_ik.reach.reach` and :func:`~cortex_ik.plant_reach.reach_plant` with
``internal_model``: a URDF run's forward model, a command plant's position model of the sensed joints), and the
output's ``error_mm`` is still the true fingertip's. It takes no perturbation.

Bad input (a missing or corrupt checkpoint or CSV, a non-numeric or non-finite cell, an unknown tip or joint,
a wrong ``--start``, a clamp outside the joint's limits, a negative or non-finite delay, noise or angle, a
malformed tool offset) gives a one-line error and exit status 2; ``O.csv`` is written to a temporary name and
renamed, so it is either complete or absent (or the previous version).
"""

from __future__ import annotations

import io
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout without installing
sys.path.insert(0, str(Path(__file__).resolve().parent))

import torch  # noqa: E402

from _common import check_hold_gain  # noqa: E402
from cortex_ik import protocol  # noqa: E402
from cortex_ik._validate import ArgumentParser, read_csv_columns, read_csv_text_column, run_cli  # noqa: E402
from cortex_ik.checkpoint import (  # noqa: E402
    atomic_write_bytes,
    hand_and_net,
    hand_forward_net,
    limit_plan,
    load_checkpoint,
    plant_kind,
)
from cortex_ik.controllers import CorrectedController, ForwardModelController  # noqa: E402
from cortex_ik.direct import POSITION_MODELS  # noqa: E402
from cortex_ik.hand import Hand  # noqa: E402
from cortex_ik.kinematics import DEFAULT_URDF, RobotModel  # noqa: E402
from cortex_ik.reach import REACHED_TOL_MM, DirectController, DLSController, PinvController, reach  # noqa: E402

PROG = "reach.py"
CONTROLLERS = ("direct", "pinv", "dls", "mujoco", "forward", "corrected", "position")
TARGET_COLUMNS = ("x", "y", "z")


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description=__doc__.splitlines()[0], allow_abbrev=False)
    p.add_argument("--checkpoint", type=Path, default=None,
                   help="checkpoint.pt from train/babble.py (required for --controller direct)")
    p.add_argument("--targets", type=Path, required=True,
                   help="CSV with a header x,y,z (metres), and a tip column for a hand")
    p.add_argument("--out", type=Path, required=True, help="output CSV, one row per target")
    p.add_argument("--controller", choices=CONTROLLERS, default=None,
                   help="the learned map G (default on a URDF), the pseudoinverse J+, damped least squares, the "
                        "learned forward model inverted (forward: a URDF hand run's, or a --forward-model run's; the "
                        "default on a command plant whose run babbled one but no position model), G corrected by that "
                        "forward model (corrected: G + A+(I - AG)), the run's position model carried onto the "
                        "commands (position, command plants; the default there when the run babbled one) or MuJoCo's "
                        "own Jacobian (mujoco, command plants)")
    p.add_argument("--start", default=None, metavar="JOINT=DEG,...",
                   help="start angles by joint name, degrees (default: the checkpoint's start posture)")
    p.add_argument("--urdf", type=Path, default=None,
                   help="robot file (default: the checkpoint's, hash-checked; without a checkpoint the shipped finger)")
    p.add_argument("--tip", default=None, help="tip link(s) without a checkpoint, comma-separated (default: the "
                                               "Shadow fingertips the URDF has)")
    p.add_argument("--base", default=None, help="base link without a checkpoint (default: as train/babble.py)")
    p.add_argument("--submovements", type=int, default=None, metavar="N",
                   help="corrective submovements after a reach that ends farther than 0.1 mm: to the remembered "
                        "posture (a command plant: command vector) whose fingertip lay nearest the target, then the "
                        "loop again (default: the library's, 4 without a perturbation; on a command plant only with "
                        "the memory its run babbled, 0 for a run saved before 2026-12-24, whose memory would be "
                        "sensed; given, it adds a submovements column)")
    p.add_argument("--no-vision", action="store_true",
                   help="reach without vision: the loop sees each fingertip where the run's learned position model "
                        "puts it at the sensed joint angles (a URDF run's forward model, a command plant's position "
                        "model); the error is still the true fingertip's")
    g = p.add_argument_group("command plants (a checkpoint of train/babble.py --mjcf or --plant)")
    g.add_argument("--mjcf", type=Path, default=None, help="the MJCF (default: the checkpoint's, hash-checked)")
    g.add_argument("--plant", type=Path, default=None, help="the plant file (default: the checkpoint's, hash-checked)")
    g.add_argument("--hold-gain", type=float, default=None, metavar="X",
                   help="the closed loop's gain once the movement is made, in times the GO signal (default "
                        "cortex_ik.plant_reach.HOLD_GAIN; 1: the GO signal alone; pass 1 on a robot whose vision lags)")
    g.add_argument("--trace", type=Path, default=None, metavar="DIR",
                   help="MuJoCo: write every reach's initial state and commands to DIR, replayable with MuJoCo alone")
    add_perturbation_arguments(p)
    return p


def add_perturbation_arguments(p) -> None:
    """The perturbation options shared by eval/reach.py and eval/track.py."""
    g = p.add_argument_group("perturbations (same checkpoint, no re-learning)")
    g.add_argument("--clamp", action="append", default=[], metavar="JOINT[=DEG]",
                   help="lock a joint at its start angle, or at DEG (repeatable)")
    g.add_argument("--tool", default=None, metavar="[TIP:]DX,DY,DZ",
                   help="a rigid tool on the tip link, offset in metres in its frame (a hand: name the tip)")
    g.add_argument("--delay", type=float, default=None, metavar="MS", help="vision delay, milliseconds")
    g.add_argument("--noise", type=float, default=None, metavar="MM", help="vision noise per axis and step, mm")
    g.add_argument("--seed", type=int, default=0, help="seed of --noise")
    g.add_argument("--rotate", type=float, default=None, metavar="DEG",
                   help="rotate the sensed displacement about the base x axis, degrees")


def perturbations_from(args, plant) -> list:
    """The options as :mod:`cortex_ik.perturb` objects, each checked against the plant (one-line errors)."""
    from cortex_ik import perturb as P

    out = []
    for text in args.clamp:
        joint, sep, deg = text.partition("=")
        value = None
        if sep:
            try:
                value = float(deg)
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise ValueError(f"--clamp: expected JOINT or JOINT=DEG (a finite angle), got {text!r}")
        clamp = P.Clamp(joint.strip(), value)
        clamp.check(plant)  # an unknown joint or an angle outside its limits
        out.append(clamp)
    if args.tool is not None:
        tip, sep, offset = args.tool.rpartition(":")
        cells = [c.strip() for c in offset.split(",")]
        try:
            values = [float(c) for c in cells]
        except ValueError:
            values = []
        if len(values) != 3 or not all(math.isfinite(v) for v in values):
            raise ValueError(f"--tool: expected [TIP:]DX,DY,DZ (three finite numbers, metres), got {args.tool!r}")
        tool = P.Tool(values, tip=tip.strip() if sep else None)
        tool.modify_plant(plant)  # checks the tip
        out.append(tool)
    for name, value in (("--delay", args.delay), ("--noise", args.noise), ("--rotate", args.rotate)):
        if value is not None and (not math.isfinite(value) or (value < 0 and name != "--rotate")):
            raise ValueError(f"{name}: expected a finite {'non-negative ' if name != '--rotate' else ''}number, "
                             f"got {value!r}")
    if args.seed < 0:
        raise ValueError(f"--seed: expected an integer >= 0, got {args.seed}")
    if args.delay:
        out.append(P.Delay(args.delay))
    if args.noise:
        out.append(P.Noise(args.noise, seed=args.seed))
    if args.rotate:
        out.append(P.Rotate(args.rotate))
    return out


def _forward_controller(kind: str, net, forward, why: str):
    """``--controller forward`` (A's damped inverse) or ``corrected`` (G + A⁺(I − A G)) on the run's forward model
    ``forward`` (a URDF run's or a command plant's); ``why`` says how to get one where the run has none."""
    if forward is None:
        raise ValueError(f"--controller {kind}: this checkpoint has no forward model ({why})")
    forward.eval().requires_grad_(False)
    return ForwardModelController(forward) if kind == "forward" else CorrectedController(net, forward)


def load_plant_and_controller(args, ckpt: dict | None = None) -> tuple[Hand, object, torch.Tensor]:
    """The hand, controller and start posture (F, W) the options ask for (float64 CPU without a checkpoint;
    ``ckpt``: the checkpoint of ``--checkpoint`` if already loaded)."""
    if args.checkpoint is None:
        if args.controller in ("direct", "forward", "corrected", "position"):
            raise ValueError(f"--checkpoint: required for --controller {args.controller} (pinv and dls can do "
                             "without)")
        urdf = args.urdf or DEFAULT_URDF
        tips = None if args.tip is None else [t.strip() for t in args.tip.split(",") if t.strip()]
        hand = Hand(urdf, tips, base=args.base, model=RobotModel(urdf), dtype=torch.float64)
        net, q0 = None, protocol.default_start(hand)
    else:
        if args.tip is not None or args.base is not None:
            raise ValueError("--tip, --base: the hand comes from the checkpoint; drop them or --checkpoint")
        ckpt = ckpt if ckpt is not None else load_checkpoint(args.checkpoint)
        hand, net, q0 = hand_and_net(ckpt, urdf=args.urdf)
        net.eval().requires_grad_(False)
    if args.controller == "direct":
        forward = hand_forward_net(ckpt, hand) if limit_plan(ckpt)["limit_model"] == "forward" else None
        controller = DirectController(net, forward)  # planning around limits as the run's evaluations did
    elif args.controller in ("forward", "corrected"):
        controller = _forward_controller(args.controller, net, hand_forward_net(ckpt, hand),
                                         "a hand run babbles one; train a finger with --forward-model")
    elif args.controller == "pinv":
        controller = PinvController(hand)
    else:
        controller = DLSController(hand)
    return hand, controller, q0


def start_posture(args, hand: Hand, q0: torch.Tensor) -> torch.Tensor:
    """(F, W) ``--start`` over ``q0`` (rad); each angle must lie within its joint's limits."""
    if args.start is None:
        return q0
    named = protocol.parse_start(args.start, hand.joint_names)
    return protocol.start_from_names(hand, named, base=q0)  # checks names and limits


def row_fingers(args, hand: Hand, n_rows: int) -> list[int]:
    """The finger that reaches each row: the ``tip`` column's (required for a hand), else the only finger."""
    tips = read_csv_text_column(args.targets, "tip", name="--targets")
    if tips is None:
        if hand.n_fingers > 1:
            raise ValueError(f"--targets: {str(args.targets)!r} has no 'tip' column; a hand of "
                             f"{hand.n_fingers} fingers needs one naming the fingertip of each row "
                             f"({', '.join(hand.tips)})")
        return [0] * n_rows
    out = []
    for line, tip in enumerate(tips, start=2):
        if tip not in hand.tips:
            raise ValueError(f"--targets: row {line}, tip {tip!r} is not a fingertip of this "
                             f"{'hand' if hand.n_fingers > 1 else 'finger'} ({', '.join(hand.tips)})")
        out.append(hand.tips.index(tip))
    return out


def result_csv(targets: torch.Tensor, hand: Hand, fingers: list[int], result, submovements: bool = False) -> str:
    """The output table as CSV text (floats written exactly, ``repr``-style); ``submovements``: a last column with
    the corrective submovements each row's finger made."""
    hand_rows = hand.n_fingers > 1
    header = (["tip"] if hand_rows else []) + ["x", "y", "z", *hand.joint_names, "tip_x", "tip_y", "tip_z",
                                                "error_mm", "reached", "steps", "peak_joint_speed"]
    made = result.submovements.cpu() if submovements else None
    header += ["submovements"] if submovements else []
    buf = io.StringIO()
    buf.write(",".join(header) + "\n")
    q = hand.pack(result.final_q).double().cpu()  # (B, n)
    tip, err = result.final_x.double().cpu(), result.error_mm.double().cpu()  # (B, F, 3), (B, F)
    reached, steps, peak = result.reached.cpu(), result.steps.cpu(), result.peak_joint_speed.double().cpu()
    for b, f in enumerate(fingers):
        cells = [*targets[b].tolist(), *q[b].tolist(), *tip[b, f].tolist(), float(err[b, f])]
        row = ([hand.tips[f]] if hand_rows else []) + [repr(float(v)) for v in cells]
        row += ["true" if bool(reached[b, f]) else "false", str(int(steps[b, f])), repr(float(peak[b, f]))]
        row += [str(int(made[b, f]))] if made is not None else []
        buf.write(",".join(row) + "\n")
    return buf.getvalue()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.submovements is not None and args.submovements < 0:
        raise ValueError(f"--submovements: expected an integer >= 0, got {args.submovements}")
    check_hold_gain(args.hold_gain)
    if args.out.is_dir():
        raise ValueError(f"--out: {str(args.out)!r} is a folder; expected a CSV file name")
    targets = read_csv_columns(args.targets, TARGET_COLUMNS, name="--targets")  # (B, 3) float64, finite
    ckpt = load_checkpoint(args.checkpoint) if args.checkpoint is not None else None
    if ckpt is not None and plant_kind(ckpt) != "urdf":
        return plant_main(args, ckpt, targets)
    args.controller = args.controller or "direct"
    for flag in ("mjcf", "plant", "trace", "hold_gain"):
        if getattr(args, flag) is not None:
            raise ValueError(f"--{flag.replace('_', '-')}: only for a checkpoint trained on a command plant "
                             "(train/babble.py --mjcf or --plant)")
    if args.controller in ("mujoco", "position"):
        raise ValueError(f"--controller {args.controller}: needs a checkpoint trained on a command plant")
    hand, controller, q0 = load_plant_and_controller(args, ckpt)
    fingers = row_fingers(args, hand, targets.shape[0])
    q0 = start_posture(args, hand, q0)
    perturbations = perturbations_from(args, hand)
    if args.submovements and perturbations:
        raise ValueError("--submovements: expected 0 with a perturbation (it acts on one movement)")
    model = None
    if args.no_vision:
        model = hand_forward_net(ckpt, hand) if ckpt is not None else None
        if not isinstance(model, POSITION_MODELS):
            raise ValueError("--no-vision: needs a checkpoint whose run babbled a position model (every URDF run's "
                             "forward model since --forward-kind position; a one-finger run with --forward-model)")
        _no_vision_alone(perturbations)
        model.eval().requires_grad_(False)
    # Each row's finger reaches its target; the others are given their own start fingertip and stay put.
    seen = hand
    for p in perturbations:
        seen = p.modify_plant(seen)  # with a tool, the others' "start fingertip" is their tool end
    frames = seen.fk(q0).expand(targets.shape[0], -1, -1).clone()  # (B, F, 3)
    rows = torch.arange(targets.shape[0])
    frames[rows, torch.tensor(fingers)] = targets.to(frames)
    with torch.no_grad():
        result = reach(hand, controller, frames, q0, perturbations=perturbations,
                       limit_method=limit_plan(ckpt)["limit_method"], submovements=args.submovements,
                       internal_model=model)
    column = args.submovements is not None and args.submovements > 0
    atomic_write_bytes(args.out, result_csv(targets, hand, fingers, result, column).encode())
    index = torch.tensor(fingers)
    err, n_reached = result.error_mm[rows, index], int(result.reached[rows, index].sum())
    print(f"{PROG}: {n_reached}/{targets.shape[0]} targets reached ({controller.name}"
          + (", without vision" if model is not None else "") + "); "
          f"max error {float(err.max()):.4f} mm -> {args.out}")
    return 0


def _no_vision_alone(perturbations) -> None:
    """--no-vision with a perturbation: refused (the learned model is of the unperturbed robot)."""
    if perturbations:
        raise ValueError("--no-vision: expected no perturbation with it (the learned model is of the unperturbed "
                         f"robot), got {', '.join(p.describe() for p in perturbations)}")


def plant_main(args, ckpt: dict, targets: torch.Tensor) -> int:
    """eval/reach.py on a command plant: re-create it from the checkpoint and reach every row in it."""
    from cortex_ik.checkpoint import babbled_posture_memory, plant_and_net
    from cortex_ik.plant_reach import reach_plant

    kind = plant_kind(ckpt)
    override = args.mjcf if kind == "mujoco" else args.plant
    wrong = args.plant if kind == "mujoco" else args.mjcf
    if wrong is not None:
        raise ValueError(f"--{'plant' if kind == 'mujoco' else 'mjcf'}: this checkpoint was trained on a {kind} plant")
    if args.tip is not None or args.base is not None:
        raise ValueError("--tip, --base: the plant comes from the checkpoint; drop them")
    if args.tool is not None:
        raise ValueError("--tool: not supported on a physics plant (it would need a site added to the model); "
                         "clamp, delay, noise and rotation are")
    if args.trace is not None and kind != "mujoco":
        raise ValueError("--trace: only for a MuJoCo plant")
    hold = {} if args.hold_gain is None else {"hold_gain": args.hold_gain}
    if args.trace is not None and args.trace.exists() and not args.trace.is_dir():
        raise ValueError(f"--trace: {str(args.trace)!r} is a file; expected a folder")
    n_rows = targets.shape[0]
    start = None
    if args.start is not None:
        if kind != "mujoco":
            raise ValueError("--start: a user plant starts at its own start commands")
        start = protocol.parse_named_start(args.start)
    ckpt = dict(ckpt)
    if start is not None:
        ckpt["config"] = {**ckpt["config"], "start": start}
    plant, net = plant_and_net(ckpt, path=override, batch=n_rows)
    net.eval().requires_grad_(False)
    controller = plant_controller(args, ckpt, plant, net)
    fingers = row_fingers(args, plant, n_rows)
    perturbations = plant_perturbations(args, plant)
    if args.submovements and perturbations:
        raise ValueError("--submovements: expected 0 with a perturbation (it acts on one movement)")
    model = None
    if args.no_vision:
        from cortex_ik.checkpoint import plant_position_net

        model = getattr(controller, "position_net", None)  # the position controller's own, already loaded
        model = plant_position_net(ckpt, plant) if model is None else model
        if model is None:
            raise ValueError("--no-vision: this checkpoint has no position model of the sensed joints (runs babble "
                             "one since --position-model; retrain, or drop --no-vision)")
        _no_vision_alone(perturbations)
        model.eval().requires_grad_(False)
    # the run's babbled posture memory: the library's default submovements start from it (None, a run saved before
    # it: none by default, and --submovements N senses one)
    memory = babbled_posture_memory(ckpt, plant)
    plant.reset()
    state = plant.get_state()
    frames = plant.sense()[1].clone()  # (B, F, 3): every other finger is asked to stay where it starts
    rows = torch.arange(n_rows)
    frames[rows, torch.tensor(fingers)] = targets.to(frames)
    trace = _Trace(plant) if args.trace is not None else None
    with torch.no_grad():
        result = reach_plant(plant, controller, frames, start_state=state, perturbations=perturbations,
                             lag_s=vision_lag(args, plant), on_command=None if trace is None else trace.record,
                             internal_model=model, submovements=args.submovements, memory=memory,
                             tol_mm=REACHED_TOL_MM, **hold)
    if trace is not None:
        trace.write(args.trace, result)
    atomic_write_bytes(args.out, plant_csv(targets, plant, fingers, result, bool(args.submovements)).encode())
    index = torch.tensor(fingers)
    err, n_reached = result.error_mm[rows, index], int(result.reached[rows, index].sum())
    print(f"{PROG}: {n_reached}/{n_rows} targets reached ({controller.name}, {kind} plant"
          + (", without vision" if model is not None else "") + "); max error "
          f"{float(err.max()):.4f} mm -> {args.out}" + (f"; trace in {args.trace}" if trace is not None else ""))
    return 0


def plant_controller(args, ckpt: dict, plant, net, *, prefer_position: bool = True):
    """``--controller`` on a command plant: the DIRECT map, the learned forward model inverted, the position model
    carried onto the commands (``position``), the URDF pinv/DLS, or MuJoCo's own Jacobian (the last three mapped
    onto the actuators). Without ``--controller``: ``position`` where the run babbled a position model (and
    ``prefer_position``), else the forward model, or G under ``--delay`` or ``--noise``."""
    from cortex_ik.checkpoint import plant_forward_net, plant_joint_response, plant_position_net
    from cortex_ik.plant_reach import position_controller, simulator_controller, urdf_controller

    fnet = plant_forward_net(ckpt, plant)
    if fnet is not None:
        fnet.eval().requires_grad_(False)
    pnet = plant_position_net(ckpt, plant) if prefer_position or args.controller == "position" else None
    if args.controller is None:  # the most accurate learned controller for the options given (docs/physics.md)
        if pnet is not None:
            args.controller = "position"
        else:
            args.controller = "forward" if fnet is not None and not (args.delay or args.noise) else "direct"
    if args.controller == "position":
        if pnet is None:
            raise ValueError("--controller position: this checkpoint has no position model of the sensed joints "
                             "(runs babble one since --position-model; retrain, or pick another controller)")
        pnet.eval().requires_grad_(False)
        return position_controller(plant, pnet, plant_joint_response(ckpt, plant))  # None: sensed now
    if args.controller == "direct":
        return DirectController(net, forward_net=fnet)  # its efference copy uses the forward model, if babbled
    if args.controller in ("forward", "corrected"):
        return _forward_controller(args.controller, net, fnet, "trained without one")
    if args.controller == "mujoco":
        return simulator_controller(plant)
    urdf = args.urdf or Path(__file__).resolve().parent.parent / "robots" / "shadow_hand.urdf"
    return urdf_controller(plant, urdf, args.controller)


def vision_lag(args, plant):
    """Under ``--delay`` or ``--noise``, each finger's servo lag measured from sensing (:func:`measure_lag`), so that
    the efference copy predicts the fingertip as the servos deliver the commands; otherwise None."""
    from cortex_ik.plant_reach import measure_lag

    return measure_lag(plant) if (args.delay or args.noise) else None


def plant_perturbations(args, plant) -> list:
    """--clamp (a command locked; a joint moved by one joint actuator names that actuator), --delay, --noise,
    --rotate on a command plant."""
    from cortex_ik import perturb as P
    from cortex_ik._validate import suggest

    clamp_args, args.clamp = args.clamp, []
    out = perturbations_from(args, None)
    args.clamp = clamp_args
    for text in clamp_args:
        name, sep, deg = text.partition("=")
        name = name.strip()
        value = None
        if sep:
            try:
                value = float(deg)
            except ValueError:
                value = float("nan")
            if not torch.isfinite(torch.tensor(value)):
                raise ValueError(f"--clamp: expected NAME or NAME=DEG (a finite angle), got {text!r}")
        if name not in plant.command_names:
            name = _actuator_of_joint(plant, name) or name
        if name not in plant.command_names:
            raise ValueError(f"--clamp: {name!r} is neither a joint nor an actuator of this plant "
                             f"({suggest(name, plant.command_names + plant.proprio_names, what='names')})")
        out.append(P.Clamp(name, value))
    return out


def _actuator_of_joint(plant, joint: str) -> str | None:
    """The actuator that alone moves ``joint`` (a joint servo), or None; a joint of a tendon is refused."""
    if joint not in plant.proprio_names:
        return None
    cmap = getattr(plant.raw, "command_map", None)
    if cmap is None:
        return None
    j = plant.proprio_names.index(joint)
    movers = [i for i in range(len(plant.command_names)) if cmap[i, j] != 0]
    if len(movers) == 1 and (cmap[movers[0]] != 0).sum() == 1:
        return plant.command_names[movers[0]]
    if movers:
        raise ValueError(f"--clamp: joint {joint!r} is moved through {plant.command_names[movers[0]]!r} together "
                         "with other joints; clamp that actuator")
    raise ValueError(f"--clamp: joint {joint!r} is passive (no actuator moves it alone)")


def plant_csv(targets: torch.Tensor, plant, fingers: list[int], result, submovements: bool = False) -> str:
    """O.csv of a command plant: tip,x,y,z,<commands>,tip_x,tip_y,tip_z,error_mm,reached,steps,peak_speed (and with
    ``submovements`` a last column, the corrective submovements each row's finger made)."""
    header = ["tip", "x", "y", "z", *plant.command_names, "tip_x", "tip_y", "tip_z", "error_mm", "reached", "steps",
              "peak_speed", *(["submovements"] if submovements else [])]
    buf = io.StringIO()
    buf.write(",".join(header) + "\n")
    c = plant.unpack_commands(result.final_commands).double().cpu()  # (B, n)
    tip, err = result.final_x.double().cpu(), result.error_mm.double().cpu()
    for b, f in enumerate(fingers):
        cells = [*targets[b].tolist(), *c[b].tolist(), *tip[b, f].tolist(), float(err[b, f])]
        row = [plant.tips[f]] + [repr(float(v)) for v in cells]
        row += ["true" if bool(result.reached[b, f]) else "false", str(int(result.steps[b, f])),
                repr(float(result.peak_speed[b, f]))]
        row += [str(int(result.submovements[b, f]))] if submovements else []
        buf.write(",".join(row) + "\n")
    return buf.getvalue()


class _Trace:
    """The commands of a MuJoCo reach as sent, every actuator of the model, and the state each reach starts from."""

    def __init__(self, plant):
        self.plant = plant
        self.initial = plant.raw.integration_state()  # (B, S_int) before the first command
        self.rows: list[tuple[int, float, object]] = []

    def record(self, step: int, t: float, commands: torch.Tensor) -> None:
        if step == 0:
            self.initial = self.plant.raw.integration_state()
        self.rows.append((step, t, self.plant.raw.controls(commands.double().cpu().numpy())))

    def write(self, folder: Path, result) -> None:
        import json

        import mujoco

        raw = self.plant.raw
        folder.mkdir(parents=True, exist_ok=True)
        meta = {"physics_steps_per_command": int(raw.physics_steps_per_command), "timestep": float(raw.timestep),
                "control_period": float(raw.control_period), "model": str(raw.path), "model_sha256": raw.sha256,
                "mujoco": mujoco.__version__, "tips": list(raw.tips), "base": raw.base,
                "state_spec": "mjSTATE_INTEGRATION", "rows": int(self.initial.shape[0]),
                "end_step": int(result.end_index)}
        # each row's own end: with submovements a row that reached holds on while the others correct, and O.csv
        # reports it at the end of its own reach, so its commands stop there
        rows = int(self.initial.shape[0])
        ends = [int(result.end_index)] * rows if result.end_rows is None else [int(v) for v in result.end_rows]
        meta["end_steps"] = ends
        atomic_write_bytes(folder / "meta.json", (json.dumps(meta, indent=2) + "\n").encode())
        buf = io.StringIO()
        buf.write("row,state\n")
        for b, state in enumerate(self.initial):
            buf.write(f"{b}," + " ".join(repr(float(v)) for v in state) + "\n")
        atomic_write_bytes(folder / "initial_state.csv", buf.getvalue().encode())
        buf = io.StringIO()
        buf.write(",".join(["row", "step", "t", *raw.actuator_names]) + "\n")
        for b in range(rows):
            for step, t, ctrl in self.rows:
                if step < ends[b]:
                    buf.write(f"{b},{step},{t!r}," + ",".join(repr(float(v)) for v in ctrl[b]) + "\n")
        atomic_write_bytes(folder / "commands.csv", buf.getvalue().encode())


def cli(argv: list[str] | None = None) -> int:
    """``main`` with bad input turned into a one-line error and exit status 2."""
    return run_cli(main, PROG, argv)


if __name__ == "__main__":
    sys.exit(cli())
