"""Physics against kinematics: ``python eval/physics.py --run DIR | --checkpoint C --out DIR``.

For a checkpoint trained on a MuJoCo plant (``train/babble.py --mjcf FILE``), every finger reaches its 18
evaluation targets (:class:`cortex_ik.training.PlantEvaluator`: the paper's construction around each Shadow
finger's sensed start fingertip, sensed postures for any other finger) in the same physics and the same GO-gated
loop (:func:`cortex_ik.plant_reach.reach_plant`, the evaluator's settings) with these controllers:

* ``direct``: the learned map, which reads only what the plant senses (joint angles, fingertips);
* ``forward`` / ``corrected``: where the run babbled a forward model of its commands (the default), that model's
  damped inverse, and G corrected by it, G + A⁺(I − A G) (:class:`cortex_ik.controllers.CorrectedController`);
* ``urdf-pinv`` / ``urdf-dls``: the URDF's Jacobian (``--urdf``, default robots/shadow_hand.urdf) at the sensed
  joints, pseudoinverse / damped least squares, mapped onto the actuators through the plant's transmission
  (:func:`~cortex_ik.plant_reach.urdf_controller`); skipped, with a note, when the URDF lacks the plant's joints;
* ``mujoco-pinv``: the simulator's own site Jacobian, mapped the same way: the model-based ideal.

Measured per finger × controller: the closed-loop error at the end of the movement and ``after_s`` later with the
loop still on (mean, max, share within 0.1 and 0.05 mm), the open-loop error, the peak fingertip speed, the share
of single-peaked speed profiles and the time-to-peak ratio (:func:`cortex_ik.metrics.speed_peaks` on the movement
part, t ≤ ``max_duration``), the path curvature (:func:`cortex_ik.metrics.path_curvature`), how often the
simulator's Jacobian was read, and how fast the physics ran (instance-steps per second inside MuJoCo, the share of
the wall time spent there).

Writes ``physics.json`` (everything), ``physics.md`` (the tables) and ``fig_physics_reach.png``: one reach of the
first finger to target 1 with the learned map in physics (joint angles; the tendon command against the joints it
drives, e.g. Shadow's J0 against J1 + J2; fingertip speed) beside the same displacement reached by the kinematic
finger of the URDF from the same (sensed) start joints, with the pseudoinverse, or with the learned map of a
kinematic run (``--kinematic-run DIR``).
"""

from __future__ import annotations

import math
import shlex
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout without installing
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from _common import ArgumentParser, add_io_arguments, checkpoint_path, fmt, run_cli, save_figure, write_json, write_text  # noqa: E402
from cortex_ik import metrics  # noqa: E402
from cortex_ik.checkpoint import load_checkpoint, plant_and_net, plant_kind  # noqa: E402

PROG = "physics.py"
REPO = Path(__file__).resolve().parent.parent
DEFAULT_URDF = REPO / "robots" / "shadow_hand.urdf"
#: Every controller, in table order: the learned map first, then the baselines.
CONTROLLERS = ("direct", "forward", "corrected", "position", "urdf-pinv", "urdf-dls", "mujoco-pinv")
#: Tolerances of the "within" columns, mm.
WITHIN_MM = (0.1, 0.05)
#: What each controller reads besides the sensed joints and fingertips.
READS = {"direct": "sensing only", "forward": "sensing only (the forward model babbled alongside)",
         "corrected": "sensing only (G corrected by that forward model)",
         "position": "sensing only (the position model babbled alongside, carried onto the commands)",
         "urdf-pinv": "the URDF's Jacobian", "urdf-dls": "the URDF's Jacobian",
         "mujoco-pinv": "the simulator's Jacobian (ground truth)"}


# ---------------------------------------------------------------------------------------------- controllers
def make_controllers(plant, net, urdf: Path, wanted, forward_net=None, position_net=None,
                     response=None) -> tuple[dict, list[str]]:
    """The controllers named in ``wanted`` ({name: controller}) and notes on any that had to be skipped (``forward``
    and ``corrected`` need ``forward_net``, ``position`` needs ``position_net``; without them they are left out).
    ``response``: the run's joint response for ``position`` (None: sensed now, :func:`position_controller`)."""
    from cortex_ik.controllers import CorrectedController, DirectController, ForwardModelController
    from cortex_ik.plant_reach import position_controller, simulator_controller, urdf_controller

    out, skipped, why = {}, [], ""
    for name in wanted:
        if name == "direct":
            out[name] = DirectController(net)
        elif name == "forward":
            if forward_net is not None:
                out[name] = ForwardModelController(forward_net)
        elif name == "corrected":
            if forward_net is not None:
                out[name] = CorrectedController(net, forward_net)
        elif name == "position":
            if position_net is not None:
                out[name] = position_controller(plant, position_net, response)
        elif name in ("urdf-pinv", "urdf-dls"):
            try:
                out[name] = urdf_controller(plant, urdf, name.split("-")[1])
            except ValueError as exc:  # the URDF does not describe this plant's fingers: no URDF baseline
                skipped.append(name)
                why = " ".join(str(exc).split())
        else:
            out[name] = simulator_controller(plant)
    notes = [f"{' and '.join(skipped)} skipped, as {Path(urdf).name} does not describe this plant's fingers "
             f"({why}); name a URDF with --urdf"] if skipped else []
    return out, notes


