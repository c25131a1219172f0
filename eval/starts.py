"""The closed loop from any start: ``python eval/starts.py --checkpoint C [--random N] [--json FILE]``.

For a URDF checkpoint (a finger or a hand), each finger reaches 18 targets from the checkpoint's own start (its
evaluation targets, :func:`cortex_ik.protocol.finger_targets`: the paper's planes for the Shadow fingers), from the
middle of every joint's range, and from ``--random`` postures drawn uniformly within the limits (seeded). Away
from the paper's start its ±15 mm planes leave the workspace, so there the targets are reachable by construction:
the fingertips of 18 seeded postures within ±0.3 rad of the start, clamped to the limits
(:func:`cortex_ik.protocol.posture_targets`, as every non-Shadow finger is evaluated). Each start is reached by the
learned map G, where the run babbled a forward model A (``--forward-model``, or the one a hand plans with)
by G planning around blocked joints with A ("G+A", as a hand's training evaluations do), by A's damped inverse
("forward") and by G corrected by A ("corrected", G + A⁺(I − A G), :class:`cortex_ik.controllers.CorrectedController`),
and by the URDF pseudoinverse in the same loop (``--limit-method``: how they all plan around joints blocked at a
limit; by default the checkpoint's own, as its training evaluations planned: ``replan`` for a hand run,
``project`` for a finger, as ``eval/reach.py`` does), so a
target that the exact Jacobian does not reach from there either is told apart from the map's own misses
(``--controllers`` picks some of them). It
prints, per start and controller, how many of each finger's 18 targets end within 0.01 mm, and the worst error;
then each controller's map: the mean ‖J G − I‖_F over the training run's probe postures (a Sobol sample of the
central 80 % of every joint's range, :class:`cortex_ik.training.Evaluator`) and the open-loop error from the
checkpoint's start (the direction planned once, no feedback), per finger; and, where the run babbled a position
model P (every URDF run's default forward model), the closed loop from that start without vision: the loop sees the
fingertip where P puts it at the joint angles (``reach(..., internal_model=P)``), the error is the true fingertip's.
Last, with G among the controllers, how far each other controller's final postures from the checkpoint's start lie
from G's (mean |θ − θ_G| per joint, degrees): the joint coordination it shares with the network.

``--submovements N`` lets each reach make up to N corrective submovements (:func:`cortex_ik.reach.reach`; default
4, the library's :data:`cortex_ik.reach.DEFAULT_SUBMOVEMENTS`; ``--submovements 0`` for one movement): a finger that
ends farther than 0.01 mm from its target moves in joint space to the remembered posture whose fingertip lay nearest
the target, then closes the loop again from there. The table then also counts them. The maps' open and blind loops
below are one movement each: they measure the map.

``--no-vision`` makes every reach of the table one without vision, closed on the run's position model
(``reach(..., internal_model=P)``; the counts and the worst error are the true fingertips'), and ``--tol-mm T``
counts within T mm instead of 0.01 (it is also where submovements are triggered): a loop without vision ends where
P puts the target, so its counts are read at a coarser tolerance (``--no-vision --tol-mm 0.5``).
``--hidden N`` adds a second table: from each start, every controller reaches N hidden targets per finger, the
fingertips of N postures drawn uniformly over each finger's whole joint box (seeded by ``--seed``, apart from the
starts' draw), so most lie far from the start, across the workspace; it prints the share of each finger's within
the tolerance (with ``--submovements``, ``--no-vision`` and ``--tol-mm`` as for the 18).
``--fixed-damping`` reaches with the fixed λ of the forward models' inverses and of the re-plans, as before
2026-12-22 (``reach(..., scale_damping=False)``), to compare with the command-scaled damping of today.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import torch  # noqa: E402

from _common import ArgumentParser, load_checkpoint, run_cli, write_json  # noqa: E402
from cortex_ik.limits import METHODS as LIMIT_METHODS  # noqa: E402
from cortex_ik.reach import DEFAULT_SUBMOVEMENTS  # noqa: E402

PROG = "starts.py"
TOL_MM = 0.01


def starts(hand, q0: torch.Tensor, n_random: int, seed: int) -> list[tuple[str, torch.Tensor]]:
    """(name, (F, W) posture) pairs: the checkpoint's start, mid-range, and ``n_random`` seeded random postures."""
    gen = torch.Generator().manual_seed(seed)
    out = [("start", q0), ("mid-range", hand.clamp((hand.lower + hand.upper) / 2))]
    for k in range(n_random):
        u = torch.rand(hand.lower.shape, generator=gen, dtype=hand.lower.dtype)
        out.append((f"random {k}", hand.clamp(hand.lower + u * (hand.upper - hand.lower))))
    return out


