"""Benchmark babbling, training and inverse kinematics: ``python eval/bench.py [--out bench.json]``.

One run prints a table per section and writes them all to a JSON file (``--sections`` picks some of them):

1. ``babbling``: babbling throughput (movements/s) of each learner (lstsq, adam, sgd) with shared and per-(i, j)
   context fields (babbling cycles and learner updates only, no evaluation);
2. ``training``: babbling movements, babbling seconds and wall seconds (evaluations included) until the mean
   closed-loop reach error on the 18 centre-out targets first reaches 0.4, 0.1 and 0.01 mm, and the whole
   default run's wall time;
3. ``ik``: inverse kinematics on the same ``--goals`` reachable targets near the start posture (FK of
   q0 + U(±0.3 rad), clamped): goals/s (median of ``--repeats``), share within 0.01 and 0.1 mm, mean error and
   peak memory, for DirectIK solve mode (pure DIRECT and the DIRECT + 1 Gauss–Newton hybrid), DirectIK movement
   mode, the pseudoinverse and DLS reaching loops, and pytorch_kinematics' ``PseudoInverseIK`` (position only)
   from q0 and with 10 random restarts;
4. ``gradients``: DirectIK gradients, backpropagation through the unrolled loop against the implicit gradient at
   the solution (time, memory, ‖J ∂q/∂x − I‖, agreement with finite differences, parameter-gradient norm);
5. ``hot_paths``: the hot paths before and after the fast paths: pytorch_kinematics FK against the
   product-of-exponentials FK, and equation (3) as written against ``DirectNet.forward``'s factored form for
   large batches;
6. ``hand`` (``--hand URDF``, default ``robots/shadow_hand.urdf``; ``--no-hand`` skips it): the default training
   run of every finger beside the one-finger default run of section 2 (wall seconds, per-finger late-phase error,
   open-loop and inverse-model error, when every finger stays below each threshold), then IK on
   ``--hand-frames`` reachable whole-hand frames (each fingertip the FK of a posture within ±0.3 rad of the start):
   DirectIK (solve, hybrid, movement; all fingers in one call) against pytorch_kinematics' ``PseudoInverseIK``
   (10 restarts, one solve per finger chain, times added) and dex-retargeting's ``PositionOptimizer`` (one frame
   at a time, from the start posture and warm-started, at its defaults and with ``norm_delta=0, ftol 1e-9``;
   the first ``--dex-frames`` of them, which the movement mode also gets);
7. ``stream`` (``--no-stream`` skips it): streaming, B = 1, frame by frame along ``--stream-frames`` frames of a
   smooth path (the fingertips of postures interpolated between 8 random postures within ±0.3 rad of the start,
   as ``eval/layer_check.py`` streams), each solve warm-started from the last answer, on the CPU in the
   checkpoint's dtype: ``DirectIK.from_checkpoint`` at its defaults (``--hand-checkpoint``, else the hand of
   section 6) against mink's differential IK on ``robots/shadow_hand.xml`` (position-only site tasks, daqp,
   iterated until every fingertip is within 1e-5 m or 20 iterations). Frames/s is the median of ``--repeats``
   passes, the solvers' passes taken in turn (as section 6's fast DirectIK rows are), so that they share the
   machine's drift; both answers' errors are recomputed with the URDF hand's FK.

dex-retargeting and mink are optional extras (``pip install -e ".[bench]"``): without them the bench says so and
skips their rows.

Peak memory: ``torch.cuda.max_memory_allocated`` on a GPU; on the CPU the peak of the running sum of the
allocations torch.profiler records (tensor memory only, not the interpreter). Timings on a shared CPU are
noisy: compare ratios within one run.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NamedTuple

sys.path.insert(0, str(Path(__file__).resolve().parent))  # eval/_common, which puts the checkout on the path

import torch  # noqa: E402

from _common import ArgumentParser, run_cli, write_json  # noqa: E402
from cortex_ik import protocol  # noqa: E402
from cortex_ik.babbling import Babbler, make_learner  # noqa: E402
from cortex_ik.checkpoint import finger_and_net, load_checkpoint, save_checkpoint  # noqa: E402
from cortex_ik.direct import DirectNet  # noqa: E402
from cortex_ik.hand import SHADOW_HAND_URDF  # noqa: E402
from cortex_ik.ik import DirectIK  # noqa: E402
from cortex_ik.kinematics import Finger, robot_file  # noqa: E402
from cortex_ik.reach import DLSController, PinvController, reach  # noqa: E402
from cortex_ik.training import BabbleConfig, Trainer, solver_threads  # noqa: E402

PROG = "bench.py"
THRESHOLDS_MM = (0.4, 0.1, 0.01)
NEAR_START_RAD = 0.3
#: Every section, in the order a run prints them (``--sections``).
SECTION_NAMES = ("babbling", "training", "ik", "gradients", "hot_paths", "hand", "stream")
FINGER_SECTIONS = ("ik", "gradients", "hot_paths")  # the ones that need a one-finger model
PK_HAND_ROW = "pk PseudoInverseIK, 10 restarts, one solve per finger"
SHADOW_HAND_MJCF = robot_file("shadow_hand.xml")
MINK_TOL_M = 1e-5  # every fingertip this close to its target ends a frame's iterations
MINK_MAX_ITERATIONS = 20
MINK_DAMPING = 1e-6  # on the QP's diagonal; J^T J's nonzero eigenvalues are ~1e-4 to 1e-2 m²
# One differential-IK iteration per solve_ik call: the position tasks and the configuration limit are written in
# Δq, so dt only scales the velocity solve_ik returns and integrate_inplace multiplies back.
MINK_DT = 1.0


def parse_args(argv=None) -> argparse.Namespace:
    p = ArgumentParser(prog=PROG, description=__doc__.splitlines()[0],
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("bench.json"), help="JSON file for the tables")
    p.add_argument("--sections", nargs="+", choices=SECTION_NAMES, default=list(SECTION_NAMES),
                   help="the sections to run (the flags below drop some of them)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--dtype", choices=("float32", "float64"), default="float64")
    p.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's)")
    p.add_argument("--solver-threads", type=int, default=None, metavar="N",
                   help="threads for the training runs' least-squares solves, as train/babble.py (default: every core)")
    p.add_argument("--goals", type=int, default=4096, help="IK targets")
    p.add_argument("--movements", type=int, default=BabbleConfig.movements, help="babbling movements per training")
    p.add_argument("--eval-points", type=int, default=BabbleConfig.eval_points)
    p.add_argument("--cycles", type=int, default=20, help="babbling cycles per throughput measurement")
    p.add_argument("--repeats", type=int, default=5,
                   help="timed repeats of each fast IK method and stream (the hand and stream rows in turn)")
    p.add_argument("--grad-batch", type=int, default=256, help="targets in the gradient comparison")
    p.add_argument("--checkpoint", type=Path, default=None,
                   help="IK with this model (default: the default training run of section 2)")
    p.add_argument("--skip-training", action="store_true", help="skip sections 1-2 (needs --checkpoint)")
    p.add_argument("--no-memory", action="store_true",
                   help="skip the peak-memory measurements (on the CPU they rerun each method under torch.profiler)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--hand", type=Path, default=SHADOW_HAND_URDF, help="hand URDF of section 6")
    p.add_argument("--hand-tips", default=None, help="its tips, comma-separated (default: the Shadow fingertips)")
    p.add_argument("--no-hand", action="store_true", help="skip section 6")
    p.add_argument("--hand-frames", type=int, default=4096, help="whole-hand frames for the hand IK")
    p.add_argument("--dex-frames", type=int, default=256,
                   help="of them, frames solved one at a time (dex-retargeting) or by the GO-gated movement")
    p.add_argument("--hand-checkpoint", type=Path, default=None,
                   help="hand checkpoint streamed in section 7 (default: the hand trained in section 6)")
    p.add_argument("--no-stream", action="store_true", help="skip section 7")
    p.add_argument("--stream-frames", type=int, default=500, help="frames of the streamed path")
    return p.parse_args(argv)


# ------------------------------------------------------------------------------------------------------------
# NamedTuples and a plain class, not dataclasses: the tests import this script without registering it in
# sys.modules, which dataclasses need to resolve postponed annotations.
class Table(NamedTuple):
    """One printed table: ``columns`` are (row key, header, format spec; "" prints ``str(value)``)."""

    title: str
    rows: list[dict]
    columns: list[tuple[str, str, str]]


class Section(NamedTuple):
    """What one section returns: its JSON entries (top-level key → value), its tables and its notes."""

    results: dict
    tables: Sequence[Table] = ()
    notes: Sequence[str] = ()


class Context:
    """What the sections share: the arguments, where to run, and the models earlier sections trained.

    Attributes:
        trainer: the one-finger default run (section 2), once it ran; ``training_rows`` its table.
        hand_trainer: the hand's default run (section 6), once it ran.
    """

    def __init__(self, args: argparse.Namespace, device: torch.device, dtype: torch.dtype):
        self.args, self.device, self.dtype = args, device, dtype
        self.trainer: Trainer | None = None
        self.training_rows: list[dict] = []
        self.hand_trainer: Trainer | None = None
        self._finger_net: tuple[Finger, DirectNet] | None = None

    def finger_and_net(self) -> tuple[Finger, DirectNet]:
        """The one-finger model of sections 3-5: ``--checkpoint``'s, else section 2's default run."""
        if self._finger_net is None:
            if self.args.checkpoint is not None:
                finger, net = finger_and_net(load_checkpoint(self.args.checkpoint), device=self.device,
                                             dtype=self.dtype)
            else:
                finger, net = self.trainer.finger, self.trainer.net.finger(0)
            net.requires_grad_(True)
            self._finger_net = finger, net
        return self._finger_net


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def timed(fn, device: torch.device, repeats: int = 1, warmup: int = 0):
    """(median seconds, last result) of ``repeats`` calls after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    times, out = [], None
    for _ in range(repeats):
        _sync(device)
        t0 = time.perf_counter()
        out = fn()
        _sync(device)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def timed_together(fns: dict, device: torch.device, repeats: int) -> dict:
    """{name: (median seconds, last result)} of ``repeats`` rounds that call every function once each, in turn,
    after one untimed call each: on a shared machine whose speed drifts, methods timed side by side share the drift
    (timed one after the other, the hand's defaults measured 0.83× the 4 + 2 hybrid; interleaved, in the same hour,
    0.96–1.05×)."""
    for fn in fns.values():
        fn()
    times = {name: [] for name in fns}
    outs = {}
    for _ in range(repeats):
        for name, fn in fns.items():
            _sync(device)
            t0 = time.perf_counter()
            outs[name] = fn()
            _sync(device)
            times[name].append(time.perf_counter() - t0)
    return {name: (statistics.median(times[name]), outs[name]) for name in fns}