def parse_controllers(text: str | None) -> list[str]:
    """``--controllers a,b`` → names in table order (default every controller)."""
    if text is None:
        return list(CONTROLLERS)
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in CONTROLLERS]
    if bad or not names:
        raise ValueError(f"--controllers: expected names among {', '.join(CONTROLLERS)}, got {text!r}")
    if "direct" not in names:
        raise ValueError("--controllers: the learned map 'direct' must be among them (the baselines sit beside it)")
    return [n for n in CONTROLLERS if n in names]


class _JacobianReads:
    """Counts calls of the plant's simulator Jacobian (``raw.site_jacobian``), whoever makes them."""

    def __init__(self, raw):
        self.calls = 0
        original = getattr(raw, "site_jacobian", None)
        if original is None:
            return

        def counted(*args, **kwargs):
            self.calls += 1
            return original(*args, **kwargs)

        raw.site_jacobian = counted  # an instance attribute: the controllers look it up at call time


# ---------------------------------------------------------------------------------------------- measures
def _stats(err_mm: torch.Tensor) -> dict:
    """Mean, max and the share within each tolerance of (N,) errors, mm."""
    e = err_mm.double()
    out = {"mean_mm": float(e.mean()), "max_mm": float(e.max()), "sd_mm": float(e.std(unbiased=False))}
    for tol in WITHIN_MM:
        out[f"within_{tol:g}_mm_pct"] = 100.0 * float((e <= tol).double().mean())
    return out


def _finite_mean(values) -> float:
    arr = np.asarray(values, dtype=np.float64)
    arr = arr[np.isfinite(arr)]
    return float(arr.mean()) if arr.size else float("nan")


def kinematics_of(t: np.ndarray, x: np.ndarray) -> dict:
    """Speed-profile and path measures of (T, N, 3) fingertip paths sampled at (T,) times (the movement part)."""
    peaks = [metrics.speed_peaks(t, x[:, b]) for b in range(x.shape[1])]
    paths = [metrics.path_curvature(x[:, b]) for b in range(x.shape[1])]
    ratio = [p["time_to_peak_ratio"] for p in peaks]
    curv = [p["max_deviation_pct"] for p in paths]
    finite = np.asarray(ratio, dtype=np.float64)
    finite = finite[np.isfinite(finite)]
    return {
        "single_peaked_pct": 100.0 * float(np.mean([p["single_peaked"] for p in peaks])),
        "n_peaks": [int(p["n_peaks"]) for p in peaks],
        "time_to_peak_ratio_mean": _finite_mean(ratio),
        "time_to_peak_ratio_sd": float(finite.std()) if finite.size else float("nan"),
        "curvature_pct_mean": _finite_mean(curv),
        "curvature_pct_max": float(np.nanmax(curv)) if np.isfinite(curv).any() else float("nan"),
        "duration_s_mean": _finite_mean([p["duration_s"] for p in peaks]),
    }


def measure(closed, open_, f: int, blind=None) -> dict:
    """One finger's numbers from a closed-loop and an open-loop batch of reaches (:class:`PlantReach`), and from a
    closed loop without vision (``blind``, on the run's position model; None: not measured)."""
    end = closed.end_index
    after = _after(closed)
    t = closed.t[: end + 1].cpu().numpy()
    x = closed.x[: end + 1, :, f].cpu().numpy()  # (T, 18, 3) the movement part
    return {
        "end": _stats(closed.error_mm[:, f]),
        "after": _stats(after[:, f]),
        "open_loop": _stats(open_.error_mm[:, f]),
        "peak_speed_mps_mean": float(closed.peak_speed[:, f].mean()),
        "peak_speed_mps_max": float(closed.peak_speed[:, f].max()),
        **kinematics_of(t, x),
        "error_mm": closed.error_mm[:, f].tolist(),
        "error_after_mm": after[:, f].tolist(),
        "open_loop_error_mm": open_.error_mm[:, f].tolist(),
        **({} if blind is None else {"without_vision": _stats(_after(blind)[:, f]),
                                     "without_vision_error_mm": _after(blind)[:, f].tolist()}),
    }


