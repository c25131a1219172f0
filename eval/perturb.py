"""The perturbation suite: ``python eval/perturb.py --run DIR | --checkpoint C --out DIR``.

Every condition of :mod:`cortex_ik.perturb` on one trained finger (a one-finger checkpoint, or ``--tip`` of a hand
checkpoint), reached by the learned map (DIRECT), the pseudoinverse and damped least squares in the same loop,
none of them re-learned or told about the change (the baselines keep the bare finger's Jacobian, as the network
keeps its map). Conditions: each joint clamped at its start angle; each joint jamming at 0.2 s; a 25 mm tool;
vision delayed 50/100/150 ms, with and without the efference copy; vision noise 0.2/0.5/1 mm, with and without
it; the sensed displacement rotated 10/20/40°; a target jump (double step) at 100 and 200 ms; a push (each joint
displaced 0.15 rad at 0.2 s); the phalanges 10 % longer and shorter. Targets: the paper's 18 centre-out targets,
except where a condition changes what is reachable (clamps, tool, growth): there, the fingertips of 18 seeded
postures within ±0.3 rad of the start reachable under the condition. A jump goes to the target's mirror image
through the start fingertip.

For each condition × controller: reached/18 (within 0.1 mm), mean and max final error, peak joint speed,
movement duration, the share of single-peaked speed profiles and the mean path curvature
(:mod:`cortex_ik.metrics`). Growth is then adapted: the network babbles 2,000 more movements on the grown
finger (least squares on the new movements, the old solution as a 10 %-weight prior) and its open-loop error is
measured before and after, against the unperturbed model's.

Writes ``perturb.json``, ``perturbations.md`` (the table) and ``perturbations.png`` (errors and peak speeds per
condition; speed profiles of one reach under delay, noise and a jump).
"""

from __future__ import annotations

import copy
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout without installing
sys.path.insert(0, str(Path(__file__).resolve().parent))

import torch  # noqa: E402

from _common import ArgumentParser, add_io_arguments, checkpoint_path, fmt, run_cli, save_figure, write_json, write_text  # noqa: E402
from cortex_ik import metrics, protocol  # noqa: E402
from cortex_ik import perturb as P  # noqa: E402
from cortex_ik.babbling import Babbler, LeastSquaresLearner  # noqa: E402
from cortex_ik.checkpoint import hand_and_net, load_checkpoint  # noqa: E402
from cortex_ik.reach import DirectController, DLSController, PinvController, reach  # noqa: E402

PROG = "perturb.py"
CONTROLLERS = ("direct", "pinv", "dls")
#: Babbling movements of the growth adaptation.
ADAPT_MOVEMENTS = 2000
#: Weight of the old normal equations when the grown finger's babbling starts.
ADAPT_PRIOR = 0.1


def posture_targets(plant, q0: torch.Tensor, fixed: int | None = None, n: int = 18, seed: int = 11) -> torch.Tensor:
    """(n, 3) fingertips of seeded postures within ±0.3 rad of q0 (joint ``fixed`` kept at its start angle)."""
    gen = torch.Generator().manual_seed(seed)
    q = q0 + (2 * torch.rand(n, q0.numel(), generator=gen, dtype=q0.dtype) - 1) * 0.3
    if fixed is not None:
        q[:, fixed] = q0[fixed]
    return plant.fk(plant.clamp(q))


