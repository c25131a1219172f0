"""Fig. 3 of Gentili et al. (2011) from a trained run: human-like kinematics, and a number for each claim.

``python eval/kinematics.py --run runs/default --out report [--target 11]`` reaches the 18 centre-out targets with
the learned map (closed loop, GO-gated), plots joint angles and fingertip position, speed and acceleration against
time for the chosen target (1-based, default 11: back plane, +z) as ``fig3_kinematics.png``, and measures, over all
18 movements, each of the paper's claims with :mod:`cortex_ik.metrics`:

* sigmoid displacement: R² of a logistic fit to the normalised displacement along the start→end line;
* single-peaked, bell-shaped speed: share of movements with one speed peak above 10 % of the maximum, and the
  time to peak over the movement's duration (0.5 for a symmetric bell);
* slightly curved paths: maximum perpendicular deviation from the straight start→end line over its length, %.

The numbers go to ``kinematics.json``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout without installing
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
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
from cortex_ik import metrics, protocol  # noqa: E402
from cortex_ik.figures import kinematics_figure  # noqa: E402
from cortex_ik.reach import DirectController, reach  # noqa: E402

#: Default Fig. 3 movement: target 11, back plane, 10 mm along +z from the plane's point opposite p0.
DEFAULT_TARGET = 11


def claims(t, xs) -> dict:
    """The Fig. 3 claims measured over a batch of movements sampled at the same times.

    Args:
        t: (T,) times, s.
        xs: (T, B, 3) fingertip positions, metres.

    Returns:
        :func:`cortex_ik.metrics.summarise_batch`'s dict plus ``r2_min``, ``max_deviation_pct_max``,
        ``time_to_peak_ratio_min`` / ``_max`` and ``n_single_peaked``.
    """
    t, xs = np.asarray(t, dtype=np.float64), np.asarray(xs, dtype=np.float64)
    out = metrics.summarise_batch(t, xs)
    per = out["per_movement"]
    out["n_single_peaked"] = int(sum(bool(v) for v in per["single_peaked"]))
    out["r2_min"] = float(np.nanmin(per["r2"]))
    out["max_deviation_pct_max"] = float(np.nanmax(per["max_deviation_pct"]))
    out["time_to_peak_ratio_min"] = float(np.nanmin(per["time_to_peak_ratio"]))
    out["time_to_peak_ratio_max"] = float(np.nanmax(per["time_to_peak_ratio"]))
    return out


def _check_target(target: int, n: int) -> int:
    if isinstance(target, bool) or not isinstance(target, int) or not 1 <= target <= n:
        raise ValueError(f"target: expected an integer 1..{n} (centre-out target number), got {target!r}")
    return target


@torch.no_grad()
def evaluate(finger, net, *, q0=None) -> dict:
    """Closed-loop reaches of the 18 centre-out targets with the learned map, and :func:`claims` on them."""
    q0 = protocol.start_posture(dtype=finger.lower.dtype) if q0 is None else q0
    targets = protocol.targets(finger.fk(q0))
    result = reach(finger, DirectController(net), targets, q0, submovements=0)
    t = result.t.cpu().numpy()
    xs = result.x.cpu().numpy()
    return {"result": result, "t": t, "xs": xs, "claims": claims(t, xs), "planes": protocol.target_planes()}


def run(path: str | Path, out: str | Path, *, target: int = DEFAULT_TARGET) -> dict:
    """Evaluate the checkpoint at ``path``; write ``fig3_kinematics.png`` and ``kinematics.json`` into ``out``."""
    _check_target(target, 18)
    out = Path(out)
    ckpt, finger, net = load_run(path)
    data = evaluate(finger, net, q0=start_of(ckpt, finger))
    b = target - 1
    res, c = data["result"], data["claims"]
    fit = {k: c["per_movement"][k][b] for k in ("r2", "t0_s", "tau_s")}
    plane = data["planes"][b]
    fig = kinematics_figure(data["t"], res.q[:, b].cpu().numpy(), data["xs"][:, b], fit=fit, all_t=data["t"],
                            all_x=data["xs"],
                            title=f"Fig. 3: kinematics of the reach to target {target} ({plane} plane), learned map")
    numbers = {
        "target": target,
        "plane": plane,
        "selected": {k: c["per_movement"][k][b] for k in c["per_movement"]},
        "claims": c,
    }
    write_json(out / "kinematics.json", numbers)
    numbers["figures"] = {"fig3": save_figure(fig, out / "fig3_kinematics.png")}
    return numbers


def main(argv=None) -> int:
    p = ArgumentParser(prog="kinematics.py", description=__doc__.splitlines()[0])
    add_io_arguments(p, out_default="report")
    p.add_argument("--target", type=int, default=DEFAULT_TARGET, help="centre-out target 1..18 for the time plots")
    args = p.parse_args(argv)
    numbers = run(checkpoint_path(args), args.out, target=args.target)
    c = numbers["claims"]
    print(f"sigmoid displacement: R² {c['r2_mean']:.4f} ± {c['r2_sd']:.4f} (min {c['r2_min']:.4f})")
    print(f"single-peaked speed: {c['n_single_peaked']}/{c['n_movements']}; time to peak / duration "
          f"{c['time_to_peak_ratio_mean']:.3f} ± {c['time_to_peak_ratio_sd']:.3f}")
    print(f"path deviation: {c['max_deviation_pct_mean']:.2f} ± {c['max_deviation_pct_sd']:.2f} % "
          f"(max {c['max_deviation_pct_max']:.2f} %); figures -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main, "kinematics.py"))
