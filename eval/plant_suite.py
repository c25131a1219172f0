"""Hidden targets and perturbations in a command plant: ``python eval/plant_suite.py --run R --out DIR``.

For a checkpoint of ``train/babble.py --mjcf`` or ``--plant`` (the plant is re-created from it, sha256-checked):

* **hidden targets** — ``--hidden N`` (default 200) command vectors drawn uniformly over every command's range
  (seed ``--seed``), held 2 s; their sensed fingertips are targets that the plant can reach by construction,
  spread over the whole workspace rather than around the start. Every finger reaches its own from the start state,
  closed loop, 3 s (:func:`cortex_ik.plant_reach.reach_plant`). Where the run babbled a position model of the
  sensed joints (``--position-model``, the default), the same targets are also reached without vision, the loop
  closed on that model (``reach_plant(..., internal_model=P)``).
* **corrective submovements** — every hidden-target reach above (and below) may make up to 4 by default, as
  :func:`cortex_ik.plant_reach.reach_plant` does with a memory (``--submovements N``: up to N, 0: one movement): a
  finger seen farther than 0.01 mm from its target after the movement moves its commands to those of the
  remembered command vector whose fingertip lay nearest the target, then closes the loop again. The memory is the
  one the run babbled (:func:`cortex_ik.checkpoint.babbled_posture_memory`); a run saved before 2026-12-24 has none
  and reaches in one movement by default, and ``--submovements N`` (or ``--memory sensed``) senses one
  (:func:`cortex_ik.plant_reach.plant_posture_memory`).
* **fingers that touch at the target** — in a MuJoCo plant, which fingers of each hidden command vector touch
  another finger when it is held (:func:`target_contacts`), and every hidden-target table's fingertips split by it
  (``hidden_by_contact``): a target that contact forces between the fingers help hold, against one a finger holds
  alone.
* **one finger at a time** — with ``--each-finger``, the same command vectors finger by finger: only that finger's
  commands are drawn (the others hold their start), so its target and its reach are made with no other finger
  moving, and no finger touches another that the draw moved. Set beside the table above, it tells the misses that
  come from fingers meeting each other from the rest.
* **perturbations** — the evaluation's 18 targets per finger (:class:`cortex_ik.training.PlantEvaluator`) with
  vision delayed 50 and 100 ms, Gaussian vision noise 0.5 mm, the seen displacement rotated 20°, and the second
  command of the first finger locked at its start (for the Shadow hand rh_A_FFJ3). Under delay or noise the
  efference copy runs the commands through each finger's servo lag, measured from a step response
  (:func:`cortex_ik.plant_reach.measure_lag`), as eval/reach.py does.

Each is measured for the learned map, the learned forward model inverted (``forward``, if the run babbled one), G
corrected by that model (``corrected``, G + A⁺(I − A G)), the run's position model of the sensed joints
carried onto the commands through the joints' response learned from sensing and pseudo-inverted (``position``,
:func:`cortex_ik.plant_reach.position_controller`, where the run babbled one), and, where the URDF (``--urdf``,
default robots/shadow_hand.urdf) has the plant's joints, the URDF pseudoinverse mapped onto the actuators, and in a
MuJoCo plant the simulator's own Jacobian at each state mapped onto them (``mujoco-pinv``,
:func:`cortex_ik.plant_reach.simulator_controller`: the model-based reference, which knows the posture the plant is
in exactly). The suite also reports how far the hidden targets' fingertips move while their own command vectors are
held 1 s longer (:func:`held_drift`). Writes ``DIR/plant_suite.json`` and ``DIR/plant_suite.md``. Errors are read
from the sensed fingertips (a simulator's ground truth).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import torch  # noqa: E402

from _common import (  # noqa: E402
    ArgumentParser,
    add_io_arguments,
    check_hold_gain,
    checkpoint_path,
    fmt,
    run_cli,
    write_json,
    write_text,
)

PROG = "plant_suite.py"
DEFAULT_URDF = Path(__file__).resolve().parent.parent / "robots" / "shadow_hand.urdf"


def _stats(err: torch.Tensor, made: torch.Tensor | None = None) -> dict:
    """Mean, max, shares within 0.01/0.1/0.5 mm and count of the errors; with ``made``, the submovements made."""
    err = err.reshape(-1).double()
    within = {f"within_{str(tol).replace('.', '_')}_mm": float((err <= tol).double().mean())
              for tol in (0.01, 0.1, 0.5)}
    out = {"mean_mm": float(err.mean()), "max_mm": float(err.max()), **within, "n": int(err.numel())}
    if made is not None:
        out["submovements_made"] = int(made.sum())
    return out


def _drawn(plant, n: int, seed: int):
    """(plant of batch n, its start state, (n, F, U) command vectors drawn uniformly over every command's range)."""
    p = plant.with_batch(n)
    p.reset()
    gen = torch.Generator().manual_seed(seed)
    lo, hi = p.command_lower, p.command_upper
    u = torch.rand(n, *lo.shape, generator=gen, dtype=torch.float64).to(lo)
    return p, p.get_state(), (lo + u * (hi - lo)) * p.command_mask


def _held(plant, n: int, seed: int):
    """(plant of batch n, its start state, :func:`_drawn`'s command vectors, their sensed fingertips (n, F, 3)), the
    vectors held 2 s from the start: the hidden targets, and the plant left holding them."""
    p, start, drawn = _drawn(plant, n, seed)
    p.apply(drawn, 2.0)
    return p, start, drawn, p.sense()[1]


def hidden_targets(plant, n: int, seed: int):
    """(state, targets (n, F, 3)) — the sensed fingertips of n random command vectors, and the start state."""
    p, start, _, targets = _held(plant, n, seed)
    p.set_state(start)
    return p, start, targets


def hidden_targets_each(plant, n: int, seed: int):
    """(state, [targets (n, F, 3) per finger]) — :func:`hidden_targets`' command vectors finger by finger: for
    finger f only its own commands are the drawn ones (the others hold their start), and the targets are the sensed
    fingertips after 2 s (the other fingers' their start ones)."""
    p, start, drawn = _drawn(plant, n, seed)
    held = p.start.expand(drawn.shape) * p.command_mask  # (n, F, U) the start commands
    per = []
    for f in range(p.n_fingers):
        commands = held.clone()
        commands[:, f] = drawn[:, f]
        p.apply(commands, 2.0)
        per.append(p.sense()[1])
        p.set_state(start)
    return p, start, per


#: Seconds the hidden targets' own command vectors are held on after their fingertips are sensed, for
#: :func:`held_drift`.
DRIFT_S = 1.0


def held_drift(plant, n: int, seed: int, seconds: float = DRIFT_S) -> torch.Tensor:
    """(n, F) mm: how far each of :func:`hidden_targets`' fingertips moves while its own command vector is held
    ``seconds`` longer. 0 where the target is a posture at rest; on robots/shadow_hand.xml every finger's J1/J2
    split (one tendon sets only J1 + J2) goes on creeping under gravity, so a target is a moment of a moving
    posture."""
    p, _, drawn, x = _held(plant, n, seed)
    return _drift_on(p, drawn, x, seconds)


def _drift_on(p, drawn: torch.Tensor, x: torch.Tensor, seconds: float) -> torch.Tensor:
    """(n, F) mm: how far the fingertips ``x`` of a plant holding ``drawn`` move while it holds them ``seconds``
    longer."""
    p.apply(drawn, seconds)
    return (p.sense()[1] - x).norm(dim=-1) * 1000.0


def target_contacts(plant, n: int, seed: int) -> torch.Tensor | None:
    """(n, F) bool: True where :func:`hidden_targets`' command vectors, held 2 s, leave a finger touching another
    (:meth:`cortex_ik.mujoco_plant.MujocoPlant.finger_contacts`); None for a plant that cannot tell (a user plant).
    Such a target is a posture that contact forces between the fingers help hold."""
    if not hasattr(plant.raw, "finger_contacts"):
        return None
    return _contacts_now(_held(plant, n, seed)[0])


def _contacts_now(p) -> torch.Tensor | None:
    """(B, F) bool: the fingers of plant ``p`` touching another now, or None where it cannot tell."""
    return torch.as_tensor(p.raw.finger_contacts()) if hasattr(p.raw, "finger_contacts") else None


def _by_contact(err: torch.Tensor, touching: torch.Tensor) -> dict:
    """:func:`_stats` of the (n, F) errors of the fingertips free at their target and of those touching another
    finger there (None for a side with none)."""
    return {side: _stats(err[mask]) if bool(mask.any()) else None
            for side, mask in (("free", ~touching), ("touching", touching))}


def _drift_stats(drift: torch.Tensor) -> dict:
    d = drift.reshape(-1).double()
    return {"median_mm": float(d.median()), "max_mm": float(d.max()),
            "over_0_01_mm": float((d > 0.01).double().mean()), "n": int(d.numel())}


#: The distance, mm, beyond which a hidden-target reach makes a corrective submovement (``--submovements``).
SUBMOVEMENT_TOL_MM = 0.01


def run(path: Path, out: Path, *, urdf: Path, n_hidden: int, seed: int, each_finger: bool = False,
        submovements: int | None = None, hold_gain: float | None = None, progress: bool = True,
        memory_kind: str = "babbled") -> dict:
    from tqdm import tqdm

    from cortex_ik import perturb as P
    from cortex_ik.checkpoint import (
        babbled_posture_memory,
        load_checkpoint,
        plant_and_net,
        plant_forward_net,
        plant_joint_response,
        plant_kind,
        plant_position_net,
    )
    from cortex_ik.controllers import CorrectedController, DirectController, ForwardModelController
    from cortex_ik.plant_reach import (
        HOLD_GAIN,
        measure_lag,
        position_controller,
        reach_plant,
        simulator_controller,
        urdf_controller,
    )
    from cortex_ik.reach import DEFAULT_SUBMOVEMENTS
    from cortex_ik.training import PlantEvaluator

    ckpt = load_checkpoint(path)
    if plant_kind(ckpt) == "urdf":
        raise ValueError("checkpoint: trained on a URDF hand; this suite is for command plants (--mjcf, --plant)")
    plant, net = plant_and_net(ckpt, batch=18)
    net.eval().requires_grad_(False)
    fnet = plant_forward_net(ckpt, plant)
    if fnet is not None:
        fnet.eval().requires_grad_(False)
    pnet = plant_position_net(ckpt, plant)  # None: a run saved before it, or --no-position-model
    if pnet is not None:
        pnet.eval().requires_grad_(False)
    controllers = {"direct": lambda p: DirectController(net, forward_net=fnet)}
    if fnet is not None:
        controllers["forward"] = lambda p: ForwardModelController(fnet)
        controllers["corrected"] = lambda p: CorrectedController(net, fnet)
    note = ""
    try:
        urdf_controller(plant, urdf, "pinv")
        controllers["urdf-pinv"] = lambda p: urdf_controller(p, urdf, "pinv")
    except ValueError as exc:
        note = f"URDF baseline skipped: {exc}"
    if pnet is not None:  # the position model carried onto the commands through the joints' learned response
        response = plant_joint_response(ckpt, plant)  # the run's babbled one; None: position_controller senses it
        controllers["position"] = lambda p: position_controller(p, pnet, response)
    if hasattr(plant.raw, "site_jacobian"):  # a simulator: its own Jacobian, the model-based reference
        controllers["mujoco-pinv"] = simulator_controller
    t0 = time.perf_counter()
    res = {"command": "python eval/plant_suite.py " + " ".join(sys.argv[1:]), "checkpoint": str(path),
           "plant": plant.kind, "tips": plant.tips, "note": note, "submovements": None, "hidden": {},
           "hidden_without_vision": {}, "perturbations": {}, "drift_s": DRIFT_S}
    hold_gain = HOLD_GAIN if hold_gain is None else hold_gain
    res["hold_gain"] = hold_gain
    if memory_kind not in ("babbled", "sensed"):
        raise ValueError(f"--memory: expected babbled or sensed, got {memory_kind!r}")
    # None: a run saved before it, or a memory asked to be sensed (reach_plant senses one when it is needed)
    memory = babbled_posture_memory(ckpt, plant) if memory_kind == "babbled" else None
    if submovements is None:  # the library's default (reach_plant's, with a memory)
        submovements = DEFAULT_SUBMOVEMENTS if memory is not None or memory_kind == "sensed" else 0
    res["submovements"] = submovements
    res["memory"] = None if not submovements else "babbled" if memory is not None else "sensed"
    options = {"hold_gain": hold_gain}  # every hidden-target reach's
    if submovements:
        options.update(submovements=submovements, tol_mm=SUBMOVEMENT_TOL_MM, memory=memory)
    # one hold of the draw gives the targets, which fingers touch another there, and how far they drift held on
    hp, start, drawn, targets = _held(plant, n_hidden, seed)
    touching = _contacts_now(hp)
    drift = _drift_on(hp, drawn, targets, DRIFT_S)
    hp.set_state(start)
    res["target_drift"] = {"all": _drift_stats(drift), **{tip: _drift_stats(drift[:, f]) for f, tip in
                                                          enumerate(plant.tips)}}
    if touching is not None:
        res["target_contacts"] = {"items": int(touching.any(-1).sum()), "n": n_hidden,
                                  **{tip: int(touching[:, f].sum()) for f, tip in enumerate(plant.tips)}}
        res["hidden_by_contact"], res["hidden_without_vision_by_contact"] = {}, {}
    first = plant.finger_command_names[0]
    locked = first[1] if len(first) > 1 else first[0]
    cases = {"none": [], "delay 50 ms": [P.Delay(50)], "delay 100 ms": [P.Delay(100)],
             "noise 0.5 mm": [P.Noise(0.5, seed=seed)], "rotation 20°": [P.Rotate(20)],
             f"{locked} locked": [P.Clamp(locked)]}
    reaches = len(controllers) * (1 + (pnet is not None) + (plant.n_fingers if each_finger else 0) + len(cases))
    bar = tqdm(total=reaches, desc="reaches", unit="batch", disable=not progress, file=sys.stderr)

    def done(section: str, name: str) -> None:
        bar.set_postfix_str(f"{section}, {name}")
        bar.update()

    for name, make in controllers.items():
        r = reach_plant(hp, make(hp), targets, start_state=start, **options)
        done("hidden", name)
        res["hidden"][name] = {"all": _stats(r.error_mm, r.submovements),
                               **{tip: _stats(r.error_mm[:, f]) for f, tip in enumerate(plant.tips)}}
        if touching is not None:
            res["hidden_by_contact"][name] = _by_contact(r.error_mm, touching)
        if pnet is not None:
            r = reach_plant(hp, make(hp), targets, start_state=start, internal_model=pnet, **options)
            done("without vision", name)
            res["hidden_without_vision"][name] = {"all": _stats(r.error_mm, r.submovements),
                                                  **{tip: _stats(r.error_mm[:, f]) for f, tip in enumerate(plant.tips)}}
            if touching is not None:
                res["hidden_without_vision_by_contact"][name] = _by_contact(r.error_mm, touching)
    if each_finger:
        res["hidden_each_finger"] = {}
        ep, start_e, per = hidden_targets_each(plant, n_hidden, seed)
        for name, make in controllers.items():
            res["hidden_each_finger"][name] = {}
            for f, tip in enumerate(plant.tips):
                r = reach_plant(ep, make(ep), per[f], start_state=start_e, **options)
                done(f"{tip} alone", name)
                res["hidden_each_finger"][name][tip] = _stats(r.error_mm[:, f])
    ev = PlantEvaluator(plant)
    lag = measure_lag(plant)  # the servos' lag from a step response, for the efference copy under delay or noise
    res["servo_lag_s"] = lag.tolist()
    for case, perts in cases.items():
        res["perturbations"][case] = {}
        for name, make in controllers.items():
            sensing = any(x.sensing() is not None for x in perts)
            r = reach_plant(ev.plant, make(ev.plant), ev.targets, start_state=ev.start_state, perturbations=perts,
                            lag_s=lag if sensing else None, hold_gain=hold_gain)
            done(case, name)
            row = _stats(r.error_mm)
            row["peak_speed_mps"] = float(r.peak_speed.mean())
            res["perturbations"][case][name] = row
    bar.close()
    res["wall_s"] = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "plant_suite.json", res)
    write_text(out / "plant_suite.md", render(res))
    return res