def conditions(finger, q0: torch.Tensor) -> list[dict]:
    """Every condition: name, group, perturbations, targets."""
    p0 = finger.fk(q0)
    t18 = protocol.targets(p0)
    out = [{"name": "unperturbed", "group": "none", "perturbations": [], "targets": t18}]
    for j, joint in enumerate(finger.joint_names):
        out.append({"name": f"{joint} clamped", "group": "clamp", "perturbations": [P.Clamp(joint)],
                    "targets": posture_targets(finger, q0, fixed=j)})
    for joint in finger.joint_names:
        out.append({"name": f"{joint} jams at 0.2 s", "group": "jam", "perturbations": [P.Jam(joint, 0.2)],
                    "targets": t18})
    tool = P.Tool([0.0, 0.0, 0.025])
    out.append({"name": "tool 25 mm", "group": "tool", "perturbations": [tool],
                "targets": posture_targets(tool.modify_plant(finger), q0)})
    for ms in (50, 100, 150):
        out.append({"name": f"delay {ms} ms", "group": "delay", "perturbations": [P.Delay(ms)], "targets": t18})
    out.append({"name": "delay 100 ms, no efference copy", "group": "delay",
                "perturbations": [P.Delay(100, efference=False)], "targets": t18})
    for mm in (0.2, 0.5, 1.0):
        out.append({"name": f"noise {mm:g} mm", "group": "noise", "perturbations": [P.Noise(mm, seed=1)],
                    "targets": t18})
    out.append({"name": "noise 0.5 mm, no efference copy", "group": "noise",
                "perturbations": [P.Noise(0.5, seed=1, efference=False)], "targets": t18})
    for deg in (10, 20, 40):
        out.append({"name": f"rotation {deg}°", "group": "rotation", "perturbations": [P.Rotate(deg)],
                    "targets": t18})
    mirror = 2 * p0 - t18
    for ms in (100, 200):
        out.append({"name": f"target jump at {ms} ms", "group": "jump",
                    "perturbations": [P.TargetJump(mirror, ms / 1000.0)], "targets": t18, "final_targets": mirror})
    for joint in finger.joint_names:
        out.append({"name": f"push {joint} +0.15 rad at 0.2 s", "group": "push",
                    "perturbations": [P.Push(joint, 0.15, 0.2)], "targets": t18})
    for factor in (1.1, 0.9):
        grow = P.Growth(factor)
        out.append({"name": f"growth {100 * (factor - 1):+.0f} %", "group": "growth", "perturbations": [grow],
                    "targets": posture_targets(grow.modify_plant(finger), q0)})
    return out


def measure(result, dt: float) -> dict:
    """The table's measures of one batch of reaches."""
    err = result.error_mm
    summary = metrics.summarise_batch(result.t.numpy(), result.x.numpy())
    return {"reached": int(result.reached.sum()), "n": int(err.numel()), "mean_mm": float(err.mean()),
            "max_mm": float(err.max()), "peak_joint_speed": float(result.peak_joint_speed.max()),
            "duration_s": float(result.steps.double().mean()) * dt,
            "single_peaked": float(summary["share_single_peaked"]),
            "curvature_pct": summary["max_deviation_pct_mean"]}


