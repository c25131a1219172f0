"""The paper reproduced in one folder: every figure (Fig. 2–4) and every number, from one checkpoint.

``python eval/report.py --run runs/default --out report [--hand-run runs/hand]`` runs ``eval/center_out.py``,
``eval/kinematics.py``, ``eval/singularity.py``, ``eval/triangle.py`` and the perturbation suite
``eval/perturb.py`` on the same checkpoint and writes into ``report/`` their PNG figures and JSON files plus
``results.md``: one table per claim, the paper's value beside ours and how ours was measured. With
``--hand-run`` (a ``train/babble.py`` run on a hand) it adds the hand's figure and per-finger table.
"""

from __future__ import annotations

import importlib.util
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # run from a checkout without installing
sys.path.insert(0, str(HERE))

from _common import ArgumentParser, add_io_arguments, checkpoint_path, fmt, load_run, run_cli, write_json, write_text  # noqa: E402
from cortex_ik.reach import GO_GAIN, GO_RISE  # noqa: E402


def _load(name: str):
    """Import ``eval/<name>.py`` under a private module name (``eval`` is not a package)."""
    spec = importlib.util.spec_from_file_location(f"_cortex_ik_eval_{name}", HERE / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _pm(mean: float, sd: float, digits: int = 4) -> str:
    return f"{fmt(mean, digits)} ± {fmt(sd, digits)}"


def render(ckpt_path: Path, ckpt: dict, co: dict, kin: dict, sing: dict, tri: dict) -> str:
    """``results.md`` from the four scripts' numbers."""
    cfg = ckpt["config"]
    fin = (ckpt.get("metrics") or {}).get("final", {})
    out = [
        "# The paper reproduced: Gentili et al. (EMBC 2011), Fig. 2–4",
        "",
        f"Checkpoint `{ckpt_path}`: {co['total_movements']} babbling movements, learner `{cfg.get('learner')}`, "
        f"batch {cfg.get('batch')}, K = {cfg.get('n_basis')} basis units "
        f"({'shared' if cfg.get('shared_context', True) else 'per-(i, j)'} context), babbling step "
        f"±{cfg.get('step_rad')} rad, seed {cfg.get('seed')}, {cfg.get('dtype')}. "
        f"Generated {time.strftime('%Y-%m-%d %H:%M')} by `eval/report.py`.",
        "",
        f"All reaches use the same GO-gated closed loop (`cortex_ik.reach.reach`, dt = 5 ms, GO g0 = {GO_GAIN:g}/s, "
        f"β = {GO_RISE:g} s², joint-limit aware) from the start posture q0 = (0°, 10°, 60°, 30°); errors are "
        "fingertip-to-target distances at the end of the movement.",
        "",
        "## Fig. 2 — centre-out reaching and learning",
        "",
        "![Fig. 2A](fig2a_center_out.png)",
        "",
        "![Fig. 2B–E](fig2b_learning.png)",
        "",
    ]
    rows = []
    for phase in ("early", "middle", "late"):
        p, o = co["paper_phases"][phase], co["phases"][phase]
        rows.append([phase, _pm(p["mean_mm"], p["sd_mm"], 2), _pm(o["mean_mm"], o["sd_mm"]),
                     f"closed-loop reach error, mean ± SD over the 18 targets × {o['n'] // 18} evaluations in the "
                     f"{phase} third of babbling"])
    out += [_table(["phase", "paper (mm)", "ours (mm)", "how measured"], rows), ""]
    rows = []
    for plane in ("back", "middle", "front"):
        t = co["plane_phases"][plane]
        rows.append([plane] + [_pm(t[ph]["mean_mm"], t[ph]["sd_mm"]) for ph in ("early", "middle", "late")])
    out += ["Per plane (mm, mean ± SD over the plane's targets and the phase's evaluations):", "",
            _table(["plane", "early", "middle", "late"], rows), ""]
    fe = co["final_error_mm"]
    out += [f"After babbling: closed-loop error {fmt(co['final_error_mm_mean'], 4)} mm mean, "
            f"{fmt(co['final_error_mm_max'], 4)} mm max; {co['final_reached']}/{len(fe)} targets within 0.1 mm."]
    if fin:
        out[-1] += (" Open loop (direction planned once, no visual feedback): "
                    f"{fmt(fin.get('open_loop_error_mm_mean'))} mm mean; inverse-model error mean ‖JG − I‖_F over "
                    f"the training probe: {fmt(fin.get('inverse_error'))}.")
    out += ["", "Note: the least-squares learner solves the babbling regression exactly after every minibatch, so our "
            "\"early\" third already holds a nearly converged network, where the paper's network improves over "
            "thousands of movements.",
            ""]

    c = kin["claims"]
    out += ["## Fig. 3 — human-like kinematics", "",
            "![Fig. 3](fig3_kinematics.png)", "",
            f"Time plots: target {kin['target']} ({kin['plane']} plane). Claims measured over all "
            f"{c['n_movements']} centre-out movements with `cortex_ik.metrics`:", ""]
    rows = [
        ["displacement is sigmoid", "sigmoid-shaped (qualitative)",
         f"R² {fmt(c['r2_mean'], 4)} ± {fmt(c['r2_sd'], 4)} (min {fmt(c['r2_min'], 4)})",
         "logistic fit to the normalised displacement along the start→end line (`metrics.sigmoid_fit`)"],
        ["speed is single-peaked", "single-peaked (qualitative)",
         f"{c['n_single_peaked']}/{c['n_movements']} movements",
         "speed peaks above 10 % of the maximum, separated by a dip below 80 % of the smaller (`metrics.speed_peaks`)"],
        ["speed is bell-shaped", "bell-shaped (qualitative)",
         f"time to peak / duration {fmt(c['time_to_peak_ratio_mean'])} ± {fmt(c['time_to_peak_ratio_sd'])} "
         f"(range {fmt(c['time_to_peak_ratio_min'])}–{fmt(c['time_to_peak_ratio_max'])})",
         "0.5 = symmetric bell; duration from 10 % to 10 % of peak speed (`metrics.speed_peaks`)"],
        ["paths are slightly curved", "slightly curved (qualitative)",
         f"{fmt(c['max_deviation_pct_mean'], 2)} ± {fmt(c['max_deviation_pct_sd'], 2)} % "
         f"(max {fmt(c['max_deviation_pct_max'], 2)} %)",
         "max perpendicular deviation from the straight start→end line over its length (`metrics.path_curvature`)"],
    ]
    out += [_table(["claim", "paper", "ours", "how measured"], rows), ""]
    if c["time_to_peak_ratio_mean"] < 0.45:
        out += [f"The speed profile is single-peaked but slightly skewed: it peaks at "
                f"{fmt(c['time_to_peak_ratio_mean'], 2)} of the movement and decelerates a little longer than it "
                "accelerates, as the GO-gated loop's speed ∝ g(t)·distance decays exponentially near the target "
                "(a symmetric bell peaks at 0.5; human reaches peak near 0.4–0.5).", ""]

    m, g = sing["measures"], sing["goal"]
    out += ["## Fig. 4A — the singular region", "", "![Fig. 4A](fig4a_singularity.png)", "",
            "Targets: the outstretched fingertip (0.033, 0, 0.191) m and 1 and 2 mm beyond it along the finger's axis. "
            "Peak joint speed = largest |dθ/dt| of any joint; joint-speed variation = RMS of the joint-acceleration "
            "vector norm over the movement; distance to the best reachable point (the reachable point nearest the "
            f"target) at the end of the movement. Damped least squares uses λ = {sing['damping_m']} m.", ""]
    rows = []
    names = {"direct": "learned map", "pinv": "pseudoinverse", "dls": "damped least squares"}
    for name, r in m.items():
        for k, label in enumerate(sing["target_labels"]):
            rows.append([names.get(name, name), label, fmt(r["peak_joint_speed"][k], 2),
                         fmt(r["rms_joint_accel"][k], 1), fmt(r["error_mm"][k]), fmt(r["best_error_mm"][k]),
                         fmt(r["dist_to_best_mm"][k])])
    out += [_table(["controller", "target", "peak joint speed (rad/s)", "RMS joint accel (rad/s²)",
                    "final error (mm)", "best possible (mm)", "distance to best point (mm)"], rows), ""]
    d, s = m["direct"], m["dls"]
    rp = ", ".join(fmt(v) for v in g["peak_ratio_vs_pinv"])
    rd = ", ".join(fmt(v) for v in g["peak_ratio_vs_dls"])
    beyond = [1, 2]
    rows = [
        ["peak joint speed ≤ 1/3 of the pseudoinverse's (beyond reach)", "smooth, no speed burst (qualitative)",
         f"ratio {rp} → {'yes' if g['calm'] else 'no'}", "learned peak / pinv peak, 1 and 2 mm beyond"],
        ["stretches out fully: ends within 0.5 mm of the best reachable point", "reaches the outstretched posture",
         f"{', '.join(fmt(d['dist_to_best_mm'][k]) for k in beyond)} mm → {'yes' if g['complete'] else 'no'}",
         "final distance to the best reachable point, 1 and 2 mm beyond"],
    ]
    out += [_table(["goal", "paper", "ours", "how measured"], rows), "",
            f"**Goal {'met' if g['met'] else 'NOT met'}.** Against damped least squares: peak joint speed ratio "
            f"learned/DLS {rd}; DLS ends {', '.join(fmt(s['dist_to_best_mm'][k]) for k in beyond)} mm from the best "
            f"point, the learned map {', '.join(fmt(d['dist_to_best_mm'][k]) for k in beyond)} mm. "]
    if g["met"]:
        out[-1] += "The learned map is as calm as DLS and, like it, stretches out fully."
    elif g["calm"]:
        out[-1] += ("The learned map is as calm as DLS but, unlike DLS, stops short of the outstretched posture: "
                    "DLS is both calm and complete, ours is only calm.")
        dg = sing.get("stall")
        if dg:
            out[-1] += (f" Why: at the learned map's final posture for the 2 mm target (FFJ2, FFJ1 at their 0 limits), "
                        f"its FFJ3 gain for a +z error is {fmt(dg['direct_ffj3_per_z'], 1)} rad/m against "
                        f"{fmt(dg['pinv_ffj3_per_z'], 2)} for J⁺ and {fmt(dg['dls_ffj3_per_z'], 2)} for DLS, and its "
                        f"FFJ3 gain for the y error is {fmt(dg['direct_ffj3_per_y'], 1)} rad/m: the unreachable +z "
                        "error keeps flexing the MCP while the y error extends it, and the two cancel short of the "
                        "target (the babbling synergy for +z, flex MCP and extend PIP/DIP, loses its extension half "
                        "at the joint limits).")
    else:
        out[-1] += "The learned map is neither as calm as required nor complete."
    out += [""]

    out += ["## Fig. 4B — the triangular loop", "", "![Fig. 4B](fig4b_triangle.png)", "",
            "V0 = p0 → V1 (flexion, in the middle plane, along the fingertip's MCP-flexion direction) → V2 (abduction-"
            "extension, in the front plane x = 43 mm) → V0 (adduction-extension), one closed-loop reach per side with "
            "the learned map, each from where the last ended.", ""]
    rows = []
    for name, err, sd in zip(tri["vertex_names"], tri["vertex_error_mm"], tri["sides"], strict=True):
        rows.append([sd["name"], fmt(sd["length_mm"], 1), name, fmt(err, 4), fmt(sd["max_deviation_mm"]),
                     fmt(sd["max_deviation_pct"], 2)])
    out += [_table(["side", "length (mm)", "vertex reached", "error at vertex (mm)",
                    "max deviation from the straight side (mm)", "deviation / side length (%)"], rows), "",
            f"The paper shows the loop qualitatively (paths close to the straight sides, Fig. 4B); the loop closes "
            f"{fmt(tri['closing_error_mm'], 4)} mm from p0.", ""]
    return "\n".join(out)


def perturbation_section(pert: dict) -> str:
    """The perturbation suite's summary for results.md (the full table is perturbations.md)."""
    rows = {}
    for r in pert["rows"]:
        rows.setdefault(r["condition"], {})[r["controller"]] = r
    table = []
    for name, by in rows.items():
        cells = [name]
        for ctrl in ("direct", "pinv", "dls"):
            r = by[ctrl]
            cells.append(f"{r['reached']}/{r['n']}, {fmt(r['mean_mm'], 4)} mm, {fmt(r['peak_joint_speed'], 1)} rad/s")
        table.append(cells)
    lines = ["## Perturbations — the same network, no re-learning", "", "![Perturbations](perturbations.png)", "",
             "Reached/18, mean final error and peak joint speed per condition and controller "
             "(`eval/perturb.py`; the full table with durations, single-peaked shares and curvature is "
             "[perturbations.md](perturbations.md)).", "",
             _table(["condition", "learned map", "pseudoinverse", "DLS"], table), "", "Growth, adapted by 2,000 "
             "babbling movements (open-loop error, mm):", ""]
    lines.append(_table(["growth", "before", "after", "unperturbed model", "after / unperturbed"], [
        [f"{100 * (g['factor'] - 1):+.0f} %", fmt(g["open_loop_before_mm"]), fmt(g["open_loop_after_mm"]),
         fmt(g["unperturbed_open_loop_mm"]), fmt(g["ratio_after"], 2)] for g in pert["growth"]]))
    return "\n".join(lines) + "\n"


def hand_section(run_dir: Path, out: Path) -> list[str]:
    """The hand run's figure (copied as ``fig_hand.png``) and per-finger table, as Markdown lines."""
    import json

    metrics_path, figure = run_dir / "metrics.json", run_dir / "hand.png"
    if not metrics_path.is_file() or not figure.is_file():
        raise ValueError(f"--hand-run: {str(run_dir)!r} holds no metrics.json and hand.png of a hand run")
    m = json.loads(metrics_path.read_text())
    (out / "fig_hand.png").write_bytes(figure.read_bytes())
    cfg = m["config"]
    rows = []
    for tip, row in m["fingers"].items():
        late, fin = row["phases"]["late"], row["final"]
        rows.append([tip, str(len(row["joints"])), _pm(late["mean_mm"], late["sd_mm"]),
                     fmt(fin["open_loop_error_mm_mean"]), fmt(fin["inverse_error"]),
                     f"{fin['reached']}/{fin['targets']}"])
    wall = (m.get("timing") or {}).get("wall_time_s")
    lines = ["## Hands — every finger of the Shadow hand in one run", "", "![The hand](fig_hand.png)", "",
             f"Run `{run_dir}`: `{Path(cfg['urdf']).name}`, {cfg['movements']} babbling movements"
             + (f", {wall:.1f} s" if wall else "") + ". Late phase: closed-loop reach error over each finger's 18 "
             "targets (the paper's construction around each Shadow finger's start fingertip; for the thumb, the "
             "fingertips of seeded postures around its start).", "",
             _table(["finger", "DOF", "late phase (mm)", "open loop (mm)", "‖JG − I‖", "reached"], rows), ""]
    return lines


def run(path: str | Path, out: str | Path, *, target: int | None = None, hand_run: Path | None = None) -> dict:
    """Run the evaluations on ``path`` and write everything into ``out``; returns their numbers."""
    out = Path(out)
    path = Path(path)
    ckpt, _, _ = load_run(path)  # fail early, before any figure is written, on a bad checkpoint
    co = _load("center_out").run(path, out)
    kin_mod = _load("kinematics")
    kin = kin_mod.run(path, out, target=kin_mod.DEFAULT_TARGET if target is None else target)
    sing = _load("singularity").run(path, out)
    tri = _load("triangle").run(path, out)
    pert = _load("perturb").run(path, out)
    text = render(path, ckpt, co, kin, sing, tri)
    text += "\n" + perturbation_section(pert)
    if hand_run is not None:
        text += "\n" + "\n".join(hand_section(Path(hand_run), out))
    write_text(out / "results.md", text + "\n")
    figures = {**co["figures"], **kin["figures"], **sing["figures"], **tri["figures"],
               "perturbations": str(out / "perturbations.png")}
    summary = {"checkpoint": str(path), "figures": figures, "singularity_goal": sing["goal"],
               "phases": co["phases"], "kinematics": {k: v for k, v in kin["claims"].items() if k != "per_movement"}}
    write_json(out / "report.json", summary)
    return {"center_out": co, "kinematics": kin, "singularity": sing, "triangle": tri, "figures": figures,
            "results_md": out / "results.md"}


def main(argv=None) -> int:
    p = ArgumentParser(prog="report.py", description=__doc__.splitlines()[0])
    add_io_arguments(p, out_default="report")
    p.add_argument("--target", type=int, default=None, help="centre-out target 1..18 for Fig. 3 (default 11)")
    p.add_argument("--hand-run", type=Path, default=None, help="a train/babble.py run on a hand, for its section")
    args = p.parse_args(argv)
    res = run(checkpoint_path(args), args.out, target=args.target, hand_run=args.hand_run)
    g = res["singularity"]["goal"]
    print(f"wrote {len(res['figures'])} figures and {res['results_md']}; singularity goal "
          f"{'met' if g['met'] else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main, "report.py"))
