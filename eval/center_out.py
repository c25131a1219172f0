"""Fig. 2 of Gentili et al. (2011) from a trained run: centre-out paths and learning curves.

``python eval/center_out.py --run runs/default --out report`` writes ``fig2a_center_out.png`` (the 18 centre-out
fingertip paths in 3-D with the start posture and the back/middle/front planes), ``fig2b_learning.png`` (mean
reach error ± SD against babbling movements, for all targets and per plane, with the early/middle/late phase bars
beside the paper's) and ``center_out.json`` (every number shown).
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
    run_cli,
    save_figure,
    start_of,
    write_json,
)
from cortex_ik import protocol  # noqa: E402
from cortex_ik.figures import center_out_3d, learning_curves, stick_points  # noqa: E402
from cortex_ik.reach import DirectController, reach  # noqa: E402
from cortex_ik.training import PAPER_PHASES_MM, phase_summary  # noqa: E402

PLANE_ORDER = ("back", "middle", "front")


def learning_data(history: list[dict], total_movements: int, planes: list[str]) -> dict:
    """Learning-curve arrays and the phase tables, overall and per plane.

    Args:
        history: the checkpoint's evaluation records (``movements``, ``reach_error_mm`` (B,), ...).
        total_movements: the run's length (phases are its thirds).
        planes: B plane labels.

    Returns:
        dict with ``movements`` (E,), ``reach_error_mm`` (E, B), ``phases`` (all targets) and ``plane_phases``
        (plane → phase table), tables as :func:`cortex_ik.training.phase_summary`.

    Raises:
        ValueError: the history is empty or its records do not have one error per target.
    """
    if not history:
        raise ValueError("checkpoint: holds no evaluation history (train with eval_points >= 1)")
    errors = torch.stack([torch.as_tensor(r["reach_error_mm"]).double().reshape(-1) for r in history])  # (E, B)
    if errors.shape[1] != len(planes):
        raise ValueError(f"checkpoint: history has {errors.shape[1]} errors per evaluation, expected {len(planes)}")
    movements = torch.tensor([float(r["movements"]) for r in history], dtype=torch.float64)
    plane_phases = {}
    for plane in PLANE_ORDER:
        idx = [b for b, p in enumerate(planes) if p == plane]
        sub = [{"movements": r["movements"], "e": errors[k, idx]} for k, r in enumerate(history)]
        plane_phases[plane] = phase_summary(sub, total_movements, key="e")
    return {
        "movements": movements,
        "reach_error_mm": errors,
        "phases": phase_summary(history, total_movements),
        "plane_phases": plane_phases,
    }


@torch.no_grad()
def evaluate(ckpt: dict, finger, net, *, q0=None) -> dict:
    """The final centre-out reaches and the learning data of a loaded run (see :func:`learning_data`)."""
    q0 = protocol.start_posture(dtype=finger.lower.dtype) if q0 is None else q0
    targets = protocol.targets(finger.fk(q0))
    planes = protocol.target_planes()
    result = reach(finger, DirectController(net), targets, q0, submovements=0)
    total = int(ckpt.get("movements") or ckpt["config"]["movements"])
    data = learning_data(ckpt.get("history") or [], int(ckpt["config"]["movements"]), planes)
    data.update({
        "total_movements": total,
        "result": result,
        "planes": planes,
        "stick": stick_points(finger, q0),
        "final_error_mm": result.error_mm,
        "paper_phases": {k: {"mean_mm": m, "sd_mm": s} for k, (m, s) in PAPER_PHASES_MM.items()},
    })
    return data


def run(path: str | Path, out: str | Path) -> dict:
    """Evaluate the checkpoint at ``path``; write the Fig. 2 PNGs and ``center_out.json`` into ``out``.

    Returns:
        The numbers (JSON-ready apart from tensors) plus ``figures``: name → written path.
    """
    out = Path(out)
    ckpt, finger, net = load_run(path)
    data = evaluate(ckpt, finger, net, q0=start_of(ckpt, finger))
    res = data["result"]
    figs = {
        "fig2a": save_figure(
            center_out_3d(res.x, res.target, data["planes"], stick=data["stick"],
                          title=f"Fig. 2A: centre-out reaching after {data['total_movements']} babbling movements"),
            out / "fig2a_center_out.png"),
        "fig2b": save_figure(
            learning_curves(data["movements"], data["reach_error_mm"], data["planes"], data["phases"],
                            data["paper_phases"], title="Fig. 2B–E: reach error during babbling"),
            out / "fig2b_learning.png"),
    }
    numbers = {
        "total_movements": data["total_movements"],
        "phases": data["phases"],
        "plane_phases": data["plane_phases"],
        "paper_phases": data["paper_phases"],
        "final_error_mm": data["final_error_mm"],
        "final_error_mm_mean": float(data["final_error_mm"].mean()),
        "final_error_mm_max": float(data["final_error_mm"].max()),
        "final_reached": int(res.reached.sum()),
        "curve": {"movements": data["movements"], "mean_mm": data["reach_error_mm"].mean(1),
                  "sd_mm": data["reach_error_mm"].std(1, unbiased=False)},
    }
    write_json(out / "center_out.json", numbers)
    numbers["figures"] = figs
    return numbers


def main(argv=None) -> int:
    p = ArgumentParser(prog="center_out.py", description=__doc__.splitlines()[0])
    add_io_arguments(p, out_default="report")
    args = p.parse_args(argv)
    numbers = run(checkpoint_path(args), args.out)
    print(f"{'phase':<8} {'ours (mm)':>22} {'paper (mm)':>14}")
    for phase, row in numbers["phases"].items():
        pm, ps = PAPER_PHASES_MM[phase]
        print(f"{phase:<8} {row['mean_mm']:>10.4f} ± {row['sd_mm']:<9.4f} {pm:>6.2f} ± {ps:<5.2f}")
    print(f"final reach error {numbers['final_error_mm_mean']:.4f} mm (max {numbers['final_error_mm_max']:.4f}); "
          f"figures -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main, "center_out.py"))