CONTROLLERS = ("G", "G+A", "forward", "corrected", "pinv")
#: Offset of the hidden targets' seed from ``--seed`` (the starts' own draw), so the two draws are apart.
HIDDEN_SEED_OFFSET = 1_000


def hidden_targets(hand, n: int, seed: int) -> torch.Tensor:
    """(n, F, 3) the fingertips of ``n`` postures drawn uniformly over every finger's joint box (seeded)."""
    gen = torch.Generator().manual_seed(seed + HIDDEN_SEED_OFFSET)
    u = torch.rand(n, *hand.lower.shape, generator=gen, dtype=hand.lower.dtype)
    with torch.no_grad():
        return hand.fk(hand.clamp(hand.lower + u * (hand.upper - hand.lower)))


def measure(path: Path, n_random: int, seed: int, limit_method: str | None = None, submovements: int | None = None,
            only: tuple[str, ...] | None = None, *, no_vision: bool = False, tol_mm: float = TOL_MM,
            scale_damping: bool = True, hidden: int = 0) -> dict:
    """The table's rows and maps (``limit_method`` None: the checkpoint's own plan, :func:`limit_plan`), and with
    ``hidden`` > 0 the hidden targets' rows (:func:`hidden_targets`); ``submovements`` None: the library's default
    (:data:`cortex_ik.reach.DEFAULT_SUBMOVEMENTS`)."""
    from cortex_ik import protocol
    from cortex_ik.checkpoint import hand_and_net, hand_forward_net, limit_plan, plant_kind
    from cortex_ik.controllers import CorrectedController, ForwardModelController
    from cortex_ik.direct import POSITION_MODELS
    from cortex_ik.reach import DEFAULT_SUBMOVEMENTS, DirectController, PinvController, reach
    from cortex_ik.training import Evaluator

    submovements = DEFAULT_SUBMOVEMENTS if submovements is None else submovements

    ckpt = load_checkpoint(path)
    if plant_kind(ckpt) != "urdf":
        raise ValueError(f"checkpoint: {str(path)!r} was trained on a command plant; this script needs a URDF run")
    limit_method = limit_method or limit_plan(ckpt)["limit_method"]
    hand, net, q0 = hand_and_net(ckpt)
    net.requires_grad_(False)
    controllers = [("G", DirectController(net))]
    fnet = hand_forward_net(ckpt, hand, dtype=hand.lower.dtype)
    if fnet is not None:
        fnet.requires_grad_(False)
        # G whose limit-aware plan uses the forward model (a hand's training evaluations), and A's own inverse
        controllers += [("G+A", DirectController(net, fnet)), ("forward", ForwardModelController(fnet)),
                        ("corrected", CorrectedController(net, fnet))]
    controllers.append(("pinv", PinvController(hand)))
    if no_vision and not isinstance(fnet, POSITION_MODELS):
        raise ValueError(f"--no-vision: {str(path)!r} has no position model to close the loop on (every URDF hand run "
                         "babbles one; a finger run with --forward-model)")
    count = within_key(tol_mm)
    if only is not None:
        missing = sorted(set(only) - {name for name, _ in controllers})
        if missing:
            raise ValueError(f"--controllers: {', '.join(missing)} need(s) a forward model, which "
                             f"{str(path)!r} has not (train with --forward-model)")
        controllers = [(name, ctrl) for name, ctrl in controllers if name in only]
    rows, postures = [], {}  # postures: each controller's final postures from the checkpoint's start, (18, F, W)
    hidden_rows = []
    goals = hidden_targets(hand, hidden, seed) if hidden else None  # (N, F, 3)

    def reach_from(ctrl, targets, start):
        with torch.no_grad():
            return reach(hand, ctrl, targets, start, limit_method=limit_method, submovements=submovements,
                         tol_mm=tol_mm, internal_model=fnet if no_vision else None, scale_damping=scale_damping)

    for name, start in starts(hand, q0, n_random, seed):
        if goals is not None:
            for cname, ctrl in controllers:
                err = reach_from(ctrl, goals, start).error_mm  # (N, F)
                hidden_rows.append({"start": name, "controller": cname,
                                    "share_within": {tip: float((err[:, f] <= tol_mm).double().mean())
                                                     for f, tip in enumerate(hand.tips)},
                                    "max_mm": {tip: float(err[:, f].max()) for f, tip in enumerate(hand.tips)}})
        if name == "start":
            per = [protocol.finger_targets(f, start[i, : f.n_joints])[0] for i, f in enumerate(hand.fingers)]
        else:  # reachable by construction
            per = [protocol.posture_targets(f, start[i, : f.n_joints]) for i, f in enumerate(hand.fingers)]
        targets = torch.stack(per, dim=1)  # (18, F, 3)
        for cname, ctrl in controllers:
            result = reach_from(ctrl, targets, start)
            err = result.error_mm  # (18, F)
            if name == "start":
                postures[cname] = result.q[-1]
            rows.append({"start": name, "controller": cname, "submovements": int(result.submovements.sum()),
                         count: {tip: int((err[:, f] <= tol_mm).sum()) for f, tip in enumerate(hand.tips)},
                         "max_mm": {tip: float(err[:, f].max()) for f, tip in enumerate(hand.tips)}})
    evaluator = Evaluator(hand, q0=q0)
    maps = []
    for cname, ctrl in controllers:
        with torch.no_grad():
            inverse = evaluator.inverse_errors(net, None if cname in ("G", "G+A") else ctrl)  # (F,)
            open_loop = reach(hand, ctrl, evaluator.targets, q0, open_loop=True, limit_method=limit_method,
                              scale_damping=scale_damping).error_mm.mean(0)  # (F,)
            blind = None
            if isinstance(fnet, POSITION_MODELS):
                blind = reach(hand, ctrl, evaluator.targets, q0, limit_method=limit_method, internal_model=fnet,
                              scale_damping=scale_damping, submovements=0).error_mm.mean(0)  # (F,), one movement
        from_g = None
        if "G" in postures and cname != "G":  # how far its answers lie from G's: mean |θ − θ_G| per joint, degrees
            mask = hand.joint_mask.to(q0.dtype)
            gap = ((postures[cname] - postures["G"]).abs() * mask).sum(-1) / mask.sum(-1)  # (18, F) rad
            from_g = dict(zip(hand.tips, map(float, torch.rad2deg(gap.mean(0))), strict=True))
        maps.append({"controller": cname, "inverse_error": dict(zip(hand.tips, map(float, inverse), strict=True)),
                     "open_loop_mm": dict(zip(hand.tips, map(float, open_loop), strict=True)),
                     "blind_mm": None if blind is None else dict(zip(hand.tips, map(float, blind), strict=True)),
                     "from_g_deg": from_g})
    return {"checkpoint": str(path), "tips": list(hand.tips), "limit_method": limit_method,
            "scale_damping": scale_damping, "submovements": submovements, "no_vision": no_vision, "tol_mm": tol_mm,
            "rows": rows, "maps": maps, "hidden": hidden, "hidden_rows": hidden_rows}


