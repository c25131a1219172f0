"""Train a small network *through* DirectIK: ``python examples/command_to_target.py [--checkpoint C]``.

A "command" network maps a 2-D command u ∈ [−1, 1]² to a fingertip target x(u) ∈ R³. It never sees a
target: its only supervision is a joint-space loss on the posture the IK layer returns,

    L = mean_u ‖DirectIK(x(u)) − q*(u)‖²,     q*(u) = DirectIK(x*(u)) (computed once, without gradients)

where x*(u) = p0 + 10 mm · (u1 e_y + u2 e_z) is a 20 mm × 20 mm patch of the fingertip workspace in front of
the start fingertip p0. The gradient of L flows from the joint angles back through the unrolled IK loop
(FK, the DIRECT map G(θ), the joint-limit clamps) into the command network, which learns x(u) ≈ x*(u). The
DIRECT network is frozen here, but gradients reach its parameters too (printed at the end).

Without ``--checkpoint`` a model is babbled first (least squares, 3000 movements, about a second).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout without installing

import torch  # noqa: E402
from torch import nn  # noqa: E402

from cortex_ik.babbling import Babbler, LeastSquaresLearner  # noqa: E402
from cortex_ik.direct import DirectNet  # noqa: E402
from cortex_ik.ik import DirectIK  # noqa: E402  (``from cortex_ik import DirectIK`` once exported)
from cortex_ik.kinematics import Finger  # noqa: E402

PATCH_HALF_M = 0.010  # the target patch is ±10 mm around p0 in y and z


def quick_layer(*, movements: int = 3000, seed: int = 0, dtype=torch.float64) -> DirectIK:
    """A DirectIK layer around a DIRECT net babbled for ``movements`` movements (least squares)."""
    finger = Finger(dtype=dtype)
    gen = torch.Generator().manual_seed(seed)
    net = DirectNet(finger.lower, finger.upper, generator=gen, dtype=dtype)
    babbler, learner = Babbler(finger, 100, generator=gen), LeastSquaresLearner(net, ridge=1e-4)
    for _ in range(max(1, movements // 100)):
        learner.step(*babbler.cycle())
    return DirectIK(finger, net)


class CommandNet(nn.Module):
    """u (B, 2) → fingertip target (B, 3), metres: p0 + a small MLP's offset (so it starts near the finger)."""

    def __init__(self, p0: torch.Tensor, *, hidden: int = 32, device=None, dtype=None):
        super().__init__()
        factory = {"device": device, "dtype": dtype}
        self.register_buffer("p0", p0.detach().to(**factory).clone())
        self.mlp = nn.Sequential(nn.Linear(2, hidden, **factory), nn.Tanh(), nn.Linear(hidden, 3, **factory))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        for m in self.mlp:
            if isinstance(m, nn.Linear):
                m.reset_parameters()
        with torch.no_grad():
            self.mlp[-1].weight.mul_(0.01)  # offsets start at a few mm
            self.mlp[-1].bias.zero_()

    def forward(self, u: torch.Tensor) -> torch.Tensor:
        return self.p0 + 0.01 * self.mlp(u)  # (B, 3); the MLP speaks in centimetres


def desired_target(p0: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """x*(u) (B, 3): the patch point of command u (B, 2)."""
    offset = torch.stack([torch.zeros_like(u[:, 0]), u[:, 0], u[:, 1]], dim=-1) * PATCH_HALF_M
    return p0 + offset


def train(layer: DirectIK, *, steps: int = 300, batch: int = 64, lr: float = 3e-3, seed: int = 0,
          log_every: int = 50, verbose: bool = True) -> dict:
    """Fit a :class:`CommandNet` through ``layer`` with the joint-space loss; returns the losses and errors."""
    gen = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    dtype, device = layer.q0.dtype, layer.q0.device
    p0 = layer.finger.fk(layer.q0)
    model = CommandNet(p0, device=device, dtype=dtype)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    layer.net.requires_grad_(False)  # frozen: only the command network learns

    u_test = torch.rand(256, 2, generator=gen, dtype=dtype).to(device) * 2 - 1

    def target_error_mm() -> float:
        with torch.no_grad():
            return float((model(u_test) - desired_target(p0, u_test)).norm(dim=-1).mean() * 1000)

    history = {"loss": [], "target_error_mm": [target_error_mm()]}
    for step in range(1, steps + 1):
        u = torch.rand(batch, 2, generator=gen, dtype=dtype).to(device) * 2 - 1
        with torch.no_grad():
            q_star = layer(desired_target(p0, u))  # (B, n) the joint-space teacher
        q = layer(model(u))  # (B, n): the gradient flows back through the IK loop
        loss = (q - q_star).square().sum(-1).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        history["loss"].append(float(loss.detach()))
        if step % log_every == 0 or step == steps:
            history["target_error_mm"].append(target_error_mm())
            if verbose:
                print(f"step {step:4d}  joint loss {float(loss):.3e} rad²  target error "
                      f"{history['target_error_mm'][-1]:.3f} mm")

    # End to end: the same loss also reaches the DIRECT network's parameters when they are trainable.
    layer.net.requires_grad_(True)
    u = torch.rand(batch, 2, generator=gen, dtype=dtype).to(device) * 2 - 1
    loss = (layer(model(u)) - layer(desired_target(p0, u)).detach()).square().sum(-1).mean()
    grads = torch.autograd.grad(loss, [model.mlp[0].weight, layer.net.w, layer.net.z])
    history["grad_norms"] = {"command_net": float(grads[0].norm()), "direct_w": float(grads[1].norm()),
                             "direct_z": float(grads[2].norm())}
    if verbose:
        norms = ", ".join(f"{k} {v:.2e}" for k, v in history["grad_norms"].items())
        print(f"gradient norms of the joint loss: {norms}")
    return history


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", type=Path, default=None, help="a train/babble.py checkpoint.pt")
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    layer = DirectIK.from_checkpoint(args.checkpoint) if args.checkpoint else quick_layer(seed=args.seed)
    history = train(layer, steps=args.steps, batch=args.batch, seed=args.seed)
    print(f"target error {history['target_error_mm'][0]:.2f} mm -> {history['target_error_mm'][-1]:.3f} mm "
          f"after {args.steps} steps, learned from joint angles only")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except ValueError as exc:
        print(f"command_to_target.py: error: {exc}", file=sys.stderr)
        sys.exit(2)
