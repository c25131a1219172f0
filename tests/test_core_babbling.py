"""The ERG random walk and the learners: inside the limits, a walk, and the loss falls."""

from __future__ import annotations

import pytest
import torch

from cortex_ik.babbling import Babbler, GradientLearner, LeastSquaresLearner, babble_loss, make_learner
from cortex_ik.direct import DirectNet


def test_cycle_stays_inside_limits_and_is_a_random_walk(finger64):
    g = torch.Generator().manual_seed(0)
    bab = Babbler(finger64, 32, step_rad=0.3, generator=g)
    for _ in range(50):
        q, dq, dx = bab.cycle()
        nxt = q + dq
        assert bool((nxt >= finger64.lower - 1e-12).all() and (nxt <= finger64.upper + 1e-12).all())
        torch.testing.assert_close(bab.q, nxt)  # θ ← θ + θ^R: the next cycle starts where this one ended
        torch.testing.assert_close(dx, finger64.fk(nxt) - finger64.fk(q))
        assert bool((dq.abs() <= 0.3 + 1e-12).all())
    assert bab.movements == 50 * 32


def test_same_seed_same_babbling(finger64):
    runs = []
    for _ in range(2):
        bab = Babbler(finger64, 4, generator=torch.Generator().manual_seed(3))
        runs.append(torch.cat([torch.cat(bab.cycle(), -1) for _ in range(5)]))
    torch.testing.assert_close(runs[0], runs[1], rtol=0, atol=0)



@pytest.mark.parametrize("seeded", [True, False], ids=["generator", "default-rng"])
def test_peek_is_the_next_cycle_without_moving(finger64, seeded):
    gen = torch.Generator().manual_seed(5) if seeded else None
    babbler = Babbler(finger64, batch=8, generator=gen)
    babbler.cycle()
    q, movements = babbler.q.clone(), babbler.movements
    peeked = babbler.peek()
    assert torch.equal(babbler.q, q) and babbler.movements == movements
    for a, b in zip(peeked, babbler.cycle(), strict=True):
        assert torch.equal(a, b)
    assert babbler.movements == movements + 8

@pytest.mark.parametrize(
    "name,batch,cycles,ratio", [("lstsq", 50, 40, 0.6), ("adam", 50, 60, 0.6), ("sgd", 1, 600, 0.75)]
)
def test_babbling_lowers_the_loss(finger64, name, batch, cycles, ratio):
    g = torch.Generator().manual_seed(1)
    net = DirectNet(finger64.lower, finger64.upper, n_basis=16, generator=g, dtype=torch.float64)
    held_out = Babbler(finger64, 500, generator=torch.Generator().manual_seed(99)).cycle()
    before = float(babble_loss(net, *held_out).detach())
    bab = Babbler(finger64, batch, generator=g)
    learner = make_learner(name, net)
    for _ in range(cycles):
        learner.step(*bab.cycle())
    after = float(babble_loss(net, *held_out).detach())
    assert after < ratio * before, (before, after)


def test_least_squares_equals_one_batch_solution(finger64):
    """Accumulating minibatches gives the same (w, z) as solving on all the data at once."""
    q, dq, dx = Babbler(finger64, 300, generator=torch.Generator().manual_seed(5)).cycle()
    nets = [DirectNet(finger64.lower, finger64.upper, n_basis=8, dtype=torch.float64,
                      generator=torch.Generator().manual_seed(2)) for _ in range(2)]
    LeastSquaresLearner(nets[0]).step(q, dq, dx)
    chunked = LeastSquaresLearner(nets[1])
    for sl in (slice(0, 100), slice(100, 250), slice(250, 300)):
        chunked.step(q[sl], dq[sl], dx[sl])
    torch.testing.assert_close(nets[1].linear_parameters(), nets[0].linear_parameters(), rtol=1e-5, atol=1e-6)


def test_per_pair_least_squares_runs_and_fits(finger64):
    net = DirectNet(finger64.lower, finger64.upper, n_basis=8, shared_context=False, dtype=torch.float64)
    bab = Babbler(finger64, 200, generator=torch.Generator().manual_seed(6))
    learner = LeastSquaresLearner(net)
    first = float(learner.step(*bab.cycle()))
    for _ in range(3):
        last = float(learner.step(*bab.cycle()))
    assert last < 0.5 * first


def test_bad_learner_arguments(finger64):
    net = DirectNet(finger64.lower, finger64.upper, n_basis=4)
    with pytest.raises(ValueError, match="learner: expected one of"):
        make_learner("newton", net)
    with pytest.raises(ValueError, match="lr"):
        GradientLearner(net, lr=-1.0)
    with pytest.raises(ValueError, match="forgetting"):
        LeastSquaresLearner(net, forgetting=0.0)
    with pytest.raises(ValueError, match="batch"):
        Babbler(finger64, 0)


