"""Fig. 4B of Gentili et al. (2011) from a trained run: the triangular loop.

``python eval/triangle.py --run runs/default --out report`` drives the fingertip with the learned map (closed loop,
GO-gated, one reach per side, each starting where the last ended) around a triangle that starts and closes at p0:

* V0 → V1, flexion: ``side`` mm (default 25) from p0 along the direction the fingertip moves when the MCP (FFJ3)
  flexes at q0, in the middle plane (x = 33 mm);
* V1 → V2, abduction-extension: to the front plane (x + 10 mm, abduction side), half-way back along the flexion line;
* V2 → V0, adduction-extension: back to p0.

With the default sides are 25, 16.0 and 16.0 mm (≥ 15 mm each); V2 lies in the front plane. It reports the error
at each vertex and each side's maximum perpendicular deviation from its straight commanded side (mm and % of its
length), with :func:`cortex_ik.metrics.path_curvature` of the executed path as well, and writes
``fig4b_triangle.png`` and ``triangle.json``.
"""

from __future__ import annotations

import math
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
from cortex_ik import metrics, protocol  # noqa: E402
from cortex_ik.figures import stick_points, triangle_figure  # noqa: E402
from cortex_ik.reach import DirectController, reach  # noqa: E402

#: Offset of the front plane from the middle plane, metres (DESIGN.md: front plane at x = 0.043).
FRONT_OFFSET_M = 0.010
#: Default length of the flexion side, mm.
DEFAULT_SIDE_MM = 25.0
#: The shortest side allowed, mm.
MIN_SIDE_MM = 15.0
SIDE_NAMES = ("flexion", "abduction-extension", "adduction-extension")


def triangle_vertices(finger, q0, *, side_mm: float = DEFAULT_SIDE_MM) -> torch.Tensor:
    """(3, 3) the loop's vertices V0 = p0, V1, V2 in metres (see the module docstring).

    Raises:
        ValueError: ``side_mm`` is not finite or makes a side shorter than :data:`MIN_SIDE_MM`.
    """
    if not (isinstance(side_mm, (int, float)) and math.isfinite(side_mm)):
        raise ValueError(f"side_mm: expected a finite number, got {side_mm!r}")
    other = math.hypot(FRONT_OFFSET_M * 1e3, side_mm / 2)
    if min(side_mm, other) < MIN_SIDE_MM:
        raise ValueError(f"side_mm: every side must be >= {MIN_SIDE_MM} mm; {side_mm} mm gives sides "
                         f"{side_mm:.1f}, {other:.1f}, {other:.1f} mm")
    p0 = finger.fk(q0)
    flex = finger.jacobian(q0)[:, mcp_column(finger)].clone()  # tip velocity per rad of FFJ3 (MCP) flexion
    flex[0] = 0.0  # flexion stays in the middle plane
    flex = flex / flex.norm()
    ex = torch.zeros_like(p0)
    ex[0] = FRONT_OFFSET_M
    v1 = p0 + side_mm * 1e-3 * flex
    v2 = p0 + 0.5 * side_mm * 1e-3 * flex + ex
    return torch.stack([p0, v1, v2])


def side_deviation(x, a, b) -> dict:
    """Deviation of a path from the straight side a → b.

    Not :func:`cortex_ik.metrics.path_curvature`, which measures from the path's own first-to-last chord: this
    measures from the commanded side, so a reach that starts or settles off its vertices counts as well.

    Args:
        x: (T, 3) path, metres. a, b: (3,) the side's end points, metres.

    Returns:
        dict with ``length_mm``, ``max_deviation_mm`` (largest distance of a sample from the infinite line through
        a and b) and ``max_deviation_pct`` (of the side's length).
    """
    x, a, b = (torch.as_tensor(v, dtype=torch.float64) for v in (x, a, b))
    d = b - a
    length = float(d.norm())
    u = d / length
    rel = x - a
    perp = rel - (rel @ u)[:, None] * u
    dev = float(perp.norm(dim=-1).max())
    return {"length_mm": length * 1e3, "max_deviation_mm": dev * 1e3, "max_deviation_pct": 100.0 * dev / length}


@torch.no_grad()
def evaluate(finger, net, *, side_mm: float = DEFAULT_SIDE_MM, q0=None) -> dict:
    """Drive the loop with the learned map; per-vertex errors and per-side deviations."""
    q0 = protocol.start_posture(dtype=finger.lower.dtype) if q0 is None else q0
    verts = triangle_vertices(finger, q0, side_mm=side_mm)
    ctrl = DirectController(net)
    q, paths, errors, sides = q0, [], [], []
    for k in range(3):
        a, b = verts[k], verts[(k + 1) % 3]
        res = reach(finger, ctrl, b, q, submovements=0)
        path = res.x[: int(res.steps[0]) + 1, 0]  # (T_k, 3) up to the settling step
        paths.append(path)
        errors.append(float(res.error_mm[0]))
        dev = side_deviation(path, a, b)
        dev["path_curvature_pct"] = metrics.path_curvature(path.cpu().numpy())["max_deviation_pct"]
        dev["name"] = SIDE_NAMES[k]
        dev["steps"] = int(res.steps[0])
        sides.append(dev)
        q = res.final_q[0]
    x = torch.cat([paths[0]] + [p[1:] for p in paths[1:]])
    return {"vertices": verts, "x": x, "vertex_error_mm": errors, "sides": sides, "stick": stick_points(finger, q0),
            "front_x": float(verts[0, 0]) + FRONT_OFFSET_M, "closing_error_mm": float((x[-1] - verts[0]).norm() * 1e3)}


def run(path: str | Path, out: str | Path, *, side_mm: float = DEFAULT_SIDE_MM) -> dict:
    """Evaluate the checkpoint at ``path``; write ``fig4b_triangle.png`` and ``triangle.json`` into ``out``."""
    out = Path(out)
    ckpt, finger, net = load_run(path)
    data = evaluate(finger, net, side_mm=side_mm, q0=start_of(ckpt, finger))
    fig = triangle_figure(data["x"], data["vertices"], front_x=data["front_x"],
                          title="Fig. 4B: triangular loop with the learned map (V0 = p0 → V1 flexion → V2 in the "
                                "front plane → V0)")
    numbers = {k: data[k] for k in ("vertices", "vertex_error_mm", "sides", "front_x", "closing_error_mm")}
    numbers["vertex_names"] = ["V1 (after flexion)", "V2 (front plane)", "V0 = p0 (closing)"]
    write_json(out / "triangle.json", numbers)
    numbers["figures"] = {"fig4b": save_figure(fig, out / "fig4b_triangle.png")}
    return numbers


def main(argv=None) -> int:
    p = ArgumentParser(prog="triangle.py", description=__doc__.splitlines()[0])
    add_io_arguments(p, out_default="report")
    p.add_argument("--side-mm", type=float, default=DEFAULT_SIDE_MM, help="length of the flexion side, mm")
    args = p.parse_args(argv)
    numbers = run(checkpoint_path(args), args.out, side_mm=args.side_mm)
    for name, err, s in zip(numbers["vertex_names"], numbers["vertex_error_mm"], numbers["sides"], strict=True):
        print(f"{s['name']:<20} {s['length_mm']:5.1f} mm side: max deviation {s['max_deviation_mm']:.3f} mm "
              f"({s['max_deviation_pct']:.2f} %); error at {name}: {err:.4f} mm")
    print(f"figures -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main, "triangle.py"))
