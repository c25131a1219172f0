"""Train the DIRECT network by motor babbling: ``python train/babble.py``.

Defaults train the Shadow Hand first finger on a CPU in well under a minute. ``--urdf HAND.urdf --tip T1,T2,…``
trains every finger of a hand in the same run (``--urdf robots/shadow_hand.urdf``: all five Shadow fingers by
default), ``--base LINK`` picks the frame, ``--start JOINT=DEG,…`` the start posture. The run folder (``--out``,
default ``runs/<timestamp>``) gets the TensorBoard events (``tensorboard --logdir runs``),
``checkpoint.pt``, ``metrics.json`` and ``center_out.png`` (``hand.png`` for several fingers).

Crash safety: ``checkpoint.pt`` (the model) and ``checkpoint.resume-<movements>.pt`` (what resuming needs: the
learner's normal equations, the babbling postures, the RNG states) are rewritten atomically at evaluation points
(``--checkpoint-every``), so a killed run loses at most the babbling since the last one; ``--resume DIR``
continues it, bit for bit the run it would have been (``--no-resume-state`` saves the model only). An existing
run folder is never overwritten unless ``--overwrite`` (start afresh) or ``--resume`` (continue) says so. A
non-finite loss or parameter stops the run (exit status 3) and keeps the last good checkpoint. Bad options and
files give a one-line error and exit status 2.
"""

from __future__ import annotations

import contextlib
import sys
import time
from dataclasses import asdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout without installing

import torch  # noqa: E402

from cortex_ik import protocol  # noqa: E402
from cortex_ik._validate import EXIT_DIVERGED, ArgumentParser, run_cli  # noqa: E402
from cortex_ik.babbling import LEARNERS  # noqa: E402
from cortex_ik.checkpoint import CheckpointWriter, load_checkpoint, resume_files, write_json  # noqa: E402
from cortex_ik.direct import POSITION_BASES  # noqa: E402
from cortex_ik.kinematics import DEFAULT_URDF, RobotModel  # noqa: E402
from cortex_ik.limits import METHODS as LIMIT_METHODS  # noqa: E402
from cortex_ik.training import (  # noqa: E402
    FORWARD_KINDS,
    LIMIT_MODELS,
    PAPER_PHASES_MM,
    POSITION_RIDGE,
    BabbleConfig,
    DivergenceError,
    Trainer,
    solver_threads,
)

PROG = "babble.py"
CHECKPOINT = "checkpoint.pt"
#: Files a run writes; ``--overwrite`` removes these (and only these) from the old run folder.
RUN_FILES = (CHECKPOINT, "metrics.json", "center_out.png", "hand.png")
#: Options that define the run; with ``--resume`` they come from the checkpoint and may not be given.
RUN_OPTIONS = ("--seed", "--movements", "--batch", "--learner", "--lr", "--switch-after", "--n-basis", "--per-pair",
               "--eval-points", "--eval-batch", "--device", "--dtype", "--urdf", "--tip", "--base", "--start",
               "--checkpoint-every", "--mjcf", "--plant", "--hold", "--forward-model", "--no-forward-model",
               "--limit-method", "--limit-model", "--forward-basis", "--forward-ridge", "--forward-kind",
               "--position-model", "--no-position-model", "--position-basis", "--fourier-order")


