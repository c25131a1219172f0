"""The layer at its defaults on any checkpoint: ``python eval/layer_check.py --checkpoint C [C ...]``.

For each URDF checkpoint (a finger or a hand), ``DirectIK.from_checkpoint(C)`` with no arguments solves
``--frames`` whole frames (one target per fingertip), starting from the checkpoint's start posture, on two sets of
reachable targets: the fingertips of postures within ±0.3 rad of the start posture (``near``, as the benchmark
draws them), and of postures drawn uniformly over the central 80 % of every joint's range (``anywhere``). It
prints the share of fingertips within 0.01 mm and 0.1 mm, the median and worst error, and frames per second (the
best of three timed calls, float64, one thread), and the same for a stream (one frame at a time, warm-started,
frames/s of the median of five passes); ``--json FILE`` keeps them.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import torch  # noqa: E402

from _common import ArgumentParser, run_cli, write_json  # noqa: E402

PROG = "layer_check.py"
#: Timed passes over the stream; its frames/s is the median pass's.
STREAM_PASSES = 5


def frames(layer, n: int, kind: str, seed: int) -> torch.Tensor:
    """(n, F, 3) reachable whole-hand frames: the fingertips of n postures (see the module docstring)."""
    hand = layer.hand
    lo, hi = hand.lower, hand.upper
    gen = torch.Generator().manual_seed(seed)
    u = torch.rand(n, *lo.shape, generator=gen, dtype=lo.dtype)
    if kind == "near":
        q = hand.clamp(layer._padded(layer.q0) + (2 * u - 1) * 0.3)
    else:
        q = lo + (hi - lo) * (0.1 + 0.8 * u)
    return hand.fk(q * hand.joint_mask)


def stream(layer, n: int, seed: int, *, compile_layer: bool = False) -> dict:
    """Frame by frame (B = 1), each solve warm-started from the last answer, along a smooth path: the fingertips of
    postures interpolated between 8 random near-start postures (the way retargeting runs); frames/s of the median of
    :data:`STREAM_PASSES` timed passes."""
    hand = layer.hand
    gen = torch.Generator().manual_seed(seed + 1)
    start = layer._padded(layer.q0)
    keys = hand.clamp(start + (2 * torch.rand(8, *start.shape, generator=gen, dtype=start.dtype) - 1) * 0.3)
    s = torch.linspace(0, 7, n, dtype=start.dtype)
    i = s.floor().long().clamp(max=6)
    w = (s - i)[:, None, None]
    target = hand.fk((keys[i] * (1 - w) + keys[i + 1] * w) * hand.joint_mask)  # (n, F, 3)
    solve = torch.compile(layer, fullgraph=True, dynamic=False) if compile_layer else layer
    q = layer.q0.clone()
    errs = []
    with torch.no_grad():
        frames = [target[k:k + 1].clone() for k in range(n)]  # (1, F, 3) each, as a stream delivers them
        for k in range(3):  # warm up (and compile)
            solve(frames[k], q0=q)
        passes = []
        for _ in range(STREAM_PASSES):  # the median pass: one pass on a shared machine can be twice another
            q = layer.q0.clone()
            t = time.perf_counter()
            for k in range(n):
                q = solve(frames[k], q0=q)[0]
            passes.append(time.perf_counter() - t)
        seconds = statistics.median(passes)
        q = layer.q0.clone()
        for k in range(n):
            q = solve(frames[k], q0=q)[0]
            errs.append((hand.fk(layer._padded(q)) - target[k]).norm(dim=-1) * 1000.0)
    err = torch.cat(errs)
    within = {f"within_{str(tol).replace('.', '_')}_mm": float((err <= tol).double().mean()) for tol in (0.01, 0.1)}
    return {**within, "median_mm": float(err.median()), "max_mm": float(err.max()), "frames_per_s": n / seconds,
            "frames": n}


def check(path: Path, n: int, seed: int, *, compile_layer: bool = False, **options) -> dict:
    from cortex_ik import DirectIK

    layer = DirectIK.from_checkpoint(path, **options)
    if layer.hand is None:
        raise ValueError(f"checkpoint: {str(path)!r} holds no hand layer")
    out = {"checkpoint": str(path), "tips": layer.tips, "solve_steps": layer.solve_steps,
           "polish_steps": layer.polish_steps, "restarts": layer.restarts}
    for kind in ("near", "anywhere"):
        target = frames(layer, n, kind, seed)
        with torch.no_grad():
            q = layer(target)
            best = float("inf")
            for _ in range(3):
                t = time.perf_counter()
                layer(target)
                best = min(best, time.perf_counter() - t)
        err = (layer.hand.fk(layer._padded(q)) - target).norm(dim=-1).reshape(-1) * 1000.0
        out[kind] = {"within_0_01_mm": float((err <= 0.01).double().mean()),
                     "within_0_1_mm": float((err <= 0.1).double().mean()), "median_mm": float(err.median()),
                     "max_mm": float(err.max()), "frames_per_s": n / best, "frames": n}
    out["stream"] = stream(layer, min(n, 500), seed, compile_layer=compile_layer)
    return out


def main(argv: list[str] | None = None) -> int:
    p = ArgumentParser(prog=PROG, description=__doc__.splitlines()[0], allow_abbrev=False)
    p.add_argument("--checkpoint", type=Path, nargs="+", required=True)
    p.add_argument("--frames", type=int, default=4096)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--compile", action="store_true", help="stream through torch.compile(layer, fullgraph=True)")
    p.add_argument("--solve-steps", type=int, default=None, help="override the default (to compare)")
    p.add_argument("--polish-steps", type=int, default=None, help="override the default (to compare)")
    p.add_argument("--restarts", type=int, default=None, help="override the default (to compare)")
    args = p.parse_args(argv)
    if args.frames < 1:
        raise ValueError(f"--frames: expected a positive integer, got {args.frames}")
    torch.set_num_threads(1)
    options = {k: v for k, v in (("solve_steps", args.solve_steps), ("polish_steps", args.polish_steps),
                                 ("restarts", args.restarts)) if v is not None}
    rows = [check(c, args.frames, args.seed, compile_layer=args.compile, **options) for c in args.checkpoint]
    print(f"{'checkpoint':<34} {'set':<9} {'≤0.01 mm':>9} {'≤0.1 mm':>8} {'median mm':>10} {'max mm':>9} "
          f"{'frames/s':>9}")
    for row in rows:
        for kind in ("near", "anywhere", "stream"):
            r = row[kind]
            print(f"{row['checkpoint'][-34:]:<34} {kind:<9} {100 * r['within_0_01_mm']:>8.2f}% "
                  f"{100 * r['within_0_1_mm']:>7.2f}% {r['median_mm']:>10.2e} {r['max_mm']:>9.3g} "
                  f"{r['frames_per_s']:>9,.0f}")
    if args.json is not None:
        write_json(args.json, rows)
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main, PROG))