def _share_table(table: dict, keys: list[str], tols: tuple[str, str]) -> list[str]:
    """Markdown lines of ``table`` ({controller: {key: stats}}): a row per key, per controller the mean error and the
    shares within the two tolerances ``tols`` (their :func:`_stats` spellings, e.g. "0_01")."""
    names = list(table)
    heads = [t.replace("_", ".") for t in tols]
    lines = ["| finger | " + " | ".join(f"{n} mean mm | {n} ≤{heads[0]} mm | {n} ≤{heads[1]} mm" for n in names)
             + " |", "|---|" + "---|---|---|" * len(names)]
    for key in keys:
        cells = []
        for n in names:
            s = table[n][key]
            cells += [fmt(s["mean_mm"], 4), *(f"{100 * s[f'within_{t}_mm']:.1f} %" for t in tols)]
        lines.append(f"| {key} | " + " | ".join(cells) + " |")
    return lines


def _contact_table(table: dict, tols: tuple[str, str]) -> list[str]:
    """Markdown lines of ``table`` ({controller: {"free": stats, "touching": stats}}, :func:`_by_contact`): a row per
    controller, for each side its count, mean error and shares within the two tolerances ``tols``."""
    heads = [t.replace("_", ".") for t in tols]
    sides = ("free", "touching")
    lines = ["| controller | " + " | ".join(f"{side} n | {side} mean mm | {side} ≤{heads[0]} mm | {side} ≤{heads[1]} mm"
                                            for side in sides) + " |", "|---|" + "---|---|---|---|" * len(sides)]
    for name, row in table.items():
        cells = []
        for side in sides:
            s = row[side]
            cells += (["0", "", "", ""] if s is None else
                      [str(s["n"]), fmt(s["mean_mm"], 4), *(f"{100 * s[f'within_{t}_mm']:.1f} %" for t in tols)])
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def render(res: dict) -> str:
    names = list(res["hidden"])
    lines = [f"# Hidden targets and perturbations in the {res['plant']} plant", "",
             f"`{res['command']}` ({res['wall_s']:.0f} s). Errors from the sensed fingertips, closed loop, 3 s"
             + (f", its gain rising to {res['hold_gain']:g}× the GO signal from 1 s on (the holding gain; off under "
                "delayed or noisy vision)" if res.get("hold_gain", 1.0) != 1.0 else "")
             + (f"; every hidden-target reach with up to {res['submovements']} corrective submovements from the "
                f"{res.get('memory') or 'sensed'} posture memory (made: "
                + ", ".join(f"{n} {res['hidden'][n]['all']['submovements_made']}" for n in res["hidden"]) + ")"
                if res.get("submovements") else "; one movement each") + ".", ""]
    if res["note"]:
        lines += [res["note"], ""]
    lines += ["## Hidden targets over the whole command box", "",
              *_share_table(res["hidden"], ["all", *res["tips"]], ("0_01", "0_1"))]
    drift = res.get("target_drift")
    if drift:
        d = drift["all"]
        lines += ["", f"Held {res.get('drift_s', DRIFT_S):g} s longer, the targets' own command vectors move their "
                  f"fingertips a median {fmt(d['median_mm'], 4)} mm (at most {fmt(d['max_mm'], 3)} mm; "
                  f"{100 * d['over_0_01_mm']:.1f} % by more than 0.01 mm; per finger, the median "
                  + ", ".join(f"{fmt(drift[t]['median_mm'], 4)}" for t in res["tips"]) + " mm): "
                  + ("a target is a moment of a posture still moving under its command, which the loop holds only "
                     "while it can." if d["over_0_01_mm"] > 0 else "every target is a posture at rest.")]
    contacts = res.get("target_contacts")
    if contacts:
        lines += ["", "### Fingers that touch another at their target", "",
                  f"{contacts['items']} of the {contacts['n']} command vectors, held 2 s, leave some finger touching "
                  "another (MuJoCo's contacts between the fingers' bodies; per finger "
                  + ", ".join(f"{contacts[t]}" for t in res["tips"]) + "). Such a target is a posture that contact "
                  "forces between the fingers help hold, and a finger that reaches it by another path meets its "
                  "neighbour elsewhere or not at all. The fingertips of the table above, split by whether they touch "
                  "another finger at their target:", "", *_contact_table(res["hidden_by_contact"], ("0_01", "0_1"))]
    blind = res.get("hidden_without_vision") or {}
    if blind:
        lines += ["", "## The same hidden targets without vision", "",
                  "The loop closed on the run's position model of the sensed joints (`reach_plant(..., "
                  "internal_model=P)`); errors from the sensed fingertips.", "",
                  *_share_table(blind, ["all", *res["tips"]], ("0_1", "0_5"))]
        if res.get("hidden_without_vision_by_contact"):
            lines += ["", "Split by whether the finger touches another at its target:", "",
                      *_contact_table(res["hidden_without_vision_by_contact"], ("0_1", "0_5"))]
    each = res.get("hidden_each_finger") or {}
    if each:
        lines += ["", "## The same command vectors, one finger at a time", "",
                  "Only that finger's commands drawn, the others held at their start (`--each-finger`); its own "
                  "errors.", "", *_share_table(each, res["tips"], ("0_01", "0_1"))]
    lines += ["", "## Perturbations (the evaluation's 18 targets per finger)", "",
              "| condition | " + " | ".join(f"{n} mean mm | {n} ≤0.1 mm | {n} peak m/s" for n in names) + " |",
              "|---|" + "---|---|---|" * len(names)]
    for case, rows in res["perturbations"].items():
        cells = []
        for n in names:
            s = rows[n]
            cells += [fmt(s["mean_mm"], 4), f"{100 * s['within_0_1_mm']:.0f} %", fmt(s["peak_speed_mps"], 3)]
        lines.append(f"| {case} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = ArgumentParser(prog=PROG, description=__doc__.splitlines()[0], allow_abbrev=False)
    add_io_arguments(p, out_default="report/physics")
    p.add_argument("--urdf", type=Path, default=DEFAULT_URDF, help="the URDF of the pseudoinverse baseline")
    p.add_argument("--hidden", type=int, default=200, help="hidden targets (command vectors)")
    p.add_argument("--seed", type=int, default=123)
    p.add_argument("--submovements", type=int, default=None, metavar="N",
                   help="corrective submovements each hidden-target reach may make after it ends farther than 0.01 mm "
                        "(default: the library's, 4 from the run's babbled posture memory; 0 for a run saved before "
                        "2026-12-24, which has none; 0: one movement)")
    p.add_argument("--memory", choices=("babbled", "sensed"), default="babbled",
                   help="the posture memory the submovements start from: the one the run babbled (default; a run "
                        "saved before 2026-12-24 has none and senses one) or one sensed now, 1,024 command vectors "
                        "held 2 s (cortex_ik.plant_reach.plant_posture_memory), as before 2026-12-24")
    p.add_argument("--hold-gain", type=float, default=None, metavar="X",
                   help="the closed loop's gain once the movement is made, in times the GO signal (default "
                        "cortex_ik.plant_reach.HOLD_GAIN; 1: the GO signal alone, as before 2026-12-24)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--each-finger", action="store_true",
                   help="also reach the hidden command vectors one finger at a time (the others held at their start)")
    args = p.parse_args(argv)
    if args.hidden < 1:
        raise ValueError(f"--hidden: expected a positive integer, got {args.hidden}")
    if args.submovements is not None and args.submovements < 0:
        raise ValueError(f"--submovements: expected an integer >= 0, got {args.submovements}")
    check_hold_gain(args.hold_gain)
    torch.set_num_threads(1)
    res = run(checkpoint_path(args), args.out, urdf=args.urdf, n_hidden=args.hidden, seed=args.seed,
              each_finger=args.each_finger, submovements=args.submovements, hold_gain=args.hold_gain,
              progress=not args.no_progress, memory_kind=args.memory)
    for name, row in res["hidden"].items():
        s = row["all"]
        print(f"{PROG}: hidden targets, {name}: mean {s['mean_mm']:.4f} mm, {100 * s['within_0_01_mm']:.1f} % within "
              f"0.01 mm, {100 * s['within_0_1_mm']:.1f} % within 0.1 mm")
    d = res["target_drift"]["all"]
    print(f"{PROG}: the hidden targets' fingertips, held {res['drift_s']:g} s longer: median drift "
          f"{d['median_mm']:.4f} mm, {100 * d['over_0_01_mm']:.1f} % by more than 0.01 mm")
    for name, row in res.get("hidden_by_contact", {}).items():
        free, touching = row["free"], row["touching"]
        print(f"{PROG}: hidden targets, {name}: "
              + ", ".join(f"{100 * s['within_0_01_mm']:.1f} % of the {s['n']} fingertips {side} at their target"
                          for side, s in (("free", free), ("touching another finger", touching)) if s is not None)
              + " within 0.01 mm")
    for name, row in res["hidden_without_vision"].items():
        s = row["all"]
        print(f"{PROG}: hidden targets without vision, {name}: mean {s['mean_mm']:.4f} mm, "
              f"{100 * s['within_0_1_mm']:.1f} % within 0.1 mm, {100 * s['within_0_5_mm']:.1f} % within 0.5 mm")
    for name, row in res.get("hidden_each_finger", {}).items():
        shares = ", ".join(f"{100 * s['within_0_01_mm']:.1f}" for s in row.values())
        print(f"{PROG}: hidden targets one finger at a time, {name}: {shares} % within 0.01 mm (per finger)")
    print(f"{PROG}: -> {args.out / 'plant_suite.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main, PROG))
