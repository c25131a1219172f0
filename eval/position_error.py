"""How far a run's position model is from the fingertip, over the whole joint box: ``python eval/position_error.py
--checkpoint runs/<hand>/checkpoint.pt [--checkpoint ...]``.

A URDF run babbles a model of where each fingertip is, x ≈ P(θ) (its forward model; ``--position-basis``). The loop
without vision ends where P is wrong, and P's Jacobian is the forward model whose inverse steers. This script draws
postures uniformly over every finger's joint box (seeded) and prints, per finger, its model's features (the
coefficients a coordinate, padded joints' left out) and ‖P(θ) − FK(θ)‖ in mm: the mean,
the 95th percentile and the largest, and the mean over the postures with two or more joints within 5 % of their
range from a limit (the workspace's edges, where babbling's random walk reflects and local models extrapolate).
``--json FILE`` writes the same. The URDF is used only to measure.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import torch  # noqa: E402

from _common import ArgumentParser, load_checkpoint, run_cli, write_json  # noqa: E402

PROG = "position_error.py"
#: A joint this share of its range from a limit counts as at the edge.
EDGE_SHARE = 0.05


@torch.no_grad()
def measure(path: Path, *, samples: int = 20_000, seed: int = 0) -> dict:
    """The errors of one checkpoint's position model (see the module docstring)."""
    from cortex_ik.checkpoint import hand_and_net, hand_forward_net, plant_kind
    from cortex_ik.direct import POSITION_MODELS

    ckpt = load_checkpoint(path)
    if plant_kind(ckpt) != "urdf":
        raise ValueError(f"checkpoint: {str(path)!r} was trained on a command plant; this script needs a URDF run")
    hand = hand_and_net(ckpt)[0]
    model = hand_forward_net(ckpt, hand, dtype=hand.lower.dtype)
    if not isinstance(model, POSITION_MODELS):
        raise ValueError(f"checkpoint: {str(path)!r} has no position model (its run babbled none, or a model of "
                         "displacements)")
    gen = torch.Generator().manual_seed(seed)
    lo, hi = hand.lower, hand.upper
    u = torch.rand(samples, *lo.shape, generator=gen, dtype=lo.dtype)
    q = lo + u * (hi - lo)
    err = (model.position(q) - hand.fk(q)).norm(dim=-1) * 1000.0  # (N, F) mm
    edge = ((torch.minimum(u, 1 - u) < EDGE_SHARE) & hand.joint_mask).sum(-1) >= 2  # (N, F)
    real = model.feature_mask().sum(-1)  # (F,) the features each finger really has (padded joints' are 0)
    fingers = {}
    for f, tip in enumerate(hand.tips):
        e = err[:, f]
        fingers[tip] = {"features": int(real[f]), "mean_mm": float(e.mean()), "p95_mm": float(e.quantile(0.95)),
                        "max_mm": float(e.max()),
                        "edge_mean_mm": float(e[edge[:, f]].mean()) if bool(edge[:, f].any()) else None,
                        "edge_samples": int(edge[:, f].sum())}
    basis = "fourier" if hasattr(model, "order") else "gaussian"
    return {"checkpoint": str(path), "basis": basis, "features_per_finger": int(model.linear_parameters().shape[-1]),
            "samples": samples, "seed": seed, "fingers": fingers}


def main(argv: list[str] | None = None) -> int:
    p = ArgumentParser(prog=PROG, description=__doc__.splitlines()[0], allow_abbrev=False)
    p.add_argument("--checkpoint", type=Path, action="append", required=True,
                   help="checkpoint.pt of a URDF run (repeat to compare runs)")
    p.add_argument("--samples", type=int, default=20_000, help="postures drawn per finger (default 20,000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    if args.samples < 1:
        raise ValueError(f"--samples: expected an integer >= 1, got {args.samples}")
    results = [measure(path, samples=args.samples, seed=args.seed) for path in args.checkpoint]
    print(f"{'checkpoint':<34} {'basis':<8} {'features':>8}  {'finger':<16} {'mean':>7} {'p95':>7} {'max':>7}"
          f" {'edges':>7}   (‖P(θ) − FK(θ)‖ mm over the joint box; edges: 2+ joints within 5 % of a limit)")
    for r in results:
        for tip, row in r["fingers"].items():
            edge = "-" if row["edge_mean_mm"] is None else f"{row['edge_mean_mm']:.3f}"
            print(f"{r['checkpoint'][-34:]:<34} {r['basis']:<8} {row['features']:>8}  {tip[-16:]:<16} "
                  f"{row['mean_mm']:>7.3f} {row['p95_mm']:>7.3f} {row['max_mm']:>7.3f} {edge:>7}")
    if args.json is not None:
        write_json(args.json, results)
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main, PROG))