def _after(reach) -> torch.Tensor:
    """A closed loop's errors ``after_s`` after the movement (at its end without ``after_s``), mm."""
    return reach.error_after_mm if reach.error_after_mm is not None else reach.error_mm


def evaluate(ev, name: str, controller, reads: _JacobianReads, position_net=None) -> tuple[dict, object, dict]:
    """Closed loop (with ``after_s``) and open loop of every finger's 18 targets, and with ``position_net`` the
    closed loop without vision on it (``reach_plant(..., internal_model=...)``): (rows by tip, closed, timing)."""
    from cortex_ik.plant_reach import reach_plant

    raw = ev.plant.raw
    wall0, calls0 = time.perf_counter(), reads.calls
    steps0, phys0, sense0 = int(raw.physics_steps), float(raw.physics_seconds), float(getattr(raw, "sense_seconds", 0))
    closed = reach_plant(ev.plant, controller, ev.targets, settings=ev.settings, start_state=ev.start_state,
                         after_s=ev.after_s)
    open_ = reach_plant(ev.plant, controller, ev.targets, settings=ev.settings, start_state=ev.start_state,
                        open_loop=True)
    blind = None if position_net is None else reach_plant(
        ev.plant, controller, ev.targets, settings=ev.settings, start_state=ev.start_state, after_s=ev.after_s,
        internal_model=position_net)
    wall = time.perf_counter() - wall0
    steps = (int(raw.physics_steps) - steps0) * int(raw.batch)  # instance-steps
    inside = float(raw.physics_seconds) - phys0
    sensing = float(getattr(raw, "sense_seconds", 0.0)) - sense0
    timing = {"wall_s": wall, "physics_steps": steps, "physics_seconds": inside, "sense_seconds": sensing,
              "physics_steps_per_s": steps / max(inside, 1e-12), "physics_share": inside / max(wall, 1e-12),
              "mujoco_share": (inside + sensing) / max(wall, 1e-12),
              "simulator_jacobian_calls": reads.calls - calls0}
    rows = {tip: {"controller": name, "tip": tip, "reads": READS[name],
                  "simulator_jacobian_calls": timing["simulator_jacobian_calls"], **measure(closed, open_, f, blind)}
            for f, tip in enumerate(ev.plant.tips)}
    return rows, closed, timing


# ---------------------------------------------------------------------------------------------- kinematic finger
def kinematic_finger(urdf: Path, tip: str, base: str, kinematic_run: Path | None):
    """(finger, controller, label) of the kinematic column, or (None, None, why) when there is none."""
    from cortex_ik.checkpoint import hand_and_net
    from cortex_ik.controllers import DirectController, PinvController
    from cortex_ik.hand import Hand

    if kinematic_run is not None:
        path = Path(kinematic_run)
        path = path / "checkpoint.pt" if path.is_dir() else path
        ckpt = load_checkpoint(path)
        if plant_kind(ckpt) != "urdf":
            raise ValueError(f"--kinematic-run: {str(path)!r} was trained on a {plant_kind(ckpt)} plant; expected a "
                             "kinematic (URDF) run")
        hand, net, _ = hand_and_net(ckpt)
        if tip not in hand.tips:
            raise ValueError(f"--kinematic-run: {str(path)!r} has no finger {tip!r} (it has {', '.join(hand.tips)})")
        f = hand.tips.index(tip)
        own = net.finger(f).eval().requires_grad_(False)
        return hand.fingers[f], DirectController(own), f"the learned map of {_display_path(path)}"
    try:
        hand = Hand(urdf, [tip], base=base, dtype=torch.float64)
    except ValueError:
        try:
            hand = Hand(urdf, [tip], dtype=torch.float64)
        except ValueError:
            return None, None, f"{Path(urdf).name} has no finger {tip!r}; name a URDF with --urdf"
    finger = hand.fingers[0]
    return finger, PinvController(finger), f"the pseudoinverse of {Path(urdf).name}"


