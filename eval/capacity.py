"""What the DIRECT network can represent at all: ``python eval/capacity.py [--urdf U --tip T1,T2] [--basis 32,64,128]``.

Babbling fits G(θ) to random movements, Δθ from the fingertip displacement Δx they cause. How far the result is
from an inverse of the kinematics, mean ‖J G − I‖_F over the training run's probe postures (a Sobol sample of the
central 80 % of every joint's range, :class:`cortex_ik.training.Evaluator`), mixes two things: what babbling
shows the network (finite movements, whose curvature acts as noise; a random walk) and what a network of K units
can represent. This script takes babbling out. For each K it fits a fresh network (equations (3)–(4), shared
context field, the default widths) with the same least-squares learner to Δθ from exact, linear displacements
Δx = J(θ)Δθ, at postures drawn uniformly over every finger's joint box and isotropic Δθ. That regression's target
is the minimum-norm inverse J⁺ itself, so its ‖J G − I‖ is what K units can do at best, whatever the babbling. It
prints, per K, each finger's ‖J G − I‖, the features per finger (the size of the normal equations) and the fit's
wall time; ``--json FILE`` writes the same.

The URDF is the kinematics' only use here: this is a measurement of the network, not a way to train it.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import torch  # noqa: E402

from _common import ArgumentParser, run_cli, write_json  # noqa: E402

PROG = "capacity.py"
#: The network sizes measured by default (256 is accepted; on a 5-finger hand its normal equations take ~0.9 GB).
DEFAULT_BASIS = (32, 64, 128)


def parse_basis(text: str) -> tuple[int, ...]:
    """``--basis 32,64`` → (32, 64), each an integer ≥ 1."""
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        values = ()
    if not values or any(v < 1 for v in values):
        raise ValueError(f"--basis: expected comma-separated integers >= 1, got {text!r}")
    return values


@torch.no_grad()
def measure(urdf, tips, basis, *, samples: int = 20_000, ridge: float = 1e-3, seed: int = 0,
            step_rad: float = 0.1) -> dict:
    """Each K's best-case ‖J G − I‖ per finger (see the module docstring)."""
    from cortex_ik.babbling import LeastSquaresLearner
    from cortex_ik.direct import DirectNet
    from cortex_ik.hand import Hand
    from cortex_ik.training import Evaluator

    hand = Hand(urdf, tips, dtype=torch.float64)
    evaluator = Evaluator(hand)
    lo, hi = hand.lower, hand.upper
    mask = hand.joint_mask.to(torch.float64)
    rows = []
    for k in basis:
        gen = torch.Generator().manual_seed(seed)
        net = DirectNet(lo, hi, joint_mask=hand.joint_mask, n_basis=k, generator=gen, dtype=torch.float64)
        learner = LeastSquaresLearner(net, ridge=ridge)
        start = time.perf_counter()
        done = 0
        while done < samples:
            n = min(500, samples - done)
            q = lo + torch.rand(n, *lo.shape, generator=gen, dtype=torch.float64) * (hi - lo)
            dq = (2.0 * torch.rand(q.shape, generator=gen, dtype=torch.float64) - 1.0) * step_rad * mask
            dx = (hand.jacobian(q) @ dq[..., None])[..., 0]  # linear: no curvature, no noise
            learner.step(q, dq, dx, solve=False)
            done += n
        learner.sync()
        seconds = time.perf_counter() - start
        errors = evaluator.inverse_errors(net)
        rows.append({"n_basis": k, "features_per_finger": int(learner.gram.shape[-1]), "fit_s": seconds,
                     "inverse_error": dict(zip(hand.tips, map(float, errors), strict=True))})
    return {"urdf": str(urdf), "tips": list(hand.tips), "samples": samples, "ridge": ridge, "seed": seed,
            "rows": rows}


def main(argv: list[str] | None = None) -> int:
    p = ArgumentParser(prog=PROG, description=__doc__.splitlines()[0], allow_abbrev=False)
    p.add_argument("--urdf", type=Path, default=Path("robots/shadow_hand.urdf"))
    p.add_argument("--tip", default=None, metavar="T1,T2", help="tip links (default: the Shadow fingertips the URDF "
                                                                 "has)")
    p.add_argument("--basis", default=",".join(map(str, DEFAULT_BASIS)), metavar="K,K",
                   help=f"units per context field to measure (default {','.join(map(str, DEFAULT_BASIS))})")
    p.add_argument("--samples", type=int, default=20_000, help="linearised movements per fit (default 20,000)")
    p.add_argument("--ridge", type=float, default=1e-3, help="the learner's relative ridge (default 1e-3, "
                                                             "babble.py's)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    basis = parse_basis(args.basis)
    if args.samples < 1:
        raise ValueError(f"--samples: expected an integer >= 1, got {args.samples}")
    if not args.ridge > 0:
        raise ValueError(f"--ridge: expected a number > 0, got {args.ridge}")
    tips = None if args.tip is None else [t.strip() for t in args.tip.split(",") if t.strip()]
    torch.set_num_threads(1)
    result = measure(args.urdf, tips, basis, samples=args.samples, ridge=args.ridge, seed=args.seed)
    names = result["tips"]
    print(f"{'K':>5} {'features':>9} {'fit s':>7}  " + " ".join(f"{t[-12:]:>12}" for t in names)
          + "   (best-case ‖JG − I‖: G fitted to exact linear displacements)")
    for r in result["rows"]:
        print(f"{r['n_basis']:>5} {r['features_per_finger']:>9} {r['fit_s']:>7.1f}  "
              + " ".join(f"{r['inverse_error'][t]:>12.3f}" for t in names))
    if args.json is not None:
        write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main, PROG))