def within_key(tol_mm: float) -> str:
    """The rows' count key: ``within_0_01_mm`` for 0.01 mm, ``within_0_5_mm`` for 0.5."""
    return f"within_{tol_mm:g}_mm".replace(".", "_")


def main(argv: list[str] | None = None) -> int:
    p = ArgumentParser(prog=PROG, description=__doc__.splitlines()[0], allow_abbrev=False)
    p.add_argument("--checkpoint", type=Path, required=True)
    p.add_argument("--random", type=int, default=3, help="random start postures (default 3)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--limit-method", choices=LIMIT_METHODS, default=None,
                   help="how the loop plans around joints blocked at a limit (cortex_ik.limits; default: the "
                        "checkpoint's own, replan for a hand run, project for a finger)")
    p.add_argument("--submovements", type=int, default=DEFAULT_SUBMOVEMENTS, metavar="N",
                   help="corrective submovements a reach may make after it ends farther than --tol-mm (default "
                        f"{DEFAULT_SUBMOVEMENTS}, the library's; 0 for one movement)")
    p.add_argument("--controllers", default=None, metavar="C,C",
                   help=f"only these controllers, comma-separated, of {', '.join(CONTROLLERS)} (default: every one the "
                        "checkpoint has)")
    p.add_argument("--no-vision", action="store_true",
                   help="every reach without vision, closed on the run's position model (errors: the true fingertips)")
    p.add_argument("--tol-mm", type=float, default=TOL_MM, metavar="T",
                   help="count the targets within T mm, and trigger submovements beyond it (default 0.01)")
    p.add_argument("--fixed-damping", action="store_true",
                   help="damp the forward models' inverses and the re-plans by their fixed λ, as before 2026-12-22, "
                        "not less for slow commands (cortex_ik.controllers.command_damping)")
    p.add_argument("--hidden", type=int, default=0, metavar="N",
                   help="also reach N hidden targets per finger from each start, drawn over each finger's whole joint "
                        "box, and print the share within --tol-mm (default 0: none)")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--figure", type=Path, default=None, metavar="FILE.png",
                   help="draw each controller's map from the start: planned once, and without vision where the run "
                        "has a position model (cortex_ik.figures.vision_figure)")
    args = p.parse_args(argv)
    if args.figure is not None and (args.figure.is_dir() or args.figure.suffix.lower() != ".png"):
        raise ValueError(f"--figure: expected a .png file name, got {str(args.figure)!r}")
    if not (args.tol_mm > 0 and args.tol_mm < float("inf")):
        raise ValueError(f"--tol-mm: expected a finite number > 0, got {args.tol_mm}")
    only = None
    if args.controllers is not None:
        only = tuple(c.strip() for c in args.controllers.split(",") if c.strip())
        bad = [c for c in only if c not in CONTROLLERS]
        if bad or not only:
            raise ValueError(f"--controllers: expected names from {', '.join(CONTROLLERS)}, got {args.controllers!r}")
    for name in ("random", "submovements", "hidden"):
        if getattr(args, name) < 0:
            raise ValueError(f"--{name}: expected an integer >= 0, got {getattr(args, name)}")
    result = measure(args.checkpoint, args.random, args.seed, args.limit_method, args.submovements, only,
                     no_vision=args.no_vision, tol_mm=args.tol_mm, scale_damping=not args.fixed_damping,
                     hidden=args.hidden)
    count = within_key(args.tol_mm)
    tips = result["tips"]
    width = max(12, *(len(t) for t in tips))  # whole tip names: a maker's can be longer than the numbers
    print(f"limit method: {result['limit_method']}" + ("" if args.limit_method else " (the checkpoint's own)")
          + ("; every reach without vision, on the run's position model" if args.no_vision else "")
          + ("; fixed damping" if args.fixed_damping else ""))
    print(f"{'start':<10} {'controller':<10} " + " ".join(f"{t:>{width}}" for t in tips)
          + f"   (of 18 within {args.tol_mm:g} mm)")
    for r in result["rows"]:
        print(f"{r['start']:<10} {r['controller']:<10} " + " ".join(f"{r[count][t]:>{width}}" for t in tips)
              + f"   max {max(r['max_mm'].values()):.3g} mm"
              + (f", {r['submovements']} submovements" if args.submovements else ""))
    if result["hidden_rows"]:
        print(f"\n{'start':<10} {'controller':<10} " + " ".join(f"{t:>{width}}" for t in tips)
              + f"   (% of {args.hidden} hidden targets within {args.tol_mm:g} mm)")
        for r in result["hidden_rows"]:
            print(f"{r['start']:<10} {r['controller']:<10} "
                  + " ".join(f"{100 * r['share_within'][t]:>{width}.1f}" for t in tips)
                  + f"   max {max(r['max_mm'].values()):.3g} mm")
    blind = all(m["blind_mm"] is not None for m in result["maps"])
    cell = max(19 if blind else 12, width)
    print(f"\n{'map':<19} " + " ".join(f"{t:>{cell}}" for t in tips)
          + "   (‖JG − I‖ over the probe / open loop" + (" / without vision" if blind else "") + ", mm)")
    for m in result["maps"]:
        print(f"{m['controller']:<19} " + " ".join(
            (f"{m['inverse_error'][t]:>5.3f} /{m['open_loop_mm'][t]:>6.3f}"
             + (f" /{m['blind_mm'][t]:>6.3f}" if blind else "")).rjust(cell) for t in tips))
    apart = [m for m in result["maps"] if m["from_g_deg"] is not None]
    if apart:
        print(f"\n{'posture from G':<19} " + " ".join(f"{t:>{width}}" for t in tips)
              + "   (mean |θ − θ_G| per joint at the end of the reaches from the start, degrees)")
        for m in apart:
            print(f"{m['controller']:<19} " + " ".join(f"{m['from_g_deg'][t]:>{width}.3f}" for t in tips))
    if args.json is not None:
        write_json(args.json, result)
    if args.figure is not None:
        from cortex_ik.figures import save_figure, vision_figure

        save_figure(vision_figure(result["maps"], tips, title=f"{Path(args.checkpoint).parent.name}: the map from "
                                  "the start, planned once and without vision"), args.figure)
        print(f"{PROG}: figure -> {args.figure}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main, PROG))