@torch.no_grad()
def kinematic_reach(finger, controller, names: list[str], theta0: torch.Tensor, x0: torch.Tensor,
                    target: torch.Tensor, settings, *, until_s: float = 0.0) -> dict:
    """The kinematic finger's reach of the physics reach's displacement, from the sensed start joints.

    Args:
        names: the physics finger's sensed joint names; theta0: (W_f,) their start values, rad.
        x0, target: (3,) the physics finger's sensed start fingertip and its target, metres.
        until_s: the settled finger's posture is held (repeated every ``settings.dt``) up to this time.

    Raises:
        ValueError: a sensed joint that the kinematic finger does not have.
    """
    from cortex_ik import protocol
    from cortex_ik.reach import reach

    missing = [n for n in names if n not in finger.joint_names]
    if missing:
        raise ValueError(f"kinematic finger: no joint {missing[0]!r} of the physics finger")
    q0 = protocol.default_start(finger).to(torch.float64).clone()
    for n, v in zip(names, theta0.tolist(), strict=True):
        q0[finger.joint_names.index(n)] = v
    q0 = finger.clamp(q0)
    p0 = finger.fk(q0)  # (3,)
    goal = p0 + (target - x0).to(p0)  # the same displacement: frames and start fingertips may differ slightly
    res = reach(finger, controller, goal[None], q0, settings=settings, submovements=0)
    order = [finger.joint_names.index(n) for n in names]
    t, theta, x = res.t.numpy(), res.q[:, 0][:, order].numpy(), res.x[:, 0].numpy()
    peak = float(metrics.tip_speed(t, x).max())
    settled = float(t[-1])
    extra = max(0, round((until_s - settled) / settings.dt))
    if extra:
        t = np.concatenate([t, settled + settings.dt * np.arange(1, extra + 1)])
        theta = np.concatenate([theta, np.repeat(theta[-1:], extra, axis=0)])
        x = np.concatenate([x, np.repeat(x[-1:], extra, axis=0)])
    return {"t": t, "theta": theta, "x": x, "error_mm": float(res.error_mm[0]), "settled_s": settled,
            "start_offset_mm": float((p0 - x0.to(p0)).norm()) * 1000.0, "peak_speed_mps": peak}


# ---------------------------------------------------------------------------------------------- figure
def _short(name: str) -> str:
    """``rh_FFJ3`` → ``FFJ3``, ``rh_A_FFJ0`` → ``FFJ0`` (figure labels only)."""
    for prefix in ("rh_A_", "lh_A_", "rh_", "lh_", "A_"):
        if name.startswith(prefix):
            return name[len(prefix):]
    return name


def coupled_rows(command_map: np.ndarray) -> list[int]:
    """Commands that move several joints (a tendon, e.g. Shadow's J0 = J1 + J2); every command when none does."""
    rows = [u for u in range(command_map.shape[0]) if np.count_nonzero(np.abs(command_map[u]) > 1e-12) > 1]
    return rows or list(range(command_map.shape[0]))


