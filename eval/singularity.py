"""Fig. 4A of Gentili et al. (2011) from a trained run: reaching into the singular region.

``python eval/singularity.py --run runs/default --out report`` reaches, from q0, the singular-region targets of
DESIGN.md (the outstretched fingertip (0.033, 0, 0.191) m and 1 and 2 mm beyond it along the finger's axis) with the
learned map, the Moore–Penrose pseudoinverse and damped least squares, in the same GO-gated loop
(:func:`cortex_ik.reach.reach`). It plots the joint speeds against time (``fig4a_singularity.png``) and reports for
each controller and target (``singularity.json``):

* ``peak_joint_speed`` — the largest |dθ/dt| of any joint, rad/s;
* ``rms_joint_accel`` — RMS over the movement of the joint-acceleration vector norm, rad/s² (joint-speed variation);
* ``dist_to_best_mm`` — the final fingertip distance from the best reachable point (the reachable point nearest the
  target), mm; ``excess_error_mm`` — final error minus the best possible error, mm.

The goal on the targets beyond reach: the learned map's peak joint speed at most a third of the pseudoinverse's, and
it ends within 0.5 mm of the best reachable point.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout without installing
sys.path.insert(0, str(Path(__file__).resolve().parent))

import torch  # noqa: E402

from _common import (  # noqa: E402
    ArgumentParser,
    add_io_arguments,
    checkpoint_path,
    load_run,
    mcp_column,
    run_cli,
    save_figure,
    start_of,
    write_json,
)
from cortex_ik import protocol  # noqa: E402
from cortex_ik.controllers import damped_step  # noqa: E402
from cortex_ik.figures import singularity_figure  # noqa: E402
from cortex_ik.reach import DLS_DAMPING_M, DirectController, DLSController, PinvController, reach  # noqa: E402

#: Labels of the three Fig. 4A targets, in :func:`cortex_ik.protocol.singular_targets` order.
TARGET_LABELS = ("outstretched tip", "1 mm beyond", "2 mm beyond")
#: The goal: learned peak joint speed ≤ this fraction of the pseudoinverse's, beyond reach.
PEAK_RATIO_GOAL = 1.0 / 3.0
#: The goal: end within this distance of the best reachable point, mm.
COMPLETE_GOAL_MM = 0.5


@torch.no_grad()
def best_reachable(finger, target, *, iterations: int = 100, damping: float = 1e-4):
    """The reachable fingertip positions nearest each target (projected damped Gauss–Newton, several starts).

    Args:
        finger: the kinematic chain.
        target: (B, 3) targets, metres.
        iterations: Gauss–Newton steps per start.
        damping: λ of the damped steps, metres.

    Returns:
        tuple ``x_best`` (B, 3) metres and ``q_best`` (B, n) rad: the best of the starts {q0, the zero posture
        clamped to the limits, mid-range}, each iterated ``q ← clamp(q + Jᵀ(JJᵀ + λ²I)⁻¹ (target − x))``.
    """
    target = torch.as_tensor(target, dtype=finger.lower.dtype).reshape(-1, 3)
    n, b = finger.n_joints, target.shape[0]
    starts = [protocol.default_start(finger),
              finger.clamp(torch.zeros(n, dtype=finger.lower.dtype)), 0.5 * (finger.lower + finger.upper)]
    best_q, best_d = None, None
    for s in starts:
        q = s.expand(b, n).clone()
        for _ in range(iterations):
            jac = finger.jacobian(q)  # (B, 3, n)
            err = target - finger.fk(q)  # (B, 3)
            q = finger.clamp(q + damped_step(jac, err, damping))
        d = (target - finger.fk(q)).norm(dim=-1)
        if best_d is None:
            best_q, best_d = q, d
        else:
            better = d < best_d
            best_q, best_d = torch.where(better[:, None], q, best_q), torch.minimum(d, best_d)
    return finger.fk(best_q), best_q


def movement_measures(result, best_x, dt: float) -> dict:
    """Per-target measures of one controller's reaches (see the module docstring).

    Args:
        result: :class:`~cortex_ik.reach.ReachResult` over B targets.
        best_x: (B, 3) best reachable points, metres.
        dt: the integration step, s.

    Returns:
        dict of (B,) lists: ``peak_joint_speed``, ``rms_joint_accel``, ``rms_joint_jerk``, ``error_mm``,
        ``best_error_mm``, ``excess_error_mm``, ``dist_to_best_mm``, ``steps``, ``duration_s``.
    """
    qd = (result.q[1:] - result.q[:-1]) / dt  # (T-1, B, n)
    qdd = (qd[1:] - qd[:-1]) / dt  # (T-2, B, n)
    jerk = (qdd[1:] - qdd[:-1]) / dt
    rows = {k: [] for k in ("peak_joint_speed", "rms_joint_accel", "rms_joint_jerk", "steps", "duration_s")}
    for b in range(result.target.shape[0]):
        steps = max(int(result.steps[b]), 3)
        rows["peak_joint_speed"].append(float(result.peak_joint_speed[b]))
        rows["rms_joint_accel"].append(float(qdd[: steps - 1, b].norm(dim=-1).pow(2).mean().sqrt()))
        rows["rms_joint_jerk"].append(float(jerk[: steps - 2, b].norm(dim=-1).pow(2).mean().sqrt()))
        rows["steps"].append(int(result.steps[b]))
        rows["duration_s"].append(float(result.steps[b]) * dt)
    best_err = (result.target - best_x).norm(dim=-1) * 1e3
    rows["error_mm"] = result.error_mm.tolist()
    rows["best_error_mm"] = best_err.tolist()
    rows["excess_error_mm"] = (result.error_mm - best_err).tolist()
    rows["dist_to_best_mm"] = ((result.final_x - best_x).norm(dim=-1) * 1e3).tolist()
    return rows


@torch.no_grad()
def evaluate(finger, net, *, dt: float = 0.005, damping: float = DLS_DAMPING_M, q0=None) -> dict:
    """Reach the Fig. 4A targets with each controller; the measures and the goal verdict."""
    dtype = finger.lower.dtype
    q0 = protocol.start_posture(dtype=dtype) if q0 is None else q0.to(dtype)
    targets = protocol.singular_targets(dtype=dtype)
    best_x, best_q = best_reachable(finger, targets)
    controllers = {"direct": DirectController(net), "pinv": PinvController(finger),
                   "dls": DLSController(finger, damping)}
    results = {name: reach(finger, c, targets, q0, dt=dt, submovements=0) for name, c in controllers.items()}
    measures = {name: movement_measures(r, best_x, dt) for name, r in results.items()}
    beyond = [1, 2]  # the targets the finger cannot reach
    d, p, s = measures["direct"], measures["pinv"], measures["dls"]
    ratio_pinv = [d["peak_joint_speed"][k] / p["peak_joint_speed"][k] for k in beyond]
    ratio_dls = [d["peak_joint_speed"][k] / s["peak_joint_speed"][k] for k in beyond]
    calm = all(r <= PEAK_RATIO_GOAL for r in ratio_pinv)
    complete = all(d["dist_to_best_mm"][k] <= COMPLETE_GOAL_MM for k in beyond)
    goal = {
        "beyond_targets": [TARGET_LABELS[k] for k in beyond],
        "peak_ratio_vs_pinv": ratio_pinv,
        "peak_ratio_vs_dls": ratio_dls,
        "calm": calm,
        "complete": complete,
        "met": calm and complete,
        "dls_calm": all(s["peak_joint_speed"][k] / p["peak_joint_speed"][k] <= PEAK_RATIO_GOAL for k in beyond),
        "dls_complete": all(s["dist_to_best_mm"][k] <= COMPLETE_GOAL_MM for k in beyond),
    }
    # why a map stalls: each controller's FFJ3 (MCP) row at the learned map's final posture, 2 mm target
    qf = results["direct"].final_q[2:3]
    mcp = mcp_column(finger)
    rows = {name: c(qf)[0, mcp] for name, c in controllers.items()}  # (3,) rad/m per (x, y, z) error
    stall = {"posture_rad": qf[0], "direct_ffj3_per_y": float(rows["direct"][1]),
             "direct_ffj3_per_z": float(rows["direct"][2]), "pinv_ffj3_per_y": float(rows["pinv"][1]),
             "pinv_ffj3_per_z": float(rows["pinv"][2]), "dls_ffj3_per_y": float(rows["dls"][1]),
             "dls_ffj3_per_z": float(rows["dls"][2])}
    return {"targets": targets, "best_x": best_x, "best_q": best_q, "results": results, "measures": measures,
            "goal": goal, "dt": dt, "damping_m": damping, "stall": stall}


def run(path: str | Path, out: str | Path) -> dict:
    """Evaluate the checkpoint at ``path``; write ``fig4a_singularity.png`` and ``singularity.json`` into ``out``."""
    out = Path(out)
    ckpt, finger, net = load_run(path)
    data = evaluate(finger, net, q0=start_of(ckpt, finger))
    fig = singularity_figure(data["results"], TARGET_LABELS, data["best_x"], data["dt"],
                             title="Fig. 4A: reaching into the singular region (same GO-gated loop for all three)")
    numbers = {k: data[k] for k in ("targets", "best_x", "best_q", "measures", "goal", "dt", "damping_m", "stall")}
    numbers["target_labels"] = list(TARGET_LABELS)
    write_json(out / "singularity.json", numbers)
    numbers["figures"] = {"fig4a": save_figure(fig, out / "fig4a_singularity.png")}
    return numbers


def main(argv=None) -> int:
    p = ArgumentParser(prog="singularity.py", description=__doc__.splitlines()[0])
    add_io_arguments(p, out_default="report")
    args = p.parse_args(argv)
    numbers = run(checkpoint_path(args), args.out)
    m = numbers["measures"]
    print(f"{'controller':<10} {'target':<17} {'peak rad/s':>10} {'rms acc':>9} {'error mm':>9} {'to best mm':>10}")
    for name, rows in m.items():
        for k, label in enumerate(TARGET_LABELS):
            print(f"{name:<10} {label:<17} {rows['peak_joint_speed'][k]:>10.3f} {rows['rms_joint_accel'][k]:>9.2f} "
                  f"{rows['error_mm'][k]:>9.3f} {rows['dist_to_best_mm'][k]:>10.3f}")
    g = numbers["goal"]
    ratios = ", ".join(f"{r:.3f}" for r in g["peak_ratio_vs_pinv"])
    print(f"goal {'MET' if g['met'] else 'NOT met'}: peak/pinv {ratios} "
          f"(calm: {g['calm']}), ends within {COMPLETE_GOAL_MM} mm of the best point: {g['complete']}; "
          f"figures -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main, "singularity.py"))