def test_hybrid_learner_solves_then_adapts_the_context(finger64):
    from cortex_ik.babbling import HybridLearner

    net = DirectNet(finger64.lower, finger64.upper, n_basis=8, shared_context=False, dtype=torch.float64,
                    generator=torch.Generator().manual_seed(3))
    bab = Babbler(finger64, 100, generator=torch.Generator().manual_seed(4))
    learner = make_learner("lstsq-adam", net, switch_after=300)
    assert isinstance(learner, HybridLearner)
    mu0 = net.mu.detach().clone()
    for _ in range(3):  # least squares: w, z solved, the centres stay
        learner.step(*bab.cycle())
    assert torch.equal(net.mu, mu0) and learner.seen == 300
    solved = net.linear_parameters().detach().clone()
    for _ in range(3):  # Adam: every parameter moves, the per-(i, j) centres apart from each other
        learner.step(*bab.cycle())
    assert not torch.equal(net.mu, mu0)
    assert not torch.equal(net.mu[0, 0], net.mu[1, 2])
    assert not torch.equal(net.linear_parameters(), solved)
    with pytest.raises(ValueError, match="switch_after"):
        make_learner("lstsq-adam", net, switch_after=-1)


@pytest.mark.parametrize("shared, forgetting", [(True, 1.0), (False, 1.0), (True, 0.9)])
def test_normal_equations_are_the_features_gram(finger64, shared, forgetting):
    """ΦᵀΦ (its lower triangle, the only one accumulated) and ΦᵀΘ^R, accumulated in place minibatch by minibatch,
    are those of the features (any group layout, with forgetting), on a finger and on a padded hand; the solve
    gives the ridge solution of the full symmetric matrix."""
    from cortex_ik.hand import Hand

    for plant in (finger64, Hand(dtype=torch.float64)):
        net = DirectNet(plant.lower, plant.upper, joint_mask=getattr(plant, "joint_mask", None), n_basis=4,
                        shared_context=shared, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
        learner = LeastSquaresLearner(net, forgetting=forgetting)
        bab = Babbler(plant, 30, generator=torch.Generator().manual_seed(4))
        gram = moment = 0.0
        for _ in range(3):
            q, dq, dx = bab.cycle()
            learner.step(q, dq, dx, solve=False)
            f = net.features(q, dx)  # (B, *F, g, X)
            gram = forgetting * gram + torch.einsum("b...gx,b...gy->...gxy", f, f)
            moment = forgetting * moment + torch.einsum("b...gx,b...i->...gxi", f, dq)
        lower = torch.ones(gram.shape[-2:], dtype=torch.bool).tril()
        torch.testing.assert_close(learner.gram[..., lower], gram[..., lower], rtol=1e-12, atol=1e-15)
        torch.testing.assert_close(learner.moment, moment, rtol=1e-12, atol=1e-15)
        diag = torch.diagonal(gram, dim1=-2, dim2=-1)
        n_real = net.feature_mask().sum(-1).to(gram.dtype)[..., None]
        scale = diag.sum(-1) / n_real if not bool(net.feature_mask().all()) else diag.mean(-1)
        eye = torch.eye(gram.shape[-1], dtype=gram.dtype)
        exact = torch.linalg.solve(gram + learner.ridge * scale[..., None, None] * eye, moment)  # (*F, g, X, n)
        exact = exact[..., 0, :, :].mT if shared else torch.diagonal(exact, dim1=-3, dim2=-1).mT
        torch.testing.assert_close(learner.solve(), exact, rtol=1e-7, atol=1e-10)


def test_solver_threads_are_the_learners_own_and_restored(finger64):
    """A learner's ``threads`` apply to its products and solves only: torch's setting is restored after each call,
    the answer is the one-thread answer to rounding, and a bad count is a one-line error."""
    from cortex_ik.training import BabbleConfig, Trainer

    before = torch.get_num_threads()
    q, dq, dx = Babbler(finger64, 200, generator=torch.Generator().manual_seed(5)).cycle()
    nets = [DirectNet(finger64.lower, finger64.upper, n_basis=8, dtype=torch.float64,
                      generator=torch.Generator().manual_seed(2)) for _ in range(2)]
    LeastSquaresLearner(nets[0], threads=1).step(q, dq, dx)
    LeastSquaresLearner(nets[1], threads=2).step(q, dq, dx)
    assert torch.get_num_threads() == before
    torch.testing.assert_close(nets[1].linear_parameters(), nets[0].linear_parameters(), rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match="^threads: expected a positive integer, got 0"):
        LeastSquaresLearner(nets[0], threads=0)
    trainer = Trainer(BabbleConfig(movements=100, eval_points=1, n_basis=4, probe_size=8))
    trainer.set_solver_threads(2)
    assert trainer.learner.threads == 2
    with pytest.raises(ValueError, match="^threads: expected a positive integer"):
        trainer.set_solver_threads(-1)


def test_saved_normal_equations_resume_the_solve_bit_for_bit_even_if_not_exactly_symmetric(finger64):
    """The products the learner accumulates need not be symmetric to the last bit (that depends on the BLAS
    kernel); the saved triangle is the one the Cholesky solve reads, so a loaded learner solves exactly as the
    original does, and the older upper-triangle layout still loads as a symmetric matrix."""
    q, dq, dx = Babbler(finger64, 200, generator=torch.Generator().manual_seed(7)).cycle()

    def learner():
        net = DirectNet(finger64.lower, finger64.upper, n_basis=8, dtype=torch.float64,
                        generator=torch.Generator().manual_seed(2))
        return LeastSquaresLearner(net)

    original = learner()
    original.step(q, dq, dx, solve=False)
    gram = original.gram
    noise = torch.triu(torch.rand(gram.shape, generator=torch.Generator().manual_seed(1), dtype=gram.dtype), 1)
    gram.add_(noise * 1e-12 * gram.abs().max())  # the upper triangle a last bit off
    assert not torch.equal(gram, gram.transpose(-1, -2))
    loaded = learner()
    loaded.load_state_dict(original.state_dict())
    assert torch.equal(loaded.solve(), original.solve())
    rows, cols = torch.triu_indices(gram.shape[-1], gram.shape[-1])
    upper = {"gram_triu": gram[..., rows, cols], "moment": original.moment}
    full = LeastSquaresLearner.saved_gram(upper)
    assert torch.equal(full, full.transpose(-1, -2)) and torch.equal(full.triu(), gram.triu())


@pytest.mark.parametrize(("tips", "layouts"), [
    (None, [(slice(0, 3), 5), (slice(3, 5), 6)]),  # FF MF RF | LF TH: consecutive, solved through views
    (("rh_fftip", "rh_lftip", "rh_mftip"), [([0, 2], 5), (slice(1, 2), 6)]),  # FF and MF apart: an index
])
def test_a_hands_fingers_are_solved_at_their_own_size_each_as_alone(tips, layouts):
    """A padded hand's normal equations are solved per joint count over the real features only: on the Shadow hand
    the three 4-joint fingers at 960² (not 1152²) and the two 5-joint ones at 1152². Each finger's (w, z) is what a
    one-finger learner fed that finger's movements solves, and its padded coefficients are exactly 0, whether a
    layout's fingers lie next to each other on the finger axis or not."""
    from cortex_ik.hand import Hand

    hand = Hand("robots/shadow_hand.urdf", tips, dtype=torch.float64)
    net = DirectNet(hand.lower, hand.upper, joint_mask=hand.joint_mask, n_basis=8, dtype=torch.float64,
                    generator=torch.Generator().manual_seed(2))
    learner = LeastSquaresLearner(net)
    assert [(f if isinstance(f, slice) else f.tolist(), m) for f, m in learner._layouts] == layouts
    last = hand.n_fingers - 1  # TH (5 joints); in the second order MF, on the far side of LF from FF
    bab = Babbler(hand, 40, generator=torch.Generator().manual_seed(5))
    alone = [LeastSquaresLearner(net.finger(f)) for f in (0, last)]
    for _ in range(6):  # 240 movements, more than a 5-joint finger's 144 features
        q, dq, dx = bab.cycle()
        learner.step(q, dq, dx, solve=False)
        for f, one in zip((0, last), alone, strict=True):
            n = int(hand.joint_mask[f].sum())
            one.step(q[:, f, :n], dq[:, f, :n], dx[:, f], solve=False)
    for _ in range(2):  # the second solve reuses the first's work matrices
        solved = learner.solve()  # (F, W, X)
    padded = ~net.feature_mask()  # (F, X)
    for f, one in zip((0, last), alone, strict=True):
        n = int(hand.joint_mask[f].sum())
        assert bool(padded[f].any()) == (n < hand.width)  # a 4-joint finger's padding
        assert float(solved[f][:, padded[f]].abs().sum()) == 0.0
        assert float(solved[f, n:].abs().sum()) == 0.0  # no fifth joint to move
        want = one.solve()
        torch.testing.assert_close(solved[f, :n][:, ~padded[f]], want, rtol=1e-10,
                                   atol=1e-11 * float(want.abs().max()))  # rounding, through cond ~5e4