def figure(physics: dict, kin: dict | None, *, joint_names, command_names, command_map, end_s: float,
           titles: tuple[str, str], kin_note: str = ""):
    """Panels A–C (joints, transmission, fingertip speed) of one reach, physics left, kinematics right.

    Args:
        physics, kin: ``t`` (T,), ``theta`` (T, W_f) joints in ``joint_names`` order, ``x`` (T, 3), ``error_mm``,
            and for physics ``commands`` (T, U_f) and ``error_end_mm``; ``kin`` None: no kinematic column.
        command_map: (U_f, W_f) the finger's transmission.
        end_s: the end of the movement (dotted line).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 2, figsize=(12, 10), sharex=True, layout="constrained")
    rows = coupled_rows(command_map)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    joint_colour = {j: colours[j % len(colours)] for j in range(len(joint_names))}
    for col, data in enumerate((physics, kin)):
        ax_a, ax_b, ax_c = axes[:, col]
        ax_a.set_title(titles[col], fontsize=10)
        if data is None:
            for ax in (ax_a, ax_b, ax_c):
                ax.text(0.5, 0.5, kin_note or "no kinematic finger", ha="center", va="center", wrap=True,
                        transform=ax.transAxes, fontsize=9)
            continue
        t, theta = data["t"], data["theta"]
        for j, name in enumerate(joint_names):
            ax_a.plot(t, np.degrees(theta[:, j]), color=joint_colour[j], lw=1.4, label=_short(name))
        ax_a.set_ylabel("joint angle (°)")
        ax_a.legend(fontsize=8, ncol=len(joint_names))
        for k, u in enumerate(rows):
            coefs = command_map[u]
            used = [j for j in range(len(joint_names)) if abs(coefs[j]) > 1e-12]
            combo = theta @ coefs  # (T,) what the transmission makes of the joints
            terms = " + ".join(("" if abs(coefs[j] - 1) < 1e-12 else f"{coefs[j]:g}·") + _short(joint_names[j])
                               for j in used)
            colour = ("k", "0.35", "0.6")[k % 3] if len(used) > 1 else joint_colour[used[0]]
            if "commands" in data:
                ax_b.plot(t, np.degrees(data["commands"][:, u]), color=colour, lw=2.2, alpha=0.6,
                          label=f"{_short(command_names[u])} command")
                ax_b.plot(t, np.degrees(combo), color=colour, lw=1.0, ls="--", label=f"sensed {terms}")
            else:
                ax_b.plot(t, np.degrees(combo), color=colour, lw=1.0, ls="--",
                          label=f"{terms} (what a {_short(command_names[u])} tendon would read)")
            if len(used) > 1:
                for j in used:
                    ax_b.plot(t, np.degrees(theta[:, j]), color=joint_colour[j], lw=1.2, label=_short(joint_names[j]))
        ax_b.set_ylabel("angle (°)")
        ax_b.legend(fontsize=7, ncol=2)
        speed = metrics.tip_speed(t, data["x"]) * 1e3
        ax_c.plot(t, speed, color="tab:green", lw=1.5)
        ax_c.set_ylabel("fingertip speed (mm/s)")
        ax_c.set_xlabel("time (s)")
        if "error_end_mm" in data:
            text = (f"error {fmt(data['error_end_mm'], 4)} mm at {end_s:g} s, {fmt(data['error_mm'], 4)} mm at "
                    f"{t[-1]:g} s")
        else:
            text = f"final error {fmt(data['error_mm'], 4)} mm (settled at {data['settled_s']:.2f} s, then held)"
        ax_c.text(0.98, 0.92, text, ha="right", va="top", transform=ax_c.transAxes, fontsize=8)
        for ax in (ax_a, ax_b, ax_c):
            ax.axvline(end_s, color="0.6", ls=":", lw=1)
    for ax, letter in zip(axes[:, 0], "ABC", strict=True):
        ax.text(-0.08, 1.02, letter, transform=ax.transAxes, fontsize=13, weight="bold", va="bottom")
    fig.suptitle("One reach (first finger, target 1): A joint angles, B the transmission (each command against the "
                 "joints it drives), C fingertip speed; dotted: end of the movement", fontsize=10)
    return fig


# ---------------------------------------------------------------------------------------------- report
def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|",
            *("| " + " | ".join(str(c) for c in row) + " |" for row in rows)]


def _pct(value: float) -> str:
    return "n/a" if not math.isfinite(value) else f"{value:.0f} %"


def render(res: dict) -> str:
    """``physics.md`` from :func:`run`'s result."""
    s, p = res["settings"], res["plant"]
    after = fmt(s["after_s"], 2)
    lines = [
        "# Physics: the learned map beside the model-based baselines in MuJoCo", "",
        f"Made by `{res['command']}` on {res['generated']}. Checkpoint `{res['checkpoint']}`; plant "
        f"`{p['path']}` (sha256 `{p['sha256'][:12]}`, MuJoCo {p['mujoco']}), base `{p['base']}`, "
        f"{len(p['tips'])} finger(s), 18 targets each ({', '.join(sorted(set(res['target_kinds'])))}).", "",
        f"Loop (`reach_plant`, the evaluator's settings): control period {fmt(s['control_period_s'] * 1e3, 1)} ms = "
        f"{s['physics_steps_per_command']} physics steps of {fmt(s['timestep_s'] * 1e3, 2)} ms; GO g0 = "
        f"{s['g0']:g}/s, β = {s['beta']:g} s²"
        + (f"; the fingertip seen {fmt(s['lead_s'] * 1e3, 0)} ms ahead along its sensed velocity" if s.get("lead_s")
           else "")
        + f"; movement {s['max_duration']:g} s, then {after} s more with the loop still on; open loop: "
        f"{s['open_loop_duration']:g} s planned once, read {s['open_loop_settle_s']:g} s later. Errors: "
        "fingertip–target distance, mm.", "",
        "What reads ground truth: the sensed fingertips are MuJoCo's site positions (the simulator's truth, as a "
        "camera would report them) and the sensed joints its joint angles; the `mujoco-pinv` baseline also reads "
        "the simulator's own Jacobian at the current state; the `urdf-*` baselines read the URDF's Jacobian at the "
        "sensed joints; the learned controller (`direct`) reads only sensing. The column *sim. J reads* counts the "
        "calls of the simulator's Jacobian during each controller's reaches.", "",
    ]
    lines += [f"Note: {n}." for n in res["notes"]]
    if res["notes"]:
        lines.append("")
    lines += ["## Reach error (mm)", ""]
    rows = []
    blind = all("without_vision" in r for r in res["rows"])
    for r in res["rows"]:
        e, a, o = r["end"], r["after"], r["open_loop"]
        rows.append([r["tip"], r["controller"], fmt(e["mean_mm"], 4), fmt(e["max_mm"], 4),
                     _pct(e["within_0.1_mm_pct"]), _pct(e["within_0.05_mm_pct"]), fmt(a["mean_mm"], 4),
                     fmt(a["max_mm"], 4), _pct(a["within_0.1_mm_pct"]), _pct(a["within_0.05_mm_pct"]),
                     fmt(o["mean_mm"], 3),
                     *([fmt(r["without_vision"]["mean_mm"], 4), fmt(r["without_vision"]["max_mm"], 4)] if blind
                       else []),
                     r["simulator_jacobian_calls"]])
    lines += _table(["finger", "controller", "end mean", "end max", "end ≤ 0.1", "end ≤ 0.05", f"+{after} s mean",
                     f"+{after} s max", f"+{after} s ≤ 0.1", f"+{after} s ≤ 0.05", "open loop mean",
                     *([f"no vision +{after} s mean", f"no vision +{after} s max"] if blind else []),
                     "sim. J reads"], rows)
    if blind:
        lines += ["", "No vision: the closed loop sees each fingertip where the run's position model (babbled "
                  "alongside, x ≈ P(θ) of the sensed joints) puts it, `reach_plant(..., internal_model=P)`; the "
                  f"error is the sensed fingertip's, {after} s after the movement."]
    lines += ["", "## Kinematics of the movement (t ≤ "
              f"{s['max_duration']:g} s)", "",
              "Peak speed: largest fingertip speed, mean over the 18 reaches. Single-peaked: share of speed profiles "
              "with one peak above 10 % of the maximum (`metrics.speed_peaks`); time to peak: over the movement's "
              "duration, 10 % to 10 % of peak speed (0.5 = symmetric bell); curvature: max perpendicular deviation "
              "from the straight start→end line over its length (`metrics.path_curvature`).", ""]
    rows = [[r["tip"], r["controller"], fmt(r["peak_speed_mps_mean"], 4), _pct(r["single_peaked_pct"]),
             f"{fmt(r['time_to_peak_ratio_mean'])} ± {fmt(r['time_to_peak_ratio_sd'])}",
             fmt(r["curvature_pct_mean"], 2), fmt(r["curvature_pct_max"], 2)] for r in res["rows"]]
    lines += _table(["finger", "controller", "peak speed m/s", "single-peaked", "time to peak / duration",
                     "curvature % mean", "curvature % max"], rows)
    t = res["timing"]
    lines += ["", "## Physics speed", "",
              "Instance-steps: physics steps × instances (18 per finger's targets, all fingers at once). Inside "
              "MuJoCo: the rollout calls that step the physics (`physics_seconds`); sensing adds one sensor-only "
              "rollout per control step.", ""]
    rows = [[name, f"{v['physics_steps']:,}", f"{v['physics_steps_per_s']:,.0f}", fmt(v["wall_s"], 2),
             _pct(100 * v["physics_share"]), _pct(100 * v["mujoco_share"])] for name, v in t["controllers"].items()]
    rows.append(["whole script", f"{t['physics_steps']:,}", f"{t['physics_steps_per_s']:,.0f}", fmt(t["wall_s"], 2),
                 _pct(100 * t["physics_share"]), _pct(100 * t["mujoco_share"])])
    lines += _table(["controller", "instance-steps", "steps/s inside MuJoCo", "wall s", "stepping share",
                     "stepping + sensing share"], rows)
    fig = res["figure"]
    lines += ["", "## One reach: physics against kinematics", "", "![one reach](fig_physics_reach.png)", "",
              f"First finger `{fig['tip']}`, target 1, the learned map in physics (left; final error "
              f"{fmt(fig['physics_error_mm'], 4)} mm, peak speed {fmt(fig['physics_peak_speed_mps'], 4)} m/s) beside "
              f"{fig['kinematic']} (right) from the same sensed start joints"]
    if fig.get("kinematic_error_mm") is not None:
        lines[-1] += (f" and the same displacement (final error {fmt(fig['kinematic_error_mm'], 4)} mm, peak speed "
                      f"{fmt(fig['kinematic_peak_speed_mps'], 4)} m/s; the kinematic start fingertip is "
                      f"{fmt(fig['start_offset_mm'], 4)} mm from the sensed one)")
    lines[-1] += "."
    return "\n".join(lines) + "\n"