def build_parser() -> ArgumentParser:
    import argparse

    d = BabbleConfig()
    p = ArgumentParser(prog=PROG, description=__doc__.splitlines()[0], allow_abbrev=False,
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--out", type=Path, default=None, help="run folder (default: runs/<timestamp>)")
    p.add_argument("--resume", type=Path, default=None, metavar="DIR",
                   help="continue the run in DIR from its checkpoint (its options come from the checkpoint)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run folder's outputs")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--movements", type=int, default=d.movements, help="babbling movements in total")
    p.add_argument("--batch", type=int, default=d.batch, help="babbling fingers in parallel (1 = the paper's regime)")
    p.add_argument("--learner", choices=LEARNERS, default=d.learner)
    p.add_argument("--lr", type=float, default=d.lr, help="gradient learners' step size")
    p.add_argument("--switch-after", type=int, default=d.switch_after, metavar="M",
                   help="lstsq-adam: movements fitted by least squares before Adam takes over")
    p.add_argument("--n-basis", type=int, default=d.n_basis, help="Gaussian units per context field")
    p.add_argument("--per-pair", action="store_true", help="one context field per (i, j) as in the paper")
    p.add_argument("--eval-points", type=int, default=d.eval_points)
    p.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every, metavar="N",
                   help="save the checkpoint every N evaluations (0: only at the end); with --eval-batch, at the "
                        "end of a block in which one was due")
    p.add_argument("--eval-batch", type=int, default=d.eval_batch, metavar="N",
                   help="URDF runs: evaluate in blocks of N points, in one reaching loop (babbling never reads an "
                        "evaluation, so only the timing changes, and the errors' last bits: ~1e-14 mm in float64, "
                        "up to ~5e-4 mm in float32); 1: each at its point, as before 2026-12-22")
    p.add_argument("--device", default=d.device)
    p.add_argument("--dtype", choices=("float32", "float64"), default=d.dtype)
    p.add_argument("--urdf", default=None, help=f"robot file: a finger or a whole hand (default {DEFAULT_URDF.name})")
    p.add_argument("--mjcf", default=None, metavar="FILE.xml",
                   help="a MuJoCo model to learn from what it senses (position actuators; tips are sites), e.g. "
                        "robots/shadow_hand.xml (needs pip install -e \".[sim]\")")
    p.add_argument("--plant", default=None, metavar="FILE.py",
                   help="a user plant: a Python file with make_plant(batch) (DESIGN.md, 'Plants')")
    p.add_argument("--limit-method", choices=LIMIT_METHODS, default=None,
                   help="how the evaluations' reaches plan around joints blocked at a limit: project the command "
                        "onto what the free joints can do (the paper's report), or re-plan over the free joints "
                        "(default: replan for a hand of several fingers, project for one finger and command plants)")
    p.add_argument("--limit-model", choices=LIMIT_MODELS, default=None,
                   help="the forward model that plan uses: the map's own (G+) or a forward model babbled alongside G "
                        "(solved at every evaluation) (default: forward for a hand of several fingers, whose "
                        "little finger starts on a limit; map for one finger and command plants)")
    p.add_argument("--forward-basis", type=int, default=None, metavar="K",
                   help="Gaussian units of the forward model's context field (default: --n-basis, or 16 for a "
                        "displacement model babbled only to plan with: enough for that, and cheap to babble)")
    p.add_argument("--forward-ridge", type=float, default=None, metavar="R",
                   help=f"the forward model's relative Tikhonov weight (default: {POSITION_RIDGE['float64']:g} for a "
                        f"position model, {POSITION_RIDGE['float32']:g} in float32; G's ridge, {d.ridge:g}, for a "
                        "displacement model, where docs/hands.md measures 1e-4: a better open loop, a worse closed "
                        "loop from random starts)")
    p.add_argument("--position-basis", choices=POSITION_BASES, default=d.position_basis,
                   help="the position model's basis (a URDF run's forward model, a command plant's position model): "
                        "Gaussian units, as G's network, or products of Fourier terms in the joints, exact for "
                        "revolute chains (docs/hands.md, \"The position model's basis\"); default: fourier on a URDF "
                        "hand without mimic joints, gaussian otherwise")
    p.add_argument("--fourier-order", type=int, default=d.fourier_order, metavar="H",
                   help="with --position-basis fourier, the highest harmonic per joint: (2H+1)^n features a finger "
                        "(1 for revolute joints; a mimic joint turning m times its driver needs about m)")
    p.add_argument("--hold", type=float, default=d.hold_s, metavar="S",
                   help="command plants: seconds each babbling command is held")
    p.add_argument("--forward-kind", choices=FORWARD_KINDS, default=None,
                   help="what the forward model learns: each movement's displacement (dx = A dq) or where the "
                        "fingertip is (x = P(q), A = dP/dq; URDF plants) (default: position on a URDF plant, "
                        "displacement on a command plant; docs/hands.md)")
    p.add_argument("--forward-model", action=argparse.BooleanOptionalAction, default=None,
                   help="babble a forward model alongside G (--n-basis units) and measure its damped inverse at the "
                        "end (default: on for command plants, off for a URDF; a URDF hand still babbles one to plan "
                        "with, see --limit-model, and measures it; --no-forward-model turns that off too)")
    p.add_argument("--position-model", action=argparse.BooleanOptionalAction, default=None,
                   help="command plants: babble a model of where the fingertips are over the sensed joints, "
                        "x = P(q), and measure the closed loop without vision on it at the end (default: on for "
                        "command plants; a URDF run's forward model is one already)")
    p.add_argument("--tip", default=None, metavar="T1,T2,...",
                   help="tip links, comma-separated (default: the Shadow fingertips the URDF has)")
    p.add_argument("--base", default=None, metavar="LINK",
                   help="base link of the frame (default: the tips' deepest common ancestor; the root for one tip)")
    p.add_argument("--start", default=None, metavar="JOINT=DEG,...",
                   help="start angles by joint name, degrees (default: the paper's q0 for Shadow joints, "
                        "mid-range otherwise)")
    p.add_argument("--threads", type=int, default=1,
                   help="torch intra-op threads (the model's tensors are tiny: a second thread mostly adds contention)")
    p.add_argument("--solver-threads", type=int, default=None, metavar="N",
                   help="threads for the least-squares learner's normal equations, the run's only large matrices "
                        "(default: every core this process may use)")
    p.add_argument("--resume-state", action=argparse.BooleanOptionalAction, default=True,
                   help="keep what --resume needs (the learner's normal equations, the RNG states) in "
                        "checkpoint.resume-<movements>.pt beside the checkpoint; --no-resume-state saves the model "
                        "only (a run that cannot be resumed)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _given(argv: list[str], options) -> list[str]:
    """The options of ``options`` that appear on the command line (``--opt v`` or ``--opt=v``)."""
    seen = {a.split("=", 1)[0] for a in argv if a.startswith("--")}
    return [o for o in options if o in seen]


def _prepare(args, argv: list[str]) -> tuple[Trainer, Path, dict | None]:
    """Validate everything and build the trainer before a single file is written."""
    if args.resume is not None:
        if args.overwrite:
            raise ValueError("--resume and --overwrite: expected at most one of them, got both")
        out = args.resume
        if out.is_file():  # a checkpoint or resume file named instead of its folder
            raise ValueError(f"--resume: expected a run folder, got the file {str(out)!r} (did you mean --resume "
                             f"{out.parent}?)")
        if args.out is not None and args.out.resolve() != out.resolve():
            raise ValueError(f"--out: with --resume the run folder is {str(out)!r}, got --out {str(args.out)!r}")
        clash = _given(argv, RUN_OPTIONS)
        if clash:
            raise ValueError(f"--resume takes the run's options from its checkpoint; drop {', '.join(clash)}")
        if not out.is_dir():
            raise ValueError(f"--resume: no such run folder {str(out)!r}")
        path = out / CHECKPOINT
        if not path.is_file():
            raise ValueError(f"--resume: {str(out)!r} holds no {CHECKPOINT} to resume from; start afresh with "
                             "--overwrite")
        ckpt = load_checkpoint(path, resume_state=True)
        trainer = Trainer.from_checkpoint(ckpt)
        for name in RUN_FILES:  # temporary files of a write the crash interrupted
            for stale in out.glob(f".{name}.*.tmp"):
                stale.unlink(missing_ok=True)
        for stale in out.glob(f".{Path(CHECKPOINT).stem}.resume-*.tmp"):
            stale.unlink(missing_ok=True)
        return trainer, out, ckpt
    tips = None if args.tip is None else tuple(t.strip() for t in args.tip.split(",") if t.strip())
    if tips is not None and not tips:
        raise ValueError(f"--tip: expected comma-separated link names, got {args.tip!r}")
    given = [flag for flag, v in (("--urdf", args.urdf), ("--mjcf", args.mjcf), ("--plant", args.plant)) if v]
    if len(given) > 1:
        raise ValueError(f"{given[0]} and {given[1]}: expected at most one robot, got both")
    kind, model = "urdf", None
    if args.mjcf is not None:
        kind, model = "mujoco", args.mjcf
    elif args.plant is not None:
        kind, model = "user", args.plant
    if model is not None and not Path(model).is_file():
        raise ValueError(f"{given[0]}: no such file {model!r}")
    args.urdf = args.urdf or str(DEFAULT_URDF)
    start = {}
    if args.start is not None and kind != "urdf":
        start = protocol.parse_named_start(args.start)
    elif args.start is not None:  # by name; the joint names come from the URDF (parsed again by the trainer)
        from cortex_ik.hand import Hand

        hand = Hand(args.urdf, tips, base=args.base, model=RobotModel(args.urdf))
        start = protocol.parse_start(args.start, hand.joint_names)
        protocol.start_from_names(hand, start, name="--start")  # each angle within its joint's limits
    cfg = BabbleConfig(
        movements=args.movements, batch=args.batch, learner=args.learner, lr=args.lr, n_basis=args.n_basis,
        switch_after=args.switch_after,
        shared_context=not args.per_pair, seed=args.seed, eval_points=args.eval_points, dtype=args.dtype,
        device=args.device, urdf=str(Path(args.urdf).resolve()), tips=tips, base=args.base, start=start,
        checkpoint_every=args.checkpoint_every, eval_batch=args.eval_batch, plant=kind,
        model=None if model is None else str(Path(model).resolve()), hold_s=args.hold, forward_model=args.forward_model,
        limit_method=args.limit_method, limit_model=args.limit_model, forward_basis=args.forward_basis,
        forward_ridge=args.forward_ridge, forward_kind=args.forward_kind, position_model=args.position_model,
        position_basis=args.position_basis, fourier_order=args.fourier_order,
    )
    out = args.out or Path("runs") / time.strftime("%Y%m%d-%H%M%S")
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out: {str(out)!r} is a file; expected a run folder")
    trainer = Trainer(cfg)  # validates the config, the URDF and the tip
    if out.is_dir() and any(out.iterdir()):
        if not args.overwrite:
            raise ValueError(f"--out: run folder {str(out)!r} already exists; pass --resume {out} to continue it "
                             "or --overwrite to start afresh")
        for f in [out / name for name in RUN_FILES] + sorted(out.glob("events.out.tfevents.*")) + \
                resume_files(out / CHECKPOINT):
            f.unlink(missing_ok=True)
    return trainer, out, None


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    if args.threads < 1:
        raise ValueError(f"--threads: expected a positive integer, got {args.threads}")
    threads = solver_threads(args.solver_threads)
    torch.set_num_threads(args.threads)
    trainer, out, ckpt = _prepare(args, argv)
    trainer.set_solver_threads(threads)
    cfg = trainer.config
    resumed_from = trainer.movements if ckpt is not None else None
    if ckpt is not None:
        saved = ckpt.get("versions", {}).get("torch")
        if saved is not None and str(saved) != str(torch.__version__):
            print(f"{PROG}: warning: checkpoint written with torch {saved}, resuming with {torch.__version__}; "
                  "the continued run may differ from an uninterrupted one in the last digits", file=sys.stderr)

    from tqdm import tqdm

    from cortex_ik.figures import center_out_3d, hand_figure, save_figure, stick_points
    from cortex_ik.logging import RunLogger
    from cortex_ik.reach import reach

    out.mkdir(parents=True, exist_ok=True)
    ckpt_path = out / CHECKPOINT
    timing = {"checkpoint_s": 0.0, "checkpoints": 0}
    # Checkpoints are written in the background while babbling goes on; checkpoint_s is the time the run waited.
    writer = CheckpointWriter(ckpt_path, resume_state=args.resume_state)

    def checkpoint(tr: Trainer, metrics: dict | None = None) -> None:
        writer.save(tr, metrics=metrics)
        timing["checkpoints"] += 1

    # On resume, drop events logged after the checkpoint's evaluation (they are logged again, identically).
    logger = RunLogger(out, trainer.evaluator.planes, trainer.hand.tips,
                       purge_step=None if resumed_from is None else resumed_from + 1)
    bar = tqdm(total=cfg.movements, initial=trainer.movements, unit="mov", desc="babbling",
               disable=args.no_progress, file=sys.stderr)

    def on_step(movements, _loss):
        bar.update(movements - bar.n)

    def on_eval(rec):
        logger.log_eval(rec)
        bar.set_postfix(reach_mm=f"{float(rec['reach_error_mm'].mean()):.4f}", inv=f"{rec['inverse_error']:.3f}")

    counted = _physics_counters(trainer)  # physics before the run (building the evaluation plant) is not the run's
    t0 = time.perf_counter()
    try:
        summary = trainer.run(on_eval=on_eval, on_step=on_step, on_checkpoint=checkpoint)
    except DivergenceError as exc:
        bar.close()
        logger.close()
        writer.wait()
        last_good = resumed_from if writer.saved_movements is None else writer.saved_movements
        kept = (f"the last good checkpoint {str(ckpt_path)!r} ({last_good} movements) is kept"
                if last_good is not None else "no checkpoint was written")
        print(f"{PROG}: error: {exc}; {kept}", file=sys.stderr)
        return EXIT_DIVERGED
    except BaseException:  # Ctrl-C or an error: the checkpoint being written is finished before the run ends
        with contextlib.suppress(Exception):
            writer.wait()
        raise
    wall = time.perf_counter() - t0
    bar.close()
    # Everything that depends on how the run was executed, not on what it computed, lives under "timing",
    # so two runs with the same config (interrupted and resumed or not) have the same metrics otherwise.
    summary["timing"] = {"wall_time_s": wall, **timing, **trainer.time_spent, "resumed_from_movements": resumed_from}

    hand, ev = trainer.hand, trainer.evaluator
    with torch.no_grad():
        if trainer.plant is None:
            final = reach(hand, trainer.controller(), ev.targets, ev.q0, settings=ev.settings,
                          submovements=0)
        else:
            from cortex_ik.plant_reach import reach_plant

            final = reach_plant(ev.plant, trainer.controller(), ev.targets, settings=ev.settings,
                                start_state=ev.start_state)
            summary["timing"].update(_physics_timing(trainer, counted, time.perf_counter() - t0))
    title = f"Centre-out reaching after {trainer.movements} babbling movements"
    if trainer.plant is not None:
        fig = hand_figure(hand, final, title=f"Every finger's reaches in the {trainer.plant.kind} plant after "
                                             f"{trainer.movements} babbling movements (sensed fingertips)")
        tag, name = "figures/hand", "hand.png"
    elif hand.n_fingers == 1:
        finger = hand.fingers[0]
        stick = stick_points(finger, final.q[0, 0, 0, : finger.n_joints])
        fig = center_out_3d(final.x[..., 0, :], final.target[..., 0, :], ev.planes[0], stick=stick, title=title)
        tag, name = "figures/center_out", "center_out.png"
    else:
        fig = hand_figure(hand, final, title=f"Every finger's reaches after {trainer.movements} babbling movements")
        tag, name = "figures/hand", "hand.png"
    logger.log_figure(tag, fig, trainer.movements)
    save_figure(fig, out / name)
    hparams = {k: v for k, v in asdict(cfg).items() if k not in ("urdf", "start")}
    logger.log_summary(summary, trainer.movements, hparams)
    logger.close()

    checkpoint(trainer, metrics=summary)
    writer.wait()
    timing["checkpoint_s"] = writer.blocked_s
    summary["timing"].update(checkpoint_s=timing["checkpoint_s"], checkpoints=timing["checkpoints"])
    write_json(out / "metrics.json", summary)

    how = f"resumed at {resumed_from}, " if resumed_from is not None else ""
    spent = trainer.time_spent
    print(f"\n{cfg.movements} babbling movements ({cfg.learner}, batch {cfg.batch}; {how}{wall:.1f} s: babbling "
          f"{spent['babbling_s']:.1f}, learning {spent['learning_s']:.1f}, evaluations {spent['evaluation_s']:.1f} s; "
          f"{timing['checkpoints']} checkpoints in {timing['checkpoint_s']:.2f} s) -> {out}")
    print(f"{'phase':<8} {'ours (mm)':>20} {'paper (mm)':>16}")
    for phase, row in summary["phases"].items():
        pm, ps = PAPER_PHASES_MM[phase]
        print(f"{phase:<8} {row['mean_mm']:>9.4f} ± {row['sd_mm']:<8.4f} {pm:>7.2f} ± {ps:<6.2f}")
    f = summary["final"]
    print(f"final: reach {f['reach_error_mm_mean']:.4f} mm (max {f['reach_error_mm_max']:.4f}), open loop "
          f"{f['open_loop_error_mm_mean']:.3f} mm, inverse error ||JG-I|| {f['inverse_error']:.3f}")
    for key, title in (("forward", "forward model (babbled alongside, its damped inverse as the controller)"),
                       ("corrected", "G corrected by the forward model, G + A+(I - AG)"),
                       ("position", "the position model carried onto the commands (eval/reach.py's default)")):
        measured = {tip: row["final"][key] for tip, row in summary["fingers"].items() if key in row["final"]}
        if measured:  # a displacement model babbled only to plan with is not measured: no table
            blind = all("blind_error_mm_mean" in fw for fw in measured.values())
            print(f"{title}: closed loop / open loop" + (" / without vision" if blind else "") + " (mm), ||JG-I||")
            for tip, fw in measured.items():
                print(f"  {tip:<10} {fw['reach_error_mm_mean']:.4f}  {fw['open_loop_error_mm_mean']:.3f}  "
                      + (f"{fw['blind_error_mm_mean']:.3f}  " if blind else "") + f"{fw['inverse_error']:.3f}")
    if trainer.plant is not None:
        t = summary["timing"]
        blind = all("blind_error_mm_mean" in row["final"] for row in summary["fingers"].values())
        print(f"{trainer.plant.kind} plant: per finger, final closed loop mean / max, 1 s later, open loop"
              + (", without vision (1 s later)" if blind else "") + " (mm)")
        for tip, row in summary["fingers"].items():
            fin = row["final"]
            print(f"  {tip:<10} {fin['reach_error_mm_mean']:.4f} / {fin['reach_error_mm_max']:.4f}  "
                  f"{fin['reach_error_after_mm_mean']:.4f}  {fin['open_loop_error_mm_mean']:.3f}  "
                  + (f"{fin['blind_error_mm_mean']:.4f}  " if blind else "")
                  + f"{fin['within_0_1_mm']}/{fin['targets']} within 0.1 mm")
        if "physics_steps" in t:
            print(f"physics: {t['physics_steps']:,} instance-steps, {t['physics_steps_per_s']:,.0f}/s inside MuJoCo, "
                  f"{100 * t['physics_share']:.0f} % of the wall time")
    elif hand.n_fingers > 1:
        print(f"{'finger':<10} {'DOF':>3} {'late (mm)':>20} {'open loop (mm)':>15} {'||JG-I||':>9} {'reached':>8}")
        for tip, row in summary["fingers"].items():
            late, fin = row["phases"]["late"], row["final"]
            print(f"{tip:<10} {len(row['joints']):>3} {late['mean_mm']:>9.4f} ± {late['sd_mm']:<8.4f} "
                  f"{fin['open_loop_error_mm_mean']:>15.3f} {fin['inverse_error']:>9.3f} "
                  f"{fin['reached']:>4}/{fin['targets']}")
    return 0


def _physics_counters(trainer: Trainer) -> tuple[int, float] | None:
    """(instance-steps, seconds inside the simulator) so far, over the training and evaluation plants (MuJoCo)."""
    if trainer.plant is None:
        return None
    raws = [trainer.plant.raw, trainer.evaluator.plant.raw]
    if not all(hasattr(r, "physics_steps") for r in raws):
        return None
    return sum(int(r.physics_steps) * int(r.batch) for r in raws), sum(float(r.physics_seconds) for r in raws)


def _physics_timing(trainer: Trainer, before: tuple[int, float] | None, wall: float) -> dict:
    """Physics steps the run took and the share of its wall time (babbling, evaluations, the final reach) spent
    inside the simulator (MuJoCo plants)."""
    now = _physics_counters(trainer)
    if now is None or before is None:
        return {}
    steps, inside = now[0] - before[0], now[1] - before[1]
    return {"physics_steps": steps, "physics_seconds": inside, "physics_steps_per_s": steps / max(inside, 1e-9),
            "physics_share": inside / max(wall, 1e-9)}


def cli(argv: list[str] | None = None) -> int:
    """``main`` with bad input turned into a one-line error and exit status 2 (see ``cortex_ik._validate``)."""
    return run_cli(main, PROG, argv)


if __name__ == "__main__":
    sys.exit(cli())
