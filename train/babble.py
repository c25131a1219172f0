"""Train the DIRECT network by motor babbling: ``python train/babble.py``.

Defaults train the Shadow Hand first finger on a CPU in well under a minute. The run folder (``--out``,
default ``runs/<timestamp>``) gets the TensorBoard events (``tensorboard --logdir runs``),
``checkpoint.pt``, ``metrics.json`` and ``center_out.png``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout without installing

import torch  # noqa: E402

from cortex_ik.babbling import LEARNERS  # noqa: E402
from cortex_ik.checkpoint import atomic_write_bytes, save_checkpoint  # noqa: E402
from cortex_ik.kinematics import DEFAULT_TIP, DEFAULT_URDF  # noqa: E402
from cortex_ik.training import PAPER_PHASES_MM, BabbleConfig, Trainer  # noqa: E402


def parse_args(argv=None) -> argparse.Namespace:
    d = BabbleConfig()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--out", type=Path, default=None, help="run folder (default: runs/<timestamp>)")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--movements", type=int, default=d.movements, help="babbling movements in total")
    p.add_argument("--batch", type=int, default=d.batch, help="babbling fingers in parallel (1 = the paper's regime)")
    p.add_argument("--learner", choices=LEARNERS, default=d.learner)
    p.add_argument("--lr", type=float, default=d.lr, help="gradient learners' step size")
    p.add_argument("--n-basis", type=int, default=d.n_basis, help="Gaussian units per context field")
    p.add_argument("--per-pair", action="store_true", help="one context field per (i, j) as in the paper")
    p.add_argument("--eval-points", type=int, default=d.eval_points)
    p.add_argument("--device", default=d.device)
    p.add_argument("--dtype", choices=("float32", "float64"), default=d.dtype)
    p.add_argument("--urdf", default=str(DEFAULT_URDF))
    p.add_argument("--tip", default=DEFAULT_TIP)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    cfg = BabbleConfig(
        movements=args.movements, batch=args.batch, learner=args.learner, lr=args.lr, n_basis=args.n_basis,
        shared_context=not args.per_pair, seed=args.seed, eval_points=args.eval_points, dtype=args.dtype,
        device=args.device, urdf=str(Path(args.urdf).resolve()), tip=args.tip,
    )
    out = args.out or Path("runs") / time.strftime("%Y%m%d-%H%M%S")
    trainer = Trainer(cfg)  # validates the config, the URDF and the tip before anything is written

    from tqdm import tqdm

    from cortex_ik.logging import RunLogger
    from cortex_ik.plotting import center_out_figure
    from cortex_ik.reach import DirectController, reach

    out.mkdir(parents=True, exist_ok=True)
    logger = RunLogger(out, trainer.evaluator.planes)
    bar = tqdm(total=cfg.movements, unit="mov", desc="babbling", disable=args.no_progress, file=sys.stderr)

    def on_step(movements, _loss):
        bar.update(movements - bar.n)

    def on_eval(rec):
        logger.log_eval(rec)
        bar.set_postfix(reach_mm=f"{float(rec['reach_error_mm'].mean()):.4f}", inv=f"{rec['inverse_error']:.3f}")

    t0 = time.perf_counter()
    summary = trainer.run(on_eval=on_eval, on_step=on_step)
    wall = time.perf_counter() - t0
    bar.close()
    summary["wall_time_s"] = wall

    with torch.no_grad():
        final = reach(trainer.finger, DirectController(trainer.net), trainer.evaluator.targets, trainer.evaluator.q0)
    fig = center_out_figure(final, trainer.evaluator.planes, finger=trainer.finger,
                            title=f"Centre-out reaching after {trainer.movements} babbling movements")
    fig.savefig(out / "center_out.png", dpi=120)
    logger.log_figure("figures/center_out", fig, trainer.movements)
    hparams = {k: v for k, v in asdict(cfg).items() if k not in ("urdf",)}
    logger.log_summary(summary, trainer.movements, hparams)
    logger.close()

    save_checkpoint(out / "checkpoint.pt", trainer, metrics=summary)
    atomic_write_bytes(out / "metrics.json", (json.dumps(summary, indent=2) + "\n").encode())

    print(f"\n{cfg.movements} babbling movements ({cfg.learner}, batch {cfg.batch}) in {wall:.1f} s -> {out}")
    print(f"{'phase':<8} {'ours (mm)':>20} {'paper (mm)':>16}")
    for phase, row in summary["phases"].items():
        pm, ps = PAPER_PHASES_MM[phase]
        print(f"{phase:<8} {row['mean_mm']:>9.4f} ± {row['sd_mm']:<8.4f} {pm:>7.2f} ± {ps:<6.2f}")
    f = summary["final"]
    print(f"final: reach {f['reach_error_mm_mean']:.4f} mm (max {f['reach_error_mm_max']:.4f}), open loop "
          f"{f['open_loop_error_mm_mean']:.3f} mm, inverse error ||JG-I|| {f['inverse_error']:.3f}")
    return 0


def cli() -> int:
    try:
        return main()
    except ValueError as exc:
        print(f"babble.py: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("babble.py: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(cli())