def print_table(res: dict) -> None:
    after = f"+{res['settings']['after_s']:g}s"
    blind = all("without_vision" in r for r in res["rows"])
    print(f"{'finger':<10} {'controller':<12} {'end mm':>8} {after + ' mm':>9} {'≤0.1':>5} {'open mm':>8} "
          + (f"{'blind mm':>8} " if blind else "") + f"{'peak m/s':>8} {'1-peak':>6} {'t-peak':>6} {'curv %':>6}")
    for r in res["rows"]:
        print(f"{r['tip']:<10} {r['controller']:<12} {r['end']['mean_mm']:>8.4f} {r['after']['mean_mm']:>9.4f} "
              f"{r['after']['within_0.1_mm_pct']:>4.0f}% {r['open_loop']['mean_mm']:>8.3f} "
              + (f"{r['without_vision']['mean_mm']:>8.4f} " if blind else "") +
              f"{r['peak_speed_mps_mean']:>8.4f} {r['single_peaked_pct']:>5.0f}% "
              f"{r['time_to_peak_ratio_mean']:>6.3f} {r['curvature_pct_mean']:>6.2f}")
    t = res["timing"]
    print(f"physics: {t['physics_steps']:,} instance-steps, {t['physics_steps_per_s']:,.0f}/s inside MuJoCo, "
          f"{100 * t['physics_share']:.0f} % of the wall time ({t['wall_s']:.1f} s)")
    for n in res["notes"]:
        print(f"note: {n}")


