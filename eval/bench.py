"""Benchmark babbling, training and inverse kinematics: ``python eval/bench.py [--out bench.json]``.

One run prints a table per section and writes them all to a JSON file:

1. babbling throughput (movements/s) of each learner (lstsq, adam, sgd) with shared and per-(i, j) context
   fields (babbling cycles and learner updates only, no evaluation);
2. training: babbling movements, babbling seconds and wall seconds (evaluations included) until the mean
   closed-loop reach error on the 18 centre-out targets first reaches 0.4, 0.1 and 0.01 mm, and the whole
   default run's wall time;
3. inverse kinematics on the same ``--goals`` reachable targets near the start posture (FK of q0 + U(±0.3 rad),
   clamped): goals/s (median of ``--repeats``), share within 0.01 and 0.1 mm, mean error and peak memory, for
   DirectIK solve mode (pure DIRECT and the DIRECT + 1 Gauss–Newton hybrid), DirectIK movement mode, the
   pseudoinverse and DLS reaching loops, and pytorch_kinematics' ``PseudoInverseIK`` (position only) from q0
   and with 10 random restarts;
4. DirectIK gradients: backpropagation through the unrolled loop against the implicit gradient at the
   solution (time, memory, ‖J ∂q/∂x − I‖, agreement with finite differences, parameter-gradient norm);
5. the hot paths before and after the fast paths: pytorch_kinematics FK against the product-of-exponentials
   FK, and equation (3) as written against ``DirectNet.forward``'s factored form for large batches;
6. hands (``--hand URDF``, default ``robots/shadow_hand.urdf``; ``--no-hand`` skips it): the default training run
   of every finger beside the one-finger default run of section 2 (wall seconds, per-finger late-phase error,
   open-loop and inverse-model error, when every finger stays below each threshold), then IK on
   ``--hand-frames`` reachable whole-hand frames (each fingertip the FK of a posture within ±0.3 rad of the start):
   DirectIK (solve, hybrid, movement; all fingers in one call) against pytorch_kinematics' ``PseudoInverseIK``
   (10 restarts, one solve per finger chain, times added) and dex-retargeting's ``PositionOptimizer`` (one frame
   at a time, from the start posture and warm-started, at its defaults and with ``norm_delta=0, ftol 1e-9``;
   the first ``--dex-frames`` of them, which the movement mode also gets). dex-retargeting is an optional extra
   (``pip install -e ".[bench]"``): without it the bench says so and skips those rows.

Peak memory: ``torch.cuda.max_memory_allocated`` on a GPU; on the CPU the peak of the running sum of the
allocations torch.profiler records (tensor memory only, not the interpreter). Timings on a shared CPU are
noisy: compare ratios within one run.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout without installing

import torch  # noqa: E402

from cortex_ik import protocol  # noqa: E402
from cortex_ik.babbling import Babbler, make_learner  # noqa: E402
from cortex_ik.checkpoint import atomic_write_bytes, finger_and_net, load_checkpoint  # noqa: E402
from cortex_ik.direct import DirectNet  # noqa: E402
from cortex_ik.hand import SHADOW_HAND_URDF  # noqa: E402
from cortex_ik.ik import DirectIK  # noqa: E402
from cortex_ik.kinematics import Finger  # noqa: E402
from cortex_ik.reach import DLSController, PinvController, reach  # noqa: E402
from cortex_ik.training import BabbleConfig, Trainer  # noqa: E402

THRESHOLDS_MM = (0.4, 0.1, 0.01)
NEAR_START_RAD = 0.3


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("bench.json"), help="JSON file for the tables")
    p.add_argument("--device", default="cpu")
    p.add_argument("--dtype", choices=("float32", "float64"), default="float64")
    p.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's)")
    p.add_argument("--goals", type=int, default=4096, help="IK targets")
    p.add_argument("--movements", type=int, default=BabbleConfig.movements, help="babbling movements per training")
    p.add_argument("--eval-points", type=int, default=BabbleConfig.eval_points)
    p.add_argument("--cycles", type=int, default=20, help="babbling cycles per throughput measurement")
    p.add_argument("--repeats", type=int, default=3, help="timed repeats of each fast IK method")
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
    return p.parse_args(argv)


# ------------------------------------------------------------------------------------------------------------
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
        eval_s = [0.0]
        evaluate = trainer.evaluate

        def timed_evaluate(evaluate=evaluate, eval_s=eval_s):
            t0 = time.perf_counter()
            rec = evaluate()
            eval_s[0] += time.perf_counter() - t0
            return rec

        trainer.evaluate = timed_evaluate
        curve: list[dict] = []  # one point per evaluation
        t_start = time.perf_counter()

        def on_eval(rec, curve=curve, eval_s=eval_s, t_start=t_start):
            wall = time.perf_counter() - t_start
            curve.append({"movements": rec["movements"], "err": float(rec["reach_error_mm"].mean()),
                          "babble_s": wall - eval_s[0], "wall_s": wall})

        trainer.run(on_eval=on_eval)
        wall = time.perf_counter() - t_start
        row = {"learner": learner_name, "context": "shared" if shared else "per-(i,j)", "batch": batch,
               "movements": cfg.movements, "wall_s": wall, "eval_s": eval_s[0],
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
        ("pinv reaching loop", lambda t: reach(finger, pinv, t, q0).final_q, False),
        ("DLS reaching loop", lambda t: reach(finger, dls, t, q0).final_q, False),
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
            with torch.no_grad():
                eps = 1e-6 if targets.dtype == torch.float64 else 1e-3
                fd = torch.stack([(layer(targets + eps * e) - layer(targets - eps * e)) / (2 * eps) for e in eye], -1)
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


# ------------------------------------------------------------------------------------------------------------
def hand_training(args, device, dtype):
    """The default training run on a hand: wall time, per-finger phases, when every finger stays below a threshold."""
    from cortex_ik.training import phase_summary

    tips = None if args.hand_tips is None else tuple(t.strip() for t in args.hand_tips.split(","))
    cfg = BabbleConfig(urdf=str(args.hand), tips=tips, movements=args.movements, eval_points=args.eval_points,
                       seed=args.seed, device=str(device), dtype="float64" if dtype == torch.float64 else "float32")
    trainer = Trainer(cfg)
    curve: list[dict] = []
    t_start = time.perf_counter()

    def on_eval(rec):
        worst = float(rec["reach_error_mm"].mean(0).max())  # the worst finger's mean over its targets
        curve.append({"movements": rec["movements"], "err": worst, "wall_s": time.perf_counter() - t_start})

    trainer.run(on_eval=on_eval)
    wall = time.perf_counter() - t_start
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


def _error_stats(err_mm: torch.Tensor) -> dict:
    flat = err_mm.reshape(-1).double()
    return {"within_0.01mm": float((flat <= 0.01).double().mean()),
            "within_0.1mm": float((flat <= 0.1).double().mean()),
            "mean_error_mm": float(flat.mean()), "median_error_mm": float(flat.median()),
            "p99_error_mm": float(flat.quantile(0.99)), "max_error_mm": float(flat.max())}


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
    for name, layer, batch, repeats in layers:
        seconds, q = timed(lambda layer=layer, batch=batch: layer(batch), device, repeats=repeats,
                           warmup=1 if repeats > 1 else 0)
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
    rows.append({"method": "pk PseudoInverseIK, 10 restarts, one solve per finger", "frames": frames.shape[0],
                 "seconds": total, "frames_per_s": frames.shape[0] / total, **_error_stats(torch.stack(errs, -1))})
    with torch.enable_grad():  # dex-retargeting differentiates its own loss with torch
        dex_rows, note = dex_retargeting_rows(hand, q0, few)
    rows += dex_rows
    pk_rate = rows[len(layers)]["frames_per_s"]  # the row after the DirectIK ones
    dex_rates = [r["frames_per_s"] for r in dex_rows if "defaults" in r["method"]]
    for r in rows:
        r["x_pk10"] = r["frames_per_s"] / pk_rate
        r["x_dex_best"] = r["frames_per_s"] / max(dex_rates) if dex_rates else None
    return {"rows": rows, "dex_note": note}


# ------------------------------------------------------------------------------------------------------------
def main(argv=None) -> int:
    args = parse_args(argv)
    for name in ("goals", "movements", "eval_points", "cycles", "repeats", "grad_batch", "hand_frames", "dex_frames"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')}: expected a positive integer, got {getattr(args, name)}")
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    try:
        device = torch.device(args.device)
    except RuntimeError as exc:
        raise ValueError(f"--device: {args.device!r} is not a torch device") from exc
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"--device: {args.device!r} asked for, but CUDA is not available here")
    if args.skip_training and args.checkpoint is None:
        raise ValueError("--skip-training: needs --checkpoint")
    dtype = torch.float64 if args.dtype == "float64" else torch.float32
    result = {"device": str(device), "dtype": args.dtype, "threads": torch.get_num_threads(),
              "torch": torch.__version__, "goals": args.goals}
    if device.type == "cuda":
        result["gpu"] = torch.cuda.get_device_name(device)

    trainer = None
    if not args.skip_training:
        result["babbling"] = babbling_throughput(args, device, dtype)
        print_table("Babbling throughput (cycles + learner updates, no evaluation)", result["babbling"], [
            ("learner", "learner", ""), ("context", "context", ""), ("batch", "batch", "d"),
            ("movements_per_s", "movements/s", ",.0f")])
        result["training"], trainer = training_runs(args, device, dtype)
        cols = [("learner", "learner", ""), ("context", "context", ""), ("batch", "batch", "d")]
        for thr in THRESHOLDS_MM:
            cols += [(f"first_mov_{thr}", f"first≤{thr}", "d"), (f"mov_{thr}", f"stays≤{thr}", "d"),
                     (f"wall_s_{thr}", f"s→stays≤{thr}", ".1f")]
        cols += [("wall_s", "total s", ".1f"), ("eval_s", "of it eval s", ".1f"), ("final_mm", "final mm", ".4f"),
                 ("inverse_error", "‖JG−I‖", ".3f")]
        print_table(f"Training to a mean reach error (mm) on the 18 targets ({args.movements} movements, "
                    f"{args.eval_points} evaluations; movements when the error first dips below and from when it "
                    "stays below; s = wall seconds incl. evaluation)", result["training"], cols)

    if args.checkpoint is not None:
        finger, net = finger_and_net(load_checkpoint(args.checkpoint), device=device, dtype=dtype)
    else:
        finger, net = trainer.finger, trainer.net.finger(0)
    net.requires_grad_(True)

    result["ik"] = ik_bench(args, finger, net, device)
    print_table(f"IK on {args.goals} reachable targets within ±{NEAR_START_RAD} rad of q0 "
                f"({args.device}, {args.dtype})", result["ik"], [
                    ("method", "method", ""), ("goals_per_s", "goals/s", ",.0f"),
                    ("speedup_vs_pk10", "× pk-10", ".1f"), ("within_0.01mm", "≤0.01 mm", ".2%"),
                    ("within_0.1mm", "≤0.1 mm", ".2%"), ("mean_error_mm", "mean mm", ".2e"),
                    ("peak_mib", "peak MiB", ".1f")])

    result["gradients"] = gradient_bench(args, finger, net, device)
    print_table(f"DirectIK gradients, ∂q/∂x of {args.grad_batch} targets (3 backward passes)", result["gradients"], [
        ("mode", "mode", ""), ("gradient", "gradient", ""), ("fwd_bwd_ms", "fwd+bwd ms", ".1f"),
        ("peak_mib", "peak MiB", ".1f"), ("JdqdX_minus_I_median", "med ‖J∂q/∂x−I‖", ".1e"),
        ("fd_rel_err_median", "med rel err vs FD", ".1e"), ("param_grad_norm", "‖∂L/∂params‖", ".2e")])

    result["hot_paths"] = hot_path_bench(finger, net, device)
    print_table("Hot paths before (pk FK, equation (3) as written) and after (PoE FK, factored DirectNet.forward)",
                result["hot_paths"], [
                    ("op", "op", ""), ("batch", "batch", "d"), ("before_ms", "before ms", ".3f"),
                    ("after_ms", "after ms", ".3f"), ("speedup", "speedup", ".1f")])

    if not args.no_hand:
        result["hand_training"], hand_trainer = hand_training(args, device, dtype)
        ht = result["hand_training"]
        one = next((r for r in result.get("training", []) if r["learner"] == "lstsq" and r["context"] == "shared"),
                   None)
        ht["one_finger_wall_s"] = one["wall_s"] if one else None
        ht["wall_ratio"] = ht["wall_s"] / one["wall_s"] if one else None
        print_table(f"Hand training, {ht['movements']} movements, {args.eval_points} evaluations: total "
                    f"{ht['wall_s']:.1f} s"
                    + (f", {ht['wall_ratio']:.2f}× the one-finger default run's {one['wall_s']:.1f} s" if one else "")
                    + "; every finger stays ≤ 0.01 mm from movement "
                    + (f"{ht['mov_0.01']} ({ht['wall_s_0.01']:.1f} s)" if ht["mov_0.01"] else "— (never)"),
                    ht["fingers"], [("tip", "finger", ""), ("dof", "DOF", "d"),
                                    ("late_mean_mm", "late mean mm", ".4f"), ("late_sd_mm", "late SD mm", ".4f"),
                                    ("open_loop_mm", "open loop mm", ".3f"), ("inverse_error", "‖JG−I‖", ".3f"),
                                    ("reached", "reached", "d")])
        hik = hand_ik_bench(args, hand_trainer.hand, hand_trainer.net, hand_trainer.q0, device)
        result["hand_ik"] = hik
        if hik["dex_note"]:
            print(f"\nnote: {hik['dex_note']}")
        print_table(f"Whole-hand IK on {args.hand_frames} reachable frames ({len(hand_trainer.hand.tips)} fingertips "
                    f"each; dex-retargeting on the first {min(args.dex_frames, args.hand_frames)})", hik["rows"], [
                        ("method", "method", ""), ("frames_per_s", "frames/s", ",.0f"), ("x_pk10", "× pk-10", ".1f"),
                        ("x_dex_best", "× dex", ".1f"), ("within_0.01mm", "≤0.01 mm", ".2%"),
                        ("within_0.1mm", "≤0.1 mm", ".2%"), ("median_error_mm", "median mm", ".1e"),
                        ("p99_error_mm", "p99 mm", ".1e"), ("max_error_mm", "max mm", ".2e")])

    atomic_write_bytes(args.out, (json.dumps(result, indent=2) + "\n").encode())
    print(f"\nwrote {args.out}")
    return 0


def cli() -> int:
    try:
        return main()
    except ValueError as exc:
        print(f"bench.py: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(cli())