def peak_bytes(fn, device: torch.device) -> int:
    """Peak tensor memory allocated while ``fn()`` runs, bytes (see the module docstring)."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)
        torch.cuda.reset_peak_memory_stats(device)
        base = torch.cuda.memory_allocated(device)
        fn()
        torch.cuda.synchronize(device)
        return torch.cuda.max_memory_allocated(device) - base
    from torch.profiler import ProfilerActivity, profile

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with profile(activities=[ProfilerActivity.CPU], profile_memory=True) as prof:
            fn()
    current = best = 0
    for event in sorted(prof.events(), key=lambda e: e.time_range.start):
        current += event.self_cpu_memory_usage
        best = max(best, current)
    return int(best)


def print_table(title: str, rows: list[dict], columns: list[tuple[str, str, str]]) -> None:
    """Print ``rows`` under ``title``; ``columns`` are (key, header, format)."""
    print(f"\n## {title}")
    cells = [[h for _, h, _ in columns]]
    for row in rows:
        line = []
        for key, _, fmt in columns:
            value = row.get(key)
            line.append("—" if value is None else (format(value, fmt) if fmt else str(value)))
        cells.append(line)
    widths = [max(len(r[i]) for r in cells) for i in range(len(columns))]
    for k, r in enumerate(cells):
        padded = [c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True))]
        print("| " + " | ".join(padded) + " |")
        if k == 0:
            print("|" + "|".join("-" * (w + 2) for w in widths) + "|")


def print_section(section: Section) -> None:
    for table in section.tables:
        print_table(table.title, table.rows, table.columns)
    for note in section.notes:
        print(f"\nnote: {note}")


def _error_stats(err_mm: torch.Tensor) -> dict:
    flat = err_mm.reshape(-1).double()
    return {"within_0.01mm": float((flat <= 0.01).double().mean()),
            "within_0.1mm": float((flat <= 0.1).double().mean()),
            "mean_error_mm": float(flat.mean()), "median_error_mm": float(flat.median()),
            "p99_error_mm": float(flat.quantile(0.99)), "max_error_mm": float(flat.max())}


# ------------------------------------------------------------------------------------------------------------
def babbling_throughput(args, device, dtype) -> list[dict]:
    rows = []
    for shared in (True, False):
        for learner_name in ("lstsq", "adam", "sgd"):  # lstsq-adam is these two in turn
            finger = Finger(device=device, dtype=dtype)
            gen = torch.Generator(device=device).manual_seed(args.seed)
            net = DirectNet(finger.lower, finger.upper, shared_context=shared, generator=gen,
                            device=device, dtype=dtype)
            cfg = BabbleConfig()
            babbler = Babbler(finger, cfg.batch, step_rad=cfg.step_rad, generator=gen)
            kwargs = {"ridge": cfg.ridge} if learner_name == "lstsq" else {}
            learner = make_learner(learner_name, net, **kwargs)

            def run(babbler=babbler, learner=learner):
                for _ in range(args.cycles):
                    learner.step(*babbler.cycle())

            seconds, _ = timed(run, device, repeats=1, warmup=0)
            rows.append({"learner": learner_name, "context": "shared" if shared else "per-(i,j)",
                         "batch": cfg.batch, "movements": args.cycles * cfg.batch,
                         "movements_per_s": args.cycles * cfg.batch / seconds})
    return rows


def babbling_section(ctx: Context) -> Section:
    rows = babbling_throughput(ctx.args, ctx.device, ctx.dtype)
    return Section({"babbling": rows}, [Table("Babbling throughput (cycles + learner updates, no evaluation)", rows, [
        ("learner", "learner", ""), ("context", "context", ""), ("batch", "batch", "d"),
        ("movements_per_s", "movements/s", ",.0f")])])


def _threshold_points(curve: list[dict], thr: float) -> tuple[dict | None, dict | None]:
    """The first evaluation at or below ``thr`` mm, and the first from which every later one stays there.

    Early least-squares solutions can dip below a threshold and bounce back (one badly served target), so
    the table reports when the error *stays* below; the JSON also has the first dip (``first_mov_*``).
    """
    first = next((p for p in curve if p["err"] <= thr), None)
    stays = None
    for p in reversed(curve):
        if p["err"] > thr:
            break
        stays = p
    return first, stays


def timed_run(trainer: Trainer, err_of: Callable[[dict], float]) -> tuple[list[dict], float, float]:
    """Run ``trainer``; (one curve point per evaluation, wall seconds, of them seconds in evaluations).

    Timed with the trainer's own callbacks: ``Trainer.run`` evaluates at the start and right after the update
    that reaches a scheduled point, one point at a time or a block of them at the block's last point
    (``BabbleConfig.eval_batch``), so the evaluations are the time from the last ``on_step`` (or the start) to the
    ``on_eval`` calls that follow it. A point is {movements, err: ``err_of(record)``, babble_s, wall_s}: the
    seconds babbling and the wall seconds when training reached it (the evaluations before it included, its own
    not; the start's point is 0).
    """
    curve: list[dict] = []
    t_start = time.perf_counter()
    clock = {"last": t_start, "eval_s": 0.0}
    reached = {}  # movements → (wall seconds, evaluation seconds so far) at the update that reached them

    def on_step(movements, loss):
        now = time.perf_counter()
        clock["last"] = now
        reached[movements] = (now - t_start, clock["eval_s"])

    def on_eval(rec):
        now = time.perf_counter()
        clock["eval_s"] += now - clock["last"]
        clock["last"] = now
        wall, evals = reached.get(rec["movements"], (0.0, 0.0))
        curve.append({"movements": rec["movements"], "err": err_of(rec), "babble_s": wall - evals, "wall_s": wall})

    trainer.run(on_eval=on_eval, on_step=on_step)
    return curve, time.perf_counter() - t_start, clock["eval_s"]


def training_runs(args, device, dtype) -> tuple[list[dict], Trainer]:
    """Train each learner (and lstsq per-(i, j)); the first run is the default config."""
    rows, default_trainer = [], None
    # sgd runs in the paper's one-movement-at-a-time regime (batch 1): with 100 updates it cannot learn.
    variants = [("lstsq", True, 100), ("lstsq", False, 100), ("adam", True, 100), ("sgd", True, 1)]
    for learner_name, shared, batch in variants:
        cfg = BabbleConfig(movements=args.movements, eval_points=args.eval_points, learner=learner_name,
                           batch=batch, shared_context=shared, seed=args.seed, device=str(device),
                           dtype="float64" if dtype == torch.float64 else "float32")
        trainer = Trainer(cfg)
        trainer.set_solver_threads(solver_threads(args.solver_threads))
        curve, wall, eval_s = timed_run(trainer, lambda rec: float(rec["reach_error_mm"].mean()))
        row = {"learner": learner_name, "context": "shared" if shared else "per-(i,j)", "batch": batch,
               "movements": cfg.movements, "wall_s": wall, "eval_s": eval_s,
               "final_mm": float(trainer.history[-1]["reach_error_mm"].mean()),
               "inverse_error": trainer.history[-1]["inverse_error"]}
        for thr in THRESHOLDS_MM:
            first, stays = _threshold_points(curve, thr)
            row[f"first_mov_{thr}"] = first["movements"] if first else None
            row[f"mov_{thr}"] = stays["movements"] if stays else None
            row[f"babble_s_{thr}"] = stays["babble_s"] if stays else None
            row[f"wall_s_{thr}"] = stays["wall_s"] if stays else None
        rows.append(row)
        if default_trainer is None:
            default_trainer = trainer
    return rows, default_trainer


def training_section(ctx: Context) -> Section:
    args = ctx.args
    rows, ctx.trainer = training_runs(args, ctx.device, ctx.dtype)
    ctx.training_rows = rows
    cols = [("learner", "learner", ""), ("context", "context", ""), ("batch", "batch", "d")]
    for thr in THRESHOLDS_MM:
        cols += [(f"first_mov_{thr}", f"first≤{thr}", "d"), (f"mov_{thr}", f"stays≤{thr}", "d"),
                 (f"wall_s_{thr}", f"s→stays≤{thr}", ".1f")]
    cols += [("wall_s", "total s", ".1f"), ("eval_s", "of it eval s", ".1f"), ("final_mm", "final mm", ".4f"),
             ("inverse_error", "‖JG−I‖", ".3f")]
    title = (f"Training to a mean reach error (mm) on the 18 targets ({args.movements} movements, "
             f"{args.eval_points} evaluations; movements when the error first dips below and from when it "
             "stays below; s = wall seconds when training reached it, earlier evaluations included)")
    return Section({"training": rows}, [Table(title, rows, cols)])


# ------------------------------------------------------------------------------------------------------------
def ik_targets(finger: Finger, q0: torch.Tensor, n: int, seed: int) -> torch.Tensor:
    """(n, 3) reachable targets: FK of postures drawn uniformly within ±0.3 rad of q0, clamped to the limits."""
    gen = torch.Generator().manual_seed(seed)
    u = torch.rand(n, finger.n_joints, generator=gen, dtype=torch.float64).to(q0)
    return finger.fk(finger.clamp(q0 + (2.0 * u - 1.0) * NEAR_START_RAD))


def pk_ik_solver(finger: Finger, q0: torch.Tensor, restarts: int, seed: int):
    """pytorch_kinematics' PseudoInverseIK, position only, from q0 (restarts = 1) or random restarts."""
    import pytorch_kinematics as pk

    common = {"orientation_weight": 0.0, "pos_tolerance": 1e-6, "rot_tolerance": math.inf,
              "max_iterations": 50, "early_stopping_any_converged": True, "early_stopping_no_improvement": None}
    if restarts == 1:
        solver = pk.PseudoInverseIK(finger._chain, retry_configs=q0[None], **common)
    else:
        torch.manual_seed(seed)
        limits = torch.stack([finger.lower, finger.upper], dim=-1)
        solver = pk.PseudoInverseIK(finger._chain, num_retries=restarts, joint_limits=limits, **common)
        solver.initial_config = solver.initial_config.to(q0)

    def solve(targets):
        sol = solver.solve(pk.Transform3d(pos=targets, dtype=targets.dtype, device=targets.device))
        q = sol.solutions  # (M, R, n)
        err = (finger.fk(q) - targets[:, None]).norm(dim=-1)  # (M, R)
        return q.gather(1, err.argmin(1)[:, None, None].expand(-1, 1, q.shape[-1]))[:, 0]

    return solve


def ik_methods(finger: Finger, net: DirectNet, q0: torch.Tensor, seed: int) -> list[tuple[str, object, bool]]:
    """(name, targets → q, fast?) for every IK method compared."""
    default = DirectIK(finger, net)  # the defaults users get
    solve = DirectIK(finger, net, mode="solve", solve_steps=12, polish_steps=0)
    hybrid = DirectIK(finger, net, mode="solve", solve_steps=8, polish_steps=1)
    movement = DirectIK(finger, net, mode="movement")
    pinv, dls = PinvController(finger), DLSController(finger)
    return [
        (f"DirectIK defaults ({default.solve_steps} DIRECT + {default.polish_steps} GN)", default, True),
        ("DirectIK solve (12 DIRECT steps)", solve, True),
        ("DirectIK solve hybrid (8 DIRECT + 1 GN)", hybrid, True),
        ("DirectIK movement (GO-gated)", movement, False),
        ("pinv reaching loop", lambda t: reach(finger, pinv, t, q0, submovements=0).final_q, False),
        ("DLS reaching loop", lambda t: reach(finger, dls, t, q0, submovements=0).final_q, False),
        ("pk PseudoInverseIK, 1 start (q0)", pk_ik_solver(finger, q0, 1, seed), False),
        ("pk PseudoInverseIK, 10 restarts", pk_ik_solver(finger, q0, 10, seed), False),
    ]


@torch.no_grad()
def ik_bench(args, finger: Finger, net: DirectNet, device) -> list[dict]:
    q0 = protocol.start_posture(dtype=finger.lower.dtype, device=device)
    targets = ik_targets(finger, q0, args.goals, args.seed)
    rows = []
    for name, method, fast in ik_methods(finger, net, q0, args.seed):
        repeats = args.repeats if fast else 1
        seconds, q = timed(lambda method=method: method(targets), device, repeats=repeats, warmup=1 if fast else 0)
        err_mm = (finger.fk(q) - targets).norm(dim=-1) * 1000.0
        mem = None if args.no_memory else peak_bytes(lambda method=method: method(targets), device)
        rows.append({"method": name, "goals": args.goals, "seconds": seconds, "goals_per_s": args.goals / seconds,
                     "within_0.01mm": float((err_mm <= 0.01).double().mean()),
                     "within_0.1mm": float((err_mm <= 0.1).double().mean()),
                     "mean_error_mm": float(err_mm.mean()), "max_error_mm": float(err_mm.max()),
                     "peak_mib": None if mem is None else mem / 2**20})
    ref = next(r for r in rows if r["method"].endswith("10 restarts"))
    for r in rows:
        r["speedup_vs_pk10"] = r["goals_per_s"] / ref["goals_per_s"]
    return rows


def gradient_bench(args, finger: Finger, net: DirectNet, device) -> list[dict]:
    """Unrolled against implicit gradients of DirectIK (solve and movement mode)."""
    q0 = protocol.start_posture(dtype=finger.lower.dtype, device=device)
    targets = ik_targets(finger, q0, args.grad_batch, args.seed + 1)
    eye = torch.eye(3, dtype=targets.dtype, device=device)
    rows = []
    for mode in ("solve", "movement"):
        for gradient in ("unrolled", "implicit"):
            layer = DirectIK(finger, net, mode=mode, gradient=gradient)

            def jac(layer=layer):
                x = targets.clone().requires_grad_(True)
                q = layer(x)
                cols = [torch.autograd.grad(q[:, i].sum(), x, retain_graph=i < q.shape[1] - 1)[0]
                        for i in range(q.shape[1])]
                return q.detach(), torch.stack(cols, 1)  # (B, n), (B, n, 3): items are independent

            seconds, (q, dqdx) = timed(jac, device, repeats=1)
            mem = None if args.no_memory else peak_bytes(jac, device)
            fingertip_jac = finger.jacobian(q)
            inv_err = (fingertip_jac @ dqdx - eye).norm(dim=(-2, -1))
            # differences of the function the gradient is of: with autograd on, every step runs (no early exit)
            eps = 1e-6 if targets.dtype == torch.float64 else 1e-3
            fd = torch.stack([(layer(targets + eps * e) - layer(targets - eps * e)).detach() / (2 * eps)
                              for e in eye], -1)
            fd_err = (dqdx - fd).norm(dim=(-2, -1)) / fd.norm(dim=(-2, -1)).clamp_min(1e-30)
            out = layer(targets)
            grads = torch.autograd.grad(out.square().sum(), list(net.parameters()), allow_unused=True)
            rows.append({"mode": mode, "gradient": gradient, "batch": args.grad_batch,
                         "fwd_bwd_ms": seconds * 1e3, "peak_mib": None if mem is None else mem / 2**20,
                         "JdqdX_minus_I_median": float(inv_err.median()),
                         "fd_rel_err_median": float(fd_err.median()), "fd_rel_err_max": float(fd_err.max()),
                         "param_grad_norm": float(sum(g.norm() ** 2 for g in grads if g is not None) ** 0.5)})
    return rows


@torch.no_grad()
def hot_path_bench(finger: Finger, net: DirectNet, device) -> list[dict]:
    """Before/after timings of the two fast paths the profile called for."""
    reference = Finger(fast=False, device=device, dtype=finger.lower.dtype)
    rows = []
    for batch in (18, 4096):
        gen = torch.Generator().manual_seed(batch)
        u = torch.rand(batch, finger.n_joints, generator=gen, dtype=torch.float64).to(finger.lower)
        q = finger.lower + u * (finger.upper - finger.lower)
        pairs = [("fk", lambda q=q: reference.fk(q), lambda q=q: finger.fk(q)),
                 ("jacobian", lambda q=q: reference.jacobian(q), lambda q=q: finger.jacobian(q)),
                 ("G(q)", lambda q=q: net._g_direct(q), lambda q=q: net(q))]
        for name, before, after in pairs:
            reps = 50 if batch <= 64 else 10
            t_before, _ = timed(before, device, repeats=reps, warmup=2)
            t_after, _ = timed(after, device, repeats=reps, warmup=2)
            rows.append({"op": name, "batch": batch, "before_ms": t_before * 1e3, "after_ms": t_after * 1e3,
                         "speedup": t_before / t_after})
    return rows


def ik_section(ctx: Context) -> Section:
    args = ctx.args
    finger, net = ctx.finger_and_net()
    rows = ik_bench(args, finger, net, ctx.device)
    title = f"IK on {args.goals} reachable targets within ±{NEAR_START_RAD} rad of q0 ({args.device}, {args.dtype})"
    return Section({"ik": rows}, [Table(title, rows, [
        ("method", "method", ""), ("goals_per_s", "goals/s", ",.0f"), ("speedup_vs_pk10", "× pk-10", ".1f"),
        ("within_0.01mm", "≤0.01 mm", ".2%"), ("within_0.1mm", "≤0.1 mm", ".2%"),
        ("mean_error_mm", "mean mm", ".2e"), ("peak_mib", "peak MiB", ".1f")])])


def gradients_section(ctx: Context) -> Section:
    finger, net = ctx.finger_and_net()
    rows = gradient_bench(ctx.args, finger, net, ctx.device)
    title = f"DirectIK gradients, ∂q/∂x of {ctx.args.grad_batch} targets (3 backward passes)"
    return Section({"gradients": rows}, [Table(title, rows, [
        ("mode", "mode", ""), ("gradient", "gradient", ""), ("fwd_bwd_ms", "fwd+bwd ms", ".1f"),
        ("peak_mib", "peak MiB", ".1f"), ("JdqdX_minus_I_median", "med ‖J∂q/∂x−I‖", ".1e"),
        ("fd_rel_err_median", "med rel err vs FD", ".1e"), ("param_grad_norm", "‖∂L/∂params‖", ".2e")])])


def hot_paths_section(ctx: Context) -> Section:
    finger, net = ctx.finger_and_net()
    rows = hot_path_bench(finger, net, ctx.device)
    title = "Hot paths before (pk FK, equation (3) as written) and after (PoE FK, factored DirectNet.forward)"
    return Section({"hot_paths": rows}, [Table(title, rows, [
        ("op", "op", ""), ("batch", "batch", "d"), ("before_ms", "before ms", ".3f"),
        ("after_ms", "after ms", ".3f"), ("speedup", "speedup", ".1f")])])


# ------------------------------------------------------------------------------------------------------------
def hand_training(args, device, dtype):
    """The default training run on a hand: wall time, per-finger phases, when every finger stays below a threshold."""
    from cortex_ik.training import phase_summary

    tips = None if args.hand_tips is None else tuple(t.strip() for t in args.hand_tips.split(","))
    cfg = BabbleConfig(urdf=str(args.hand), tips=tips, movements=args.movements, eval_points=args.eval_points,
                       seed=args.seed, device=str(device), dtype="float64" if dtype == torch.float64 else "float32")
    trainer = Trainer(cfg)
    trainer.set_solver_threads(solver_threads(args.solver_threads))
    # the worst finger's mean over its targets
    curve, wall, _ = timed_run(trainer, lambda rec: float(rec["reach_error_mm"].mean(0).max()))
    summary = trainer.summary()
    fingers = []
    for tip, row in summary["fingers"].items():
        fingers.append({"tip": tip, "dof": len(row["joints"]), "late_mean_mm": row["phases"]["late"]["mean_mm"],
                        "late_sd_mm": row["phases"]["late"]["sd_mm"],
                        "open_loop_mm": row["final"]["open_loop_error_mm_mean"],
                        "inverse_error": row["final"]["inverse_error"], "reached": row["final"]["reached"],
                        "targets": row["final"]["targets"]})
    out = {"urdf": str(args.hand), "tips": trainer.hand.tips, "movements": cfg.movements, "wall_s": wall,
           "late": phase_summary(trainer.history, cfg.movements)["late"], "fingers": fingers}
    for thr in THRESHOLDS_MM:
        _, stays = _threshold_points(curve, thr)
        out[f"mov_{thr}"] = stays["movements"] if stays else None
        out[f"wall_s_{thr}"] = stays["wall_s"] if stays else None
    return out, trainer


def hand_frames(hand, q0: torch.Tensor, n: int, seed: int) -> torch.Tensor:
    """(n, F, 3) reachable whole-hand frames: every fingertip the FK of a posture within ±0.3 rad of q0 (F, W)."""
    gen = torch.Generator().manual_seed(seed)
    u = torch.rand(n, *q0.shape, generator=gen, dtype=torch.float64).to(q0)
    return hand.fk(hand.clamp(q0 + (2.0 * u - 1.0) * NEAR_START_RAD * hand.joint_mask))


def dex_retargeting_rows(hand, q0: torch.Tensor, frames: torch.Tensor) -> tuple[list[dict], str | None]:
    """dex-retargeting's PositionOptimizer, one frame at a time (rows), or a note why it was skipped."""
    try:
        import numpy as np
        from dex_retargeting.optimizer import PositionOptimizer
        from dex_retargeting.robot_wrapper import RobotWrapper
    except ImportError as exc:
        return [], f"dex-retargeting is not installed (pip install -e \".[bench]\"): {exc}"
    from cortex_ik.kinematics import RobotModel

    if RobotModel(hand.urdf_path).root != hand.base:
        return [], f"dex-retargeting works in the URDF root's frame; the hand's base is {hand.base!r}"
    robot = RobotWrapper(str(hand.urdf_path))
    missing = [j for j in hand.joint_names if j not in robot.dof_joint_names]
    if missing:
        return [], f"dex-retargeting's model lacks joints {missing}"
    lo_hi = None
    rows = []
    start = hand.pack(q0).cpu().numpy()
    for label, norm_delta, ftol in (("defaults", 4e-3, None), ("norm_delta=0, ftol 1e-9", 0.0, 1e-9)):
        opt = PositionOptimizer(robot, list(hand.joint_names), list(hand.tips), np.arange(hand.n_fingers),
                                norm_delta=norm_delta)
        lo_hi = robot.joint_limits[opt.idx_pin2target]
        opt.set_joint_limit(lo_hi)
        if ftol is not None:
            opt.opt.set_ftol_abs(ftol)
        lo, hi = lo_hi[:, 0], lo_hi[:, 1]
        for warm in (False, True):
            last = np.clip(start, lo, hi).astype(np.float32)
            sols = []
            t0 = time.perf_counter()
            for frame in frames.cpu().numpy():
                q = opt.retarget(ref_value=frame, fixed_qpos=np.array([]), last_qpos=np.clip(last, lo, hi))
                sols.append(q)
                if warm:
                    last = q
            seconds = time.perf_counter() - t0
            q = torch.tensor(np.stack(sols), dtype=torch.float64)
            err = (hand.fk(hand.unpack(q.to(q0))) - frames).norm(dim=-1) * 1000.0
            rows.append({"method": f"dex-retargeting PositionOptimizer, {label}, {'warm' if warm else 'cold'}",
                         "frames": frames.shape[0], "seconds": seconds, "frames_per_s": frames.shape[0] / seconds,
                         **_error_stats(err)})
    return rows, None


@torch.no_grad()
def hand_ik_bench(args, hand, net, q0: torch.Tensor, device) -> dict:
    """Whole-hand frames/s and accuracy: DirectIK against PseudoInverseIK and dex-retargeting (section 6)."""
    frames = hand_frames(hand, q0, args.hand_frames, args.seed + 2)
    start = hand.pack(q0)
    few = frames[: args.dex_frames]  # the slow, one-frame-at-a-time methods get the first frames
    default = DirectIK(hand, net, q0=start)  # the defaults users get
    layers = [(f"DirectIK defaults ({default.solve_steps} DIRECT + {default.polish_steps} GN)", default, frames,
               args.repeats),
              ("DirectIK hybrid (4 DIRECT + 2 GN)", DirectIK(hand, net, q0=start, solve_steps=4, polish_steps=2),
               frames, args.repeats),
              ("DirectIK hybrid (4 DIRECT + 2 GN), float32",
               DirectIK(hand, net, q0=start, solve_steps=4, polish_steps=2, dtype=torch.float32),
               frames.float(), args.repeats),
              ("DirectIK hybrid (8 DIRECT + 1 GN)", DirectIK(hand, net, q0=start, solve_steps=8, polish_steps=1),
               frames, args.repeats),
              ("DirectIK solve (12 DIRECT steps)", DirectIK(hand, net, q0=start, solve_steps=12, polish_steps=0),
               frames, args.repeats),
              ("DirectIK movement (GO-gated)", DirectIK(hand, net, q0=start, mode="movement"), few, 1)]
    rows = []
    together = timed_together({name: (lambda layer=layer, batch=batch: layer(batch))
                               for name, layer, batch, repeats in layers if repeats > 1}, device, args.repeats)
    for name, layer, batch, repeats in layers:
        seconds, q = together[name] if name in together else timed(lambda layer=layer, batch=batch: layer(batch),
                                                                   device, repeats=repeats)
        err = (hand.fk(hand.unpack(q.to(frames))) - batch.to(frames)).norm(dim=-1) * 1000.0
        rows.append({"method": name, "frames": batch.shape[0], "seconds": seconds,
                     "frames_per_s": batch.shape[0] / seconds, **_error_stats(err)})
    # pytorch_kinematics: one chain and one end effector per solve, so one solve per finger; times added
    total, errs = 0.0, []
    for f, finger in enumerate(hand.fingers):
        solver = pk_ik_solver(finger, q0[f, : finger.n_joints], 10, args.seed)
        seconds, q = timed(lambda solver=solver, f=f: solver(frames[:, f]), device, repeats=1)
        total += seconds
        errs.append((finger.fk(q) - frames[:, f]).norm(dim=-1) * 1000.0)
    rows.append({"method": PK_HAND_ROW, "frames": frames.shape[0],
                 "seconds": total, "frames_per_s": frames.shape[0] / total, **_error_stats(torch.stack(errs, -1))})
    with torch.enable_grad():  # dex-retargeting differentiates its own loss with torch
        dex_rows, note = dex_retargeting_rows(hand, q0, few)
    rows += dex_rows
    pk_rate = next(r for r in rows if r["method"] == PK_HAND_ROW)["frames_per_s"]
    dex_rates = [r["frames_per_s"] for r in dex_rows if "defaults" in r["method"]]
    for r in rows:
        r["x_pk10"] = r["frames_per_s"] / pk_rate
        r["x_dex_best"] = r["frames_per_s"] / max(dex_rates) if dex_rates else None
    return {"rows": rows, "dex_note": note}


def hand_section(ctx: Context) -> Section:
    args = ctx.args
    ht, trainer = hand_training(args, ctx.device, ctx.dtype)
    ctx.hand_trainer = trainer
    one = next((r for r in ctx.training_rows if r["learner"] == "lstsq" and r["context"] == "shared"), None)
    ht["one_finger_wall_s"] = one["wall_s"] if one else None
    ht["wall_ratio"] = ht["wall_s"] / one["wall_s"] if one else None
    hik = hand_ik_bench(args, trainer.hand, trainer.net, trainer.q0, ctx.device)
    training_title = (
        f"Hand training, {ht['movements']} movements, {args.eval_points} evaluations: total {ht['wall_s']:.1f} s"
        + (f", {ht['wall_ratio']:.2f}× the one-finger default run's {one['wall_s']:.1f} s" if one else "")
        + "; every finger stays ≤ 0.01 mm from movement "
        + (f"{ht['mov_0.01']} ({ht['wall_s_0.01']:.1f} s)" if ht["mov_0.01"] else "— (never)"))
    ik_title = (f"Whole-hand IK on {args.hand_frames} reachable frames ({len(trainer.hand.tips)} fingertips each; "
                f"dex-retargeting on the first {min(args.dex_frames, args.hand_frames)})")
    tables = [
        Table(training_title, ht["fingers"], [
            ("tip", "finger", ""), ("dof", "DOF", "d"), ("late_mean_mm", "late mean mm", ".4f"),
            ("late_sd_mm", "late SD mm", ".4f"), ("open_loop_mm", "open loop mm", ".3f"),
            ("inverse_error", "‖JG−I‖", ".3f"), ("reached", "reached", "d")]),
        Table(ik_title, hik["rows"], [
            ("method", "method", ""), ("frames_per_s", "frames/s", ",.0f"), ("x_pk10", "× pk-10", ".1f"),
            ("x_dex_best", "× dex", ".1f"), ("within_0.01mm", "≤0.01 mm", ".2%"), ("within_0.1mm", "≤0.1 mm", ".2%"),
            ("median_error_mm", "median mm", ".1e"), ("p99_error_mm", "p99 mm", ".1e"),
            ("max_error_mm", "max mm", ".2e")]),
    ]
    return Section({"hand_training": ht, "hand_ik": hik}, tables, [hik["dex_note"]] if hik["dex_note"] else [])


# ------------------------------------------------------------------------------------------------------------
def stream_frames(hand, start: torch.Tensor, n: int, seed: int) -> torch.Tensor:
    """(n, F, 3) a smooth path of whole-hand frames, drawn as ``eval/layer_check.py``'s ``stream`` draws them.

    The fingertips of postures interpolated linearly between 8 postures drawn within ±0.3 rad of ``start``
    ((n_joints,) rad, ``hand.joint_names`` order) and clamped to the limits; base frame, metres.
    """
    gen = torch.Generator().manual_seed(seed + 1)
    padded = hand.unpack(start)  # (F, W)
    u = torch.rand(8, *padded.shape, generator=gen, dtype=padded.dtype)
    keys = hand.clamp(padded + (2 * u - 1) * NEAR_START_RAD)  # (8, F, W)
    s = torch.linspace(0, 7, n, dtype=padded.dtype)
    i = s.floor().long().clamp(max=6)
    w = (s - i)[:, None, None]
    return hand.fk((keys[i] * (1 - w) + keys[i + 1] * w) * hand.joint_mask)  # (n, F, 3)


@torch.no_grad()
def directik_stream(layer: DirectIK, frames: list[torch.Tensor]) -> torch.Tensor:
    """(n, n_joints) one call per (1, F, 3) frame, each warm-started from the last answer (``q0=``)."""
    q = layer.q0
    out = []
    for frame in frames:
        q = layer(frame, q0=q)[0]
        out.append(q)
    return torch.stack(out)


def mjcf_of(mujoco, hand, start: torch.Tensor, path: Path):
    """``(model, None)`` when the MJCF at ``path`` is ``hand``'s robot, else ``(None, why not)``.

    The same joints (by name, and nothing else that moves), a site per tip, the base as a body, the same joint
    ranges, and at ``start`` the tip sites at the URDF's FK in the base body's frame (to 1e-9 m).
    """
    import numpy as np

    model = mujoco.MjModel.from_xml_path(str(path))
    joints = {model.joint(j).name for j in range(model.njnt)}
    sites = {model.site(s).name for s in range(model.nsite)}
    bodies = {model.body(b).name for b in range(model.nbody)}
    if joints != set(hand.joint_names) or not set(hand.tips) <= sites or hand.base not in bodies:
        return None, (f"{path.name} does not model this hand (its joints, tip sites {', '.join(hand.tips)} and base "
                      f"body {hand.base!r})")
    ranges = np.stack([model.jnt_range[model.joint(name).id] for name in hand.joint_names])  # (n, 2)
    limits = torch.stack([hand.pack(hand.lower), hand.pack(hand.upper)], -1).double().cpu().numpy()
    data = mujoco.MjData(model)
    data.qpos[[model.jnt_qposadr[model.joint(name).id] for name in hand.joint_names]] = start.double().cpu().numpy()
    mujoco.mj_kinematics(model, data)
    base = model.body(hand.base).id
    rot, origin = data.xmat[base].reshape(3, 3), data.xpos[base]
    tips = (data.site_xpos[[model.site(t).id for t in hand.tips]] - origin) @ rot  # (F, 3) rotᵀ(x − origin)
    expected = hand.fk(hand.unpack(start)).double().cpu().numpy()
    if np.abs(ranges - limits).max() > 1e-9 or np.abs(tips - expected).max() > 1e-9:
        return None, f"{path.name}'s joint ranges or tip sites differ from the URDF hand's"
    return model, None


class MinkStream:
    """mink's differential IK on an MJCF of the hand, one frame at a time, each warm-started from the last answer.

    One position-only ``FrameTask`` per tip site (position cost 1, orientation cost 0) and mink's default
    ``ConfigurationLimit`` (built once); per frame ``solve_ik(…, solver="daqp", damping=MINK_DAMPING)`` and
    ``integrate_inplace`` until every tip is within :data:`MINK_TOL_M` of its target, at most
    :data:`MINK_MAX_ITERATIONS` times.

    Args:
        mink: the imported module.
        model: the hand's ``MjModel`` (see :func:`mjcf_of`).
        hand: the URDF hand: its joint names map MuJoCo's qpos to its joint order, its tips name the sites.
        start: (n_joints,) start posture, rad, ``hand.joint_names`` order.
    """

    def __init__(self, mink, model, hand, start: torch.Tensor):
        import mujoco
        import numpy as np

        self.mink = mink
        self.qpos_of = np.array([model.jnt_qposadr[model.joint(name).id] for name in hand.joint_names])  # (n,)
        self.start = np.array(model.qpos0)
        self.start[self.qpos_of] = start.double().cpu().numpy()
        self.sites = np.array([model.site(t).id for t in hand.tips])
        self.configuration = mink.Configuration(model)
        self.tasks = [mink.FrameTask(t, "site", position_cost=1.0, orientation_cost=0.0) for t in hand.tips]
        self.limits = [mink.ConfigurationLimit(model)]
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        base = model.body(hand.base).id  # fixed in the world: no joint of the model lies above it
        self.rot, self.origin = data.xmat[base].reshape(3, 3).copy(), data.xpos[base].copy()

    def to_world(self, frames: torch.Tensor):
        """(n, F, 3) base-frame targets → the same in MuJoCo's world frame (numpy)."""
        return frames.double().cpu().numpy() @ self.rot.T + self.origin

    def __call__(self, frames_world):
        """Solve every frame in turn from the start posture: ((n, n_joints) angles in the hand's joint order,
        (n,) iterations each)."""
        import numpy as np

        mink, configuration = self.mink, self.configuration
        configuration.update(self.start)
        answers, iterations = [], []
        for frame in frames_world:  # (F, 3)
            for task, x in zip(self.tasks, frame, strict=True):
                task.set_target(mink.SE3.from_translation(x))
            k = 0
            while k < MINK_MAX_ITERATIONS:
                if np.linalg.norm(configuration.data.site_xpos[self.sites] - frame, axis=-1).max() <= MINK_TOL_M:
                    break
                v = mink.solve_ik(configuration, self.tasks, MINK_DT, solver="daqp", damping=MINK_DAMPING,
                                  limits=self.limits)
                configuration.integrate_inplace(v, MINK_DT)
                k += 1
            answers.append(configuration.q[self.qpos_of].copy())
            iterations.append(k)
        return np.stack(answers), np.array(iterations)


def stream_bench(layer: DirectIK, n: int, seed: int, repeats: int, mjcf: Path = SHADOW_HAND_MJCF) -> dict:
    """Streaming rows, DirectIK at the layer's settings and mink on ``mjcf`` (see the module docstring, 7)."""
    hand = layer.hand
    target = stream_frames(hand, layer.q0, n, seed)  # (n, F, 3)
    rows = []

    def row(method: str, seconds: float, q: torch.Tensor, **extra) -> dict:
        err = (hand.fk(hand.unpack(q.to(target))) - target).norm(dim=-1) * 1000.0  # (n, F), URDF FK
        return {"method": method, "frames": n, "seconds": seconds, "frames_per_s": n / seconds, **extra,
                **_error_stats(err)}

    frames = [target[k:k + 1].clone() for k in range(n)]  # (1, F, 3) each, as a stream delivers them

    def directik_at(tol: float):
        def run():
            saved, layer.tol = layer.tol, tol
            try:
                return directik_stream(layer, frames)
            finally:
                layer.tol = saved
        return run

    default_name = f"DirectIK defaults ({layer.solve_steps} DIRECT + {layer.polish_steps} GN, tol {layer.tol:g} m)"
    mink_name = f"mink solve_ik (daqp), to {MINK_TOL_M:g} m or {MINK_MAX_ITERATIONS} iterations"
    fns = {default_name: directik_at(layer.tol),  # the same layer stopped as mink is: once every tip is within it
           f"DirectIK, tol {MINK_TOL_M:g} m (mink's stopping rule)": directik_at(MINK_TOL_M)}
    note = None
    try:
        import mink
        import mujoco
        import qpsolvers
    except ImportError as exc:
        note = f"mink is not installed (pip install -e \".[bench]\"): {exc}"
    else:
        model, note = mjcf_of(mujoco, hand, layer.q0, mjcf)
        if model is not None and "daqp" not in qpsolvers.available_solvers:
            model, note = None, "mink's QP solver daqp is not installed (pip install -e \".[bench]\")"
        if model is not None:
            solver = MinkStream(mink, model, hand, layer.q0)
            world = solver.to_world(target)
            fns[mink_name] = lambda: solver(world)
    timed_rows = timed_together(fns, layer.q0.device, repeats)  # the three side by side, in turn
    for name, (seconds, out) in timed_rows.items():
        if name == mink_name:
            q, iterations = out
            rows.append(row(name, seconds, torch.from_numpy(q), iterations_per_frame=float(iterations.mean()),
                            max_iterations=int(iterations.max())))
        else:
            rows.append(row(name, seconds, out, iterations_per_frame=None, max_iterations=None))
    for r in rows:
        r["x_directik"] = r["frames_per_s"] / rows[0]["frames_per_s"]
    return {"frames": n, "rows": rows, "mink_note": note}


def stream_section(ctx: Context) -> Section:
    args = ctx.args
    with tempfile.TemporaryDirectory() as tmp:
        if args.hand_checkpoint is not None:
            path = args.hand_checkpoint
        elif ctx.hand_trainer is not None:
            path = Path(tmp) / "checkpoint.pt"  # the layer comes from a checkpoint either way
            save_checkpoint(path, ctx.hand_trainer)
        else:
            return Section({}, notes=["the streaming section needs --hand-checkpoint or the hand section; skipped"])
        layer = DirectIK.from_checkpoint(path)  # the defaults users get
    if layer.hand is None:
        raise ValueError(f"--hand-checkpoint: {str(path)!r} holds no hand layer")
    out = {"checkpoint": str(args.hand_checkpoint) if args.hand_checkpoint else "section 6's hand",
           **stream_bench(layer, args.stream_frames, args.seed, args.repeats)}
    title = (f"Streaming, B = 1: {out['frames']} frames of a smooth path, each solve warm-started from the last "
             f"answer ({out['checkpoint']}; cpu, {str(layer.q0.dtype).removeprefix('torch.')}; median of "
             f"{args.repeats} passes; errors by the URDF FK)")
    table = Table(title, out["rows"], [
        ("method", "method", ""), ("frames_per_s", "frames/s", ",.0f"), ("x_directik", "× DirectIK", ".2f"),
        ("iterations_per_frame", "iterations/frame", ".2f"), ("max_iterations", "max", "d"),
        ("within_0.01mm", "≤0.01 mm", ".2%"), ("within_0.1mm", "≤0.1 mm", ".2%"),
        ("median_error_mm", "median mm", ".1e"), ("max_error_mm", "max mm", ".2e")])
    return Section({"stream": out}, [table], [out["mink_note"]] if out["mink_note"] else [])


# ------------------------------------------------------------------------------------------------------------
SECTIONS: dict[str, Callable[[Context], Section]] = {
    "babbling": babbling_section, "training": training_section, "ik": ik_section, "gradients": gradients_section,
    "hot_paths": hot_paths_section, "hand": hand_section, "stream": stream_section}


def selected_sections(args: argparse.Namespace) -> list[str]:
    """``--sections`` less the ones ``--skip-training``, ``--no-hand`` and ``--no-stream`` drop, in run order."""
    dropped = {"babbling", "training"} if args.skip_training else set()
    dropped |= {"hand"} if args.no_hand else set()
    dropped |= {"stream"} if args.no_stream else set()
    return [name for name in SECTION_NAMES if name in args.sections and name not in dropped]


def context_of(args: argparse.Namespace) -> Context:
    """Check the arguments once; the sections' shared :class:`Context`."""
    for name in ("goals", "movements", "eval_points", "cycles", "repeats", "grad_batch", "hand_frames", "dex_frames",
                 "stream_frames"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')}: expected a positive integer, got {getattr(args, name)}")
    try:
        device = torch.device(args.device)
    except RuntimeError as exc:
        raise ValueError(f"--device: {args.device!r} is not a torch device") from exc
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"--device: {args.device!r} asked for, but CUDA is not available here")
    names = selected_sections(args)
    need_finger = [n for n in names if n in FINGER_SECTIONS]
    if need_finger and args.checkpoint is None and "training" not in names:
        flag = "--skip-training" if args.skip_training else "--sections"
        raise ValueError(f"{flag}: the sections {', '.join(need_finger)} need --checkpoint (or the training section)")
    return Context(args, device, torch.float64 if args.dtype == "float64" else torch.float32)


def main(argv=None) -> int:
    args = parse_args(argv)
    ctx = context_of(args)
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    names = selected_sections(args)
    result = {"device": str(ctx.device), "dtype": args.dtype, "threads": torch.get_num_threads(),
              "torch": torch.__version__, "goals": args.goals, "sections": names}
    if ctx.device.type == "cuda":
        result["gpu"] = torch.cuda.get_device_name(ctx.device)
    for name in names:
        section = SECTIONS[name](ctx)
        print_section(section)
        result.update(section.results)
    write_json(args.out, result)
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main, PROG))