# ---------------------------------------------------------------------------------------------- run
def _display_path(path) -> str:
    path = Path(path)
    try:
        return str(path.resolve().relative_to(REPO))
    except ValueError:
        return str(path)


def run(path: Path, out: Path, *, urdf: Path = DEFAULT_URDF, kinematic_run: Path | None = None,
        mjcf: Path | None = None, controllers=None, progress: bool = True, command: str = "") -> dict:
    """Evaluate a MuJoCo checkpoint; write ``physics.json``, ``physics.md`` and ``fig_physics_reach.png``.

    Raises:
        ValueError: a missing, corrupt or non-MuJoCo checkpoint, a changed model file, bad options.
    """
    from tqdm import tqdm

    from cortex_ik import plant_reach
    from cortex_ik.mujoco_plant import require_mujoco
    from cortex_ik.training import PlantEvaluator

    begin = time.perf_counter()
    wanted = parse_controllers(controllers)
    ckpt = load_checkpoint(path)
    kind = plant_kind(ckpt)
    if kind != "mujoco":
        what = "a URDF (kinematic) hand" if kind == "urdf" else f"a {kind} plant"
        raise ValueError(f"checkpoint: {str(path)!r} was trained on {what}; eval/physics.py needs a MuJoCo "
                         "checkpoint (train/babble.py --mjcf FILE)")
    mujoco = require_mujoco()
    plant, net = plant_and_net(ckpt, path=mjcf, batch=18)
    net.eval().requires_grad_(False)
    cfg = ckpt.get("config") or {}
    ev = PlantEvaluator(plant, **({"after_s": float(cfg["after_s"])} if "after_s" in cfg else {}))
    raw = ev.plant.raw
    # The figure's kinematic finger first, so a bad --kinematic-run fails before the long evaluation.
    finger, kin_ctrl, kin_label = kinematic_finger(Path(urdf), ev.plant.tips[0], raw.base, kinematic_run)
    reads = _JacobianReads(raw)
    from cortex_ik.checkpoint import plant_forward_net, plant_joint_response, plant_position_net

    fnet = plant_forward_net(ckpt, plant)
    pnet = plant_position_net(ckpt, plant)  # None for runs saved before it: no "without vision" column
    if pnet is not None:
        pnet.eval().requires_grad_(False)
    ctrls, notes = make_controllers(ev.plant, net, Path(urdf), wanted,
                                    forward_net=None if fnet is None else fnet.eval().requires_grad_(False),
                                    position_net=pnet, response=plant_joint_response(ckpt, plant))
    rows, timing, closed_direct = [], {}, None
    bar = tqdm(list(ctrls.items()), desc="controllers", unit="ctrl", disable=not progress, file=sys.stderr)
    for name, ctrl in bar:
        bar.set_postfix_str(name)
        by_tip, closed, timing[name] = evaluate(ev, name, ctrl, reads, pnet)
        rows.append(by_tip)
        if name == "direct":
            closed_direct = closed
    bar.close()
    table = [r[tip] for tip in ev.plant.tips for r in rows]  # finger-major, controllers in order

    # One reach, physics against kinematics: the first finger, target 1, the learned map.
    settings = ev.settings
    dt = float(raw.control_period)
    f, b = 0, 0
    w = int(ev.plant.proprio_mask[f].sum())
    u = int(ev.plant.command_mask[f].sum())
    names = ev.plant.finger_proprio_names[f]
    cmap = ev.plant.command_map()[f, :u, :w].cpu().numpy()  # (U_f, W_f)
    phys = {"t": closed_direct.t.cpu().numpy(), "theta": closed_direct.theta[:, b, f, :w].cpu().numpy(),
            "x": closed_direct.x[:, b, f].cpu().numpy(), "commands": closed_direct.commands[:, b, f, :u].cpu().numpy(),
            "error_mm": float(_after(closed_direct)[b, f]),
            "error_end_mm": float(closed_direct.error_mm[b, f])}
    tip = ev.plant.tips[f]
    kin = None
    if finger is not None:
        try:
            kin = kinematic_reach(finger, kin_ctrl, names, closed_direct.theta[0, b, f, :w], closed_direct.x[0, b, f],
                                  ev.targets[b, f], settings.with_options(dt=dt), until_s=float(phys["t"][-1]))
        except ValueError as exc:
            kin_label = " ".join(str(exc).split())
            finger = None
    fig = figure(phys, kin, joint_names=names, command_names=ev.plant.finger_command_names[f], command_map=cmap,
                 end_s=settings.max_duration, kin_note=kin_label,
                 titles=(f"physics: MuJoCo {Path(raw.path).name}, learned map",
                         f"kinematics: {kin_label}" if kin is not None else "kinematics"))
    if kin is None:
        notes.append(f"the figure has no kinematic column ({kin_label})")
    fig_info = {"tip": tip, "target": 1, "kinematic": kin_label if kin is not None else "no kinematic finger",
                "physics_error_mm": phys["error_end_mm"], "physics_error_after_mm": phys["error_mm"],
                "physics_peak_speed_mps": float(closed_direct.peak_speed[b, f]),
                "kinematic_error_mm": None if kin is None else kin["error_mm"],
                "kinematic_peak_speed_mps": None if kin is None else kin["peak_speed_mps"],
                "start_offset_mm": None if kin is None else kin["start_offset_mm"]}

    wall = time.perf_counter() - begin
    steps = int(raw.physics_steps) * int(raw.batch)
    inside, sensing = float(raw.physics_seconds), float(getattr(raw, "sense_seconds", 0.0))
    record = ckpt.get("plant") or {}
    res = {
        "command": command or f"python eval/{PROG}",
        "generated": time.strftime("%Y-%m-%d %H:%M"),
        "checkpoint": _display_path(path),
        "plant": {"path": _display_path(raw.path), "sha256": str(record.get("sha256") or raw.sha256),
                  "base": raw.base, "tips": list(ev.plant.tips), "commands": list(ev.plant.command_names),
                  "sensed_joints": list(ev.plant.proprio_names), "mujoco": str(mujoco.__version__)},
        "settings": {"control_period_s": dt, "timestep_s": float(raw.timestep),
                     "physics_steps_per_command": int(raw.physics_steps_per_command), "g0": float(settings.g0),
                     "beta": float(settings.beta), "max_duration": float(settings.max_duration),
                     "open_loop_duration": float(settings.open_loop_duration),
                     "open_loop_settle_s": float(plant_reach.OPEN_LOOP_SETTLE_S), "after_s": float(ev.after_s),
                     "lead_s": getattr(plant_reach, "LEAD_S", None),
                     "settle_speed": float(settings.settle_speed), "tol_mm": float(settings.tol_mm)},
        "urdf": _display_path(urdf),
        "controllers": list(ctrls),
        "reads": {n: READS[n] for n in ctrls},
        "notes": notes,
        "target_kinds": sorted({p for planes in ev.planes for p in planes}),
        "targets": ev.targets,
        "rows": table,
        "timing": {"controllers": timing, "wall_s": wall, "physics_steps": steps, "physics_seconds": inside,
                   "sense_seconds": sensing, "physics_steps_per_s": steps / max(inside, 1e-12),
                   "physics_share": inside / max(wall, 1e-12), "mujoco_share": (inside + sensing) / max(wall, 1e-12)},
        "figure": fig_info,
    }
    res["target_kinds"] = ["the paper's centre-out targets" if k != "posture" else "sensed postures"
                           for k in res["target_kinds"]]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "physics.json", res)
    write_text(out / "physics.md", render(res))
    save_figure(fig, out / "fig_physics_reach.png")
    return res


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    p = ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    add_io_arguments(p, out_default="report")
    p.add_argument("--urdf", type=Path, default=DEFAULT_URDF,
                   help="URDF of the plant's fingers for the urdf-pinv/urdf-dls baselines and the kinematic column "
                        "(default robots/shadow_hand.urdf)")
    p.add_argument("--kinematic-run", type=Path, default=None, metavar="DIR",
                   help="a kinematic (URDF) run whose learned map drives the figure's kinematic finger (default: "
                        "the URDF's pseudoinverse)")
    p.add_argument("--mjcf", type=Path, default=None, metavar="FILE.xml",
                   help="the model file, if it moved (its sha256 must be the checkpoint's)")
    p.add_argument("--controllers", default=None, metavar="NAMES",
                   help=f"comma-separated subset of {','.join(CONTROLLERS)} (default all; direct is always needed)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    command = shlex.join(["python", f"eval/{PROG}", *argv])
    res = run(checkpoint_path(args), args.out, urdf=args.urdf, kinematic_run=args.kinematic_run, mjcf=args.mjcf,
              controllers=args.controllers, progress=not args.no_progress, command=command)
    print_table(res)
    print(f"{PROG}: {len(res['rows'])} finger × controller rows -> {args.out / 'physics.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main, PROG))
