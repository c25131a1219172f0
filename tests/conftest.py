"""Shared fixtures: the Shadow finger, the planar test arm, and a small trained model (built once)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest
import torch

from cortex_ik.kinematics import Finger

# The suite works on tiny tensors, where a second intra-op thread only adds contention (measured 10-30x
# slower on a busy 2-core machine), and the bit-exact resume/determinism tests need one fixed thread count.
# Subprocesses inherit it through the environment variable.
torch.set_num_threads(1)
os.environ.setdefault("OMP_NUM_THREADS", "1")

DATA = Path(__file__).resolve().parent / "data"
PLANAR_URDF = DATA / "planar3.urdf"
PLANAR_LENGTHS = (0.3, 0.2, 0.1)
USER_PLANT = Path(__file__).resolve().parent.parent / "examples" / "user_plant_finger.py"


def shadow_closed_form(q: torch.Tensor) -> torch.Tensor:
    """DESIGN.md's closed form of the Shadow FF fingertip, (..., 4) → (..., 3)."""
    q4, q3, q2, q1 = q.unbind(-1)
    r_par = 0.045 * torch.cos(q3) + 0.025 * torch.cos(q3 + q2) + 0.026 * torch.cos(q3 + q2 + q1)
    r_perp = 0.045 * torch.sin(q3) + 0.025 * torch.sin(q3 + q2) + 0.026 * torch.sin(q3 + q2 + q1)
    return torch.stack([0.033 - torch.sin(q4) * r_par, -r_perp, 0.095 + torch.cos(q4) * r_par], dim=-1)


def planar_closed_form(q: torch.Tensor) -> torch.Tensor:
    """The planar arm's tip, (..., 3) → (..., 3)."""
    angles = torch.cumsum(q, dim=-1)
    lengths = torch.tensor(PLANAR_LENGTHS, dtype=q.dtype)
    x = (lengths * torch.cos(angles)).sum(-1)
    y = (lengths * torch.sin(angles)).sum(-1)
    return torch.stack([x, y, torch.full_like(x, 0.05)], dim=-1)


@pytest.fixture(scope="session")
def finger64() -> Finger:
    return Finger(dtype=torch.float64)


@pytest.fixture(scope="session")
def planar64() -> Finger:
    return Finger(PLANAR_URDF, "tool", dtype=torch.float64)


@pytest.fixture(scope="session")
def user_finger_run():
    """A run of 1,000 babbling movements on the user finger of examples/ (a numpy plant with servo lag and a rate
    limit, deterministic), trained once for the tests that only read it (its network, models and plant)."""
    from cortex_ik.training import BabbleConfig, Trainer

    trainer = Trainer(BabbleConfig(plant="user", model=str(USER_PLANT), movements=1000, eval_points=1))
    trainer.run()
    return trainer


def suite_hidden_targets(plant, n: int, seed: int):
    """eval/plant_suite.py's ``hidden_targets``: (plant of batch n, its start state, (n, F, 3) the sensed fingertips
    of n command vectors drawn over every command's range, held 2 s), for the plant tests that reach them."""
    global _SUITE
    if _SUITE is None:
        _SUITE = load_script(Path(__file__).resolve().parent.parent / "eval" / "plant_suite.py", "_conftest_suite")
    return _SUITE.hidden_targets(plant, n, seed)


_SUITE = None


def load_script(path: Path, name: str | None = None):
    """Import a script (``train/``, ``eval/``, ``examples/``) as a module, to call its ``main`` in-process."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name or f"_script_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def babble(plant, *, n_basis: int = 64, cycles: int = 40, shared: bool = True, seed: int = 0, ridge: float = 1e-4,
           generator: torch.Generator | None = None):
    """A DIRECT net of a finger or a hand, trained by least squares on cycles × 100 babbling movements (float64).

    ``generator`` (default: a new one seeded with ``seed``) draws the centres and the babbling.
    """
    from cortex_ik.babbling import Babbler, LeastSquaresLearner
    from cortex_ik.direct import DirectNet

    gen = generator if generator is not None else torch.Generator().manual_seed(seed)
    net = DirectNet(plant.lower, plant.upper, joint_mask=getattr(plant, "joint_mask", None), n_basis=n_basis,
                    shared_context=shared, generator=gen, dtype=plant.lower.dtype)
    babbler = Babbler(plant, 100, generator=gen)
    learner = LeastSquaresLearner(net, ridge=ridge)
    for _ in range(cycles):
        learner.step(*babbler.cycle())
    return net


def random_q(finger: Finger, n: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    u = torch.rand(n, finger.n_joints, generator=g, dtype=finger.lower.dtype)
    return finger.lower + u * (finger.upper - finger.lower)


DEG = math.pi / 180