def adapt_growth(ckpt: dict, hand, net, finger_index: int, factor: float, q0: torch.Tensor) -> dict:
    """Open-loop error on the grown finger before and after 2,000 babbling movements (least squares)."""
    grown = P.Growth(factor).modify_plant(hand.fingers[finger_index])
    own = net.finger(finger_index)
    targets = protocol.targets(grown.fk(q0))
    with torch.no_grad():
        before = reach(grown, DirectController(own), targets, q0, open_loop=True).error_mm
    adapted = copy.deepcopy(own).requires_grad_(False)
    learner = LeastSquaresLearner(adapted, ridge=float(ckpt["config"].get("ridge", 1e-3)))
    state = ckpt.get("learner")
    gram = LeastSquaresLearner.saved_gram(state) if isinstance(state, dict) else None
    if gram is not None and hand.n_fingers == 1:
        n = hand.fingers[finger_index].n_joints
        learner.gram.copy_(gram[finger_index] * ADAPT_PRIOR if gram.ndim == 4 else gram * ADAPT_PRIOR)
        learner.moment.copy_((state["moment"][finger_index] if state["moment"].ndim == 4 else state["moment"])
                             [..., :n] * ADAPT_PRIOR)
    gen = torch.Generator().manual_seed(2026)
    babbler = Babbler(grown, 100, generator=gen)
    for _ in range(ADAPT_MOVEMENTS // 100):
        learner.step(*babbler.cycle())
    with torch.no_grad():
        after = reach(grown, DirectController(adapted), targets, q0, open_loop=True).error_mm
        bare = reach(hand.fingers[finger_index], DirectController(own), protocol.targets(
            hand.fingers[finger_index].fk(q0)), q0, open_loop=True).error_mm
    return {"factor": factor, "open_loop_before_mm": float(before.mean()), "open_loop_after_mm": float(after.mean()),
            "unperturbed_open_loop_mm": float(bare.mean()),
            "ratio_after": float(after.mean() / bare.mean()), "movements": ADAPT_MOVEMENTS}


def figure(rows: list[dict], examples: dict):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from cortex_ik.figures import CONTROLLER_COLOURS

    names = list(dict.fromkeys(r["condition"] for r in rows))
    fig = plt.figure(figsize=(16, 10), layout="constrained")
    grid = fig.add_gridspec(2, 3)
    ax1, ax2 = fig.add_subplot(grid[0, :]), fig.add_subplot(grid[1, 0])
    pos = np.arange(len(names))
    for k, ctrl in enumerate(CONTROLLERS):
        vals = [next(r for r in rows if r["condition"] == n and r["controller"] == ctrl) for n in names]
        ax1.bar(pos + (k - 1) * 0.27, [max(v["mean_mm"], 1e-5) for v in vals], 0.27, color=CONTROLLER_COLOURS[ctrl],
                label=ctrl)
    ax1.set_yscale("log")
    ax1.axhline(0.1, color="0.5", ls=":", lw=1)
    ax1.set_xticks(pos, names, rotation=70, ha="right", fontsize=7)
    ax1.set_ylabel("mean final error (mm)")
    ax1.set_title("final error per condition (dotted: the 0.1 mm reached tolerance)")
    ax1.legend(fontsize=8)
    for ctrl in CONTROLLERS:
        vals = [next(r for r in rows if r["condition"] == n and r["controller"] == ctrl) for n in names]
        ax2.plot(pos, [v["peak_joint_speed"] for v in vals], "o-", ms=3, color=CONTROLLER_COLOURS[ctrl], label=ctrl)
    ax2.set_xticks(pos[::3], [names[i] for i in range(0, len(names), 3)], rotation=70, ha="right", fontsize=6)
    ax2.set_ylabel("peak joint speed (rad/s)")
    ax2.set_title("peak joint speed")
    for k, (name, res) in enumerate(list(examples.items())[:2]):
        ax = fig.add_subplot(grid[1, 1 + k])
        for label, r in res.items():
            v = metrics.tip_speed(r.t.numpy(), r.x[:, 0].numpy()) * 1e3
            ax.plot(r.t.numpy(), v, lw=1.3, label=label)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("fingertip speed (mm/s)")
        ax.set_title(f"learned map, target 1: {name}", fontsize=9)
        ax.legend(fontsize=7)
    return fig


def render(rows: list[dict], growth: list[dict], source: str) -> str:
    lines = ["# Perturbations: the learned map against the pseudoinverse and DLS in the same loop", "",
             f"Checkpoint `{source}`; generated {time.strftime('%Y-%m-%d %H:%M')} by `eval/perturb.py`. No "
             "controller is re-learned or told about the change. Reached = final error ≤ 0.1 mm; duration = "
             "mean time until the fingertip settles (3 s if it never does, as under noise); single-peaked = "
             "share of speed profiles with one peak; curvature = mean max deviation from the straight "
             "start→end line, % of its length.", "",
             "| condition | controller | reached | mean mm | max mm | peak joint speed rad/s | duration s | "
             "single-peaked | curvature % |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['condition']} | {r['controller']} | {r['reached']}/{r['n']} | {fmt(r['mean_mm'], 4)} | "
                     f"{fmt(r['max_mm'], 3)} | {fmt(r['peak_joint_speed'], 2)} | {fmt(r['duration_s'], 2)} | "
                     f"{100 * r['single_peaked']:.0f} % | {fmt(r['curvature_pct'], 2)} |")
    lines += ["", "Growth, then adaptation by babbling on the grown finger (open-loop error, mm, the paper's 18 "
              "targets around the grown finger's start fingertip):", "",
              "| growth | before | after 2,000 movements | unperturbed model | after / unperturbed |",
              "|---|---|---|---|---|"]
    for g in growth:
        lines.append(f"| {100 * (g['factor'] - 1):+.0f} % | {fmt(g['open_loop_before_mm'])} | "
                     f"{fmt(g['open_loop_after_mm'])} | {fmt(g['unperturbed_open_loop_mm'])} | "
                     f"{fmt(g['ratio_after'], 2)} |")
    return "\n".join(lines) + "\n"


def run(path: Path, out: Path, *, tip: str | None = None) -> dict:
    ckpt = load_checkpoint(path)
    if ckpt.get("resume"):  # the growth adaptation starts from the learner's normal equations, kept beside it
        try:
            ckpt = load_checkpoint(path, resume_state=True)
        except ValueError as exc:
            print(f"note: {exc}; the growth adaptation starts from no prior", file=sys.stderr)
    hand, net, q0s = hand_and_net(ckpt)
    net.eval().requires_grad_(False)
    if tip is None and hand.n_fingers > 1:
        raise ValueError(f"--tip: the checkpoint drives {hand.n_fingers} fingers; name one of {', '.join(hand.tips)}")
    f = 0 if tip is None else (hand.tips.index(tip) if tip in hand.tips else -1)
    if f < 0:
        raise ValueError(f"--tip: {tip!r} is not a fingertip of this checkpoint ({', '.join(hand.tips)})")
    finger, own = hand.fingers[f], net.finger(f)
    q0 = q0s[f, : finger.n_joints]
    controllers = {"direct": DirectController(own), "pinv": PinvController(finger), "dls": DLSController(finger)}
    rows, examples = [], {}
    for cond in conditions(finger, q0):
        for name, ctrl in controllers.items():
            with torch.no_grad():
                res = reach(finger, ctrl, cond["targets"], q0, perturbations=cond["perturbations"],
                            submovements=0)
            if "final_targets" in cond:  # a jump: the error is to where the target went
                res.error_mm = (res.final_x - cond["final_targets"]).norm(dim=-1) * 1000
                res.reached = res.error_mm <= 0.1
            rows.append({"condition": cond["name"], "group": cond["group"], "controller": name,
                         **measure(res, 0.005)})
            if name == "direct" and cond["name"] in ("delay 100 ms", "delay 100 ms, no efference copy",
                                                      "target jump at 200 ms", "noise 0.5 mm"):
                key = "delay 100 ms" if cond["group"] == "delay" else cond["group"]
                examples.setdefault(key, {})[cond["name"]] = res
    growth = [adapt_growth(ckpt, hand, net, f, factor, q0) for factor in (1.1, 0.9)]
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "perturb.json", {"checkpoint": str(path), "tip": finger.tip, "rows": rows, "growth": growth})
    write_text(out / "perturbations.md", render(rows, growth, str(path)))
    save_figure(figure(rows, {k: v for k, v in examples.items() if k != "noise"}), out / "perturbations.png")
    return {"rows": rows, "growth": growth}


def main(argv=None) -> int:
    p = ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    add_io_arguments(p, out_default="report")
    p.add_argument("--tip", default=None, help="the finger of a hand checkpoint")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    res = run(checkpoint_path(args), args.out, tip=args.tip)
    direct = [r for r in res["rows"] if r["controller"] == "direct"]
    print(f"{PROG}: {len(direct)} conditions × {len(CONTROLLERS)} controllers; the learned map reaches "
          f"{sum(r['reached'] for r in direct)}/{sum(r['n'] for r in direct)} -> {args.out / 'perturbations.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main, PROG))
