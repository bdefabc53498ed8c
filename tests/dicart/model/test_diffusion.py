"""The discrete diffusion against brute-force computations from its transition matrices."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from dicart.model.diffusion import DiscreteDiffusion

pytestmark = pytest.mark.unit

K, T = 4, 5  # a vocabulary small enough to enumerate: bins 0..3, [MASK] = 4


def _q_noise(mix: float) -> np.ndarray:
    """q_noise over the K + 1 states."""
    return np.r_[np.full(K, mix / K), 1.0 - mix]


def _alpha(t: int) -> float:
    return 1.0 - t / T


def _step_matrix(t: int, mix: float) -> np.ndarray:
    """Q_t[v, w] = q(x_t = w | x_{t-1} = v) = beta_t [v = w] + (1 - beta_t) q_noise(w)."""
    beta = _alpha(t) / _alpha(t - 1)
    return beta * np.eye(K + 1) + (1 - beta) * _q_noise(mix)[None]


def _between(s: int, t: int, mix: float) -> np.ndarray:
    """q(x_t | x_s) as the product of the one-step matrices s+1..t."""
    out = np.eye(K + 1)
    for u in range(s + 1, t + 1):
        out = out @ _step_matrix(u, mix)
    return out


def _posterior(i: int, j: int, s: int, t: int, mix: float) -> np.ndarray:
    """Bayes: q(x_s = v | x_t = j, x0 = i) = q(x_t = j | x_s = v) q(x_s = v | x0 = i) / q(x_t = j | x0 = i)."""
    joint = _between(s, t, mix)[:, j] * _between(0, s, mix)[i]
    return joint / _between(0, t, mix)[i, j]


PAIRS = [(5, 4), (4, 3), (2, 1), (1, 0), (5, 2), (3, 1), (5, 0)]  # (t, s), skipped steps too


@pytest.mark.parametrize("mix", [0.0, 0.5])
def test_the_forward_marginal_is_the_product_of_the_one_step_matrices(mix: float) -> None:
    for t in range(T + 1):
        want = _alpha(t) * np.eye(K + 1)[:K] + (1 - _alpha(t)) * _q_noise(mix)[None]
        np.testing.assert_allclose(_between(0, t, mix)[:K], want, atol=1e-12)
    d = DiscreteDiffusion(bins=K, steps=T, uniform_mix=mix)
    np.testing.assert_allclose(d.q_noise(torch.arange(K + 1)).numpy(), _q_noise(mix), rtol=1e-6)


@pytest.mark.parametrize("mix", [0.0, 0.5])
def test_the_flow_decider_branches_are_the_exact_posterior(mix: float) -> None:
    """For a known x0 = i: b = 1 (x_t = i) keeps x_t with lambda1, else draws q_noise; b = 0
    jumps to i with lambda2, else keeps x_t with beta or draws q_noise. Both are Bayes'
    posterior, for pure [MASK] noise (lambda1 = 1 on clean tokens) and for mixed noise."""
    d = DiscreteDiffusion(bins=K, steps=T, uniform_mix=mix)
    qn = _q_noise(mix)
    checked = 0
    for (t, s), i, j in itertools.product(PAIRS, range(K), range(K + 1)):
        if _between(0, t, mix)[i, j] == 0:  # x_t = j cannot come from x0 = i
            continue
        lam1, lam2, beta = d.commit_coefficients(torch.tensor([[j]]), _alpha(t), _alpha(s))
        onehot = np.eye(K + 1)
        if j == i:
            got = lam1.item() * onehot[j] + (1 - lam1.item()) * qn
        else:
            got = lam2 * onehot[i] + (1 - lam2) * (beta * onehot[j] + (1 - beta) * qn)
        np.testing.assert_allclose(got, _posterior(i, j, s, t, mix), atol=1e-6, err_msg=f"t={t} s={s} x0={i} xt={j}")
        checked += 1
    # pure [MASK]: x_t is x0 (impossible at t = T) or [MASK]; mixed: any state
    assert checked == (sum(K + K * (t < T) for t, _ in PAIRS) if mix == 0 else len(PAIRS) * K * (K + 1))


@pytest.mark.parametrize(
    ("mix", "i", "j", "t", "s"), [(0.0, 2, 4, 5, 3), (0.5, 1, 1, 4, 2), (0.5, 1, 3, 4, 2), (0.5, 0, 4, 3, 2)]
)
def test_commit_steps_are_drawn_with_the_posteriors_frequencies(mix: float, i: int, j: int, t: int, s: int) -> None:
    d = DiscreteDiffusion(bins=K, steps=T, uniform_mix=mix)
    n = 40_000
    x, x0_hat = torch.full((n, 1), j), torch.full((n, 1), i)
    nxt = d.commit_step(x, x0_hat, _alpha(t), _alpha(s), torch.Generator().manual_seed(4))
    freq = np.bincount(nxt.ravel().numpy(), minlength=K + 1) / n
    np.testing.assert_allclose(freq, _posterior(i, j, s, t, mix), atol=0.01)


@pytest.mark.parametrize("mix", [0.0, 0.5])
def test_the_vanilla_step_is_the_posterior_for_a_known_x0_and_d3pm_for_a_predicted_one(mix: float) -> None:
    d = DiscreteDiffusion(bins=K, steps=T, uniform_mix=mix)
    rng = np.random.default_rng(0)
    for (t, s), j in itertools.product(PAIRS, range(K + 1)):
        for i in range(K):
            if _between(0, t, mix)[i, j] == 0:
                continue
            probs = torch.nn.functional.one_hot(torch.tensor([[i]]), K).float()
            got = d.vanilla_posterior(torch.tensor([[j]]), probs, _alpha(t), _alpha(s))[0, 0].numpy()
            np.testing.assert_allclose(got, _posterior(i, j, s, t, mix), atol=1e-6)
        # a predicted p(x0): D3PM's p(x_s = v | x_t) proportional to sum_i q(x_t | x_s = v) q(x_s = v | x0 = i) p(i)
        p = rng.dirichlet(np.ones(K))
        want = sum(_between(s, t, mix)[:, j] * _between(0, s, mix)[i] * p[i] for i in range(K))
        if want.sum() == 0:
            continue
        got = d.vanilla_posterior(
            torch.tensor([[j]]), torch.tensor(p, dtype=torch.float32)[None, None], _alpha(t), _alpha(s)
        )
        np.testing.assert_allclose(got[0, 0].numpy(), want / want.sum(), atol=1e-6)


def test_forward_process_keeps_alpha_of_the_tokens() -> None:
    d = DiscreteDiffusion(bins=10, steps=100)
    g = torch.Generator().manual_seed(0)
    x0 = torch.randint(0, 10, (400, 50), generator=g)
    for t in (0, 30, 70, 100):
        xt = d.q_sample(x0, torch.full((400,), t), g)
        kept = (xt == x0).float().mean().item()
        assert abs(kept - (1 - t / 100)) < 0.01
        assert set(xt[xt != x0].unique().tolist()) <= {10}  # absorbing: noise is [MASK] only
    mixed = DiscreteDiffusion(bins=10, steps=100, uniform_mix=0.5)
    xt = mixed.q_sample(x0, torch.full((400,), 100), g)
    assert 0.4 < (xt == 10).float().mean().item() < 0.6 and xt.max() <= 10


def test_loss_is_on_noisy_tokens_only() -> None:
    d = DiscreteDiffusion(bins=4, steps=10)
    x0 = torch.tensor([[0, 1, 2]])
    labels = torch.nn.functional.one_hot(x0, 4).float()
    logits = torch.zeros(1, 3, 4)
    logits[0, 0, 3] = 50.0  # a wrong prediction on a clean token must not count
    xt = torch.tensor([[0, 4, 4]])
    loss = d.loss(logits, x0, xt, torch.tensor([5]), labels)
    assert torch.isclose(loss, torch.log(torch.tensor(4.0)) * (0.5 + 0.1))


def _perfect(target: torch.Tensor, bins: int):  # a denoiser that knows x0
    def f(xt: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        return torch.nn.functional.one_hot(target.expand(xt.shape[0], -1), bins).float() * 30.0

    return f


def test_both_reverse_processes_recover_x0_from_a_perfect_denoiser() -> None:
    for mix in (0.0, 0.3):
        d = DiscreteDiffusion(bins=12, steps=100, uniform_mix=mix)
        target = torch.randint(0, 12, (1, 24), generator=torch.Generator().manual_seed(1))
        for reverse in ("flow", "commit", "vanilla"):
            x, probs = d.sample(
                _perfect(target, 12),
                batch=3,
                length=24,
                reverse=reverse,
                n_steps=20,
                generator=torch.Generator().manual_seed(2),
            )
            assert torch.equal(x, target.expand(3, -1)), (mix, reverse)
            assert probs.shape == (3, 24, 12)


def test_flow_decider_unmasks_at_the_schedule_rate() -> None:
    # with a denoiser that is always right, the share of still-masked tokens after the step from
    # t to s is (1 - alpha_s) / (1 - alpha_t) of those masked before (lambda2 = jump probability)
    d = DiscreteDiffusion(bins=8, steps=100)
    x = torch.full((2000, 8), 8)
    x0_hat = torch.zeros(2000, 8, dtype=torch.int64)
    nxt = d.commit_step(x, x0_hat, a_t=0.2, a_s=0.5, generator=torch.Generator().manual_seed(3))
    still = (nxt == 8).float().mean().item()
    assert abs(still - (1 - 0.5) / (1 - 0.2)) < 0.02


class _Recorder:
    """A denoiser of random logits that records every (x_t, t) it is called with."""

    def __init__(self, bins: int) -> None:
        self.bins, self.gen = bins, torch.Generator().manual_seed(7)
        self.xs: list[torch.Tensor] = []
        self.ts: list[torch.Tensor] = []
        self.probs: list[torch.Tensor] = []

    def __call__(self, xt: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        logits = 3.0 * torch.randn(*xt.shape, self.bins, generator=self.gen)
        self.xs.append(xt.clone())
        self.ts.append(t.clone())
        self.probs.append(torch.softmax(logits, dim=-1))
        return logits


def test_unmasked_tokens_never_change_under_commit_with_pure_mask_noise() -> None:
    """A denoiser that changes its mind at every step: once a token leaves [MASK] it keeps its
    value to the end, and its returned distribution is the one it was decoded from."""
    d = DiscreteDiffusion(bins=K, steps=T * 4)
    rec = _Recorder(K)
    x, final = d.sample(rec, batch=64, length=6, reverse="commit", generator=torch.Generator().manual_seed(8))
    states = torch.stack([*rec.xs, x])  # (steps + 1, B, L): x_T, ..., x_0
    for b, pos in itertools.product(range(64), range(6)):
        trace = states[:, b, pos]
        first = int((trace != K).nonzero()[0])  # the first state in which it is unmasked
        assert (trace[first:] == trace[first]).all(), trace.tolist()
        torch.testing.assert_close(final[b, pos], rec.probs[first - 1][b, pos])


@pytest.mark.parametrize("mix", [0.0, 0.4])
def test_the_reverse_process_starts_from_the_prior_at_t_equals_T_on_an_even_grid(mix: float) -> None:
    d = DiscreteDiffusion(bins=K, steps=10, uniform_mix=mix)
    rec = _Recorder(K)
    d.sample(rec, batch=500, length=8, reverse="vanilla", n_steps=5, generator=torch.Generator().manual_seed(9))
    assert [int(t[0]) for t in rec.ts] == [10, 8, 6, 4, 2] and all((t == t[0]).all() for t in rec.ts)
    x_t = rec.xs[0]  # x_T ~ q_noise
    assert (x_t == K).float().mean().item() == pytest.approx(1.0 - mix, abs=0.02)
    if mix:
        counts = np.bincount(x_t[x_t != K].numpy(), minlength=K) / (x_t != K).sum().item()
        np.testing.assert_allclose(counts, np.full(K, 1 / K), atol=0.03)


def test_the_loss_of_a_single_noisy_token_is_its_weighted_cross_entropy() -> None:
    """The mean is over the noisy tokens: one noisy token gives its own reweighted
    cross-entropy, none gives 0."""
    d = DiscreteDiffusion(bins=K, steps=T)
    rng = np.random.default_rng(11)
    logits = torch.tensor(rng.normal(size=(1, 3, K)), dtype=torch.float32)
    labels = torch.tensor(rng.dirichlet(np.ones(K), size=(1, 3)), dtype=torch.float32)
    x0 = torch.tensor([[0, 1, 2]])
    t = torch.tensor([2])
    lp = logits[0, 1].double() - torch.logsumexp(logits[0, 1].double(), -1)
    want = -float((labels[0, 1].double() * lp).sum()) * (1 - 2 / T + 1 / T)
    assert float(d.loss(logits, x0, torch.tensor([[0, K, 2]]), t, labels)) == pytest.approx(want, rel=1e-5)
    assert float(d.loss(logits, x0, x0.clone(), t, labels)) == 0.0


def test_the_vanilla_posterior_is_normalised_per_token() -> None:
    """A batch of tokens, every one against the brute-force D3PM posterior of its own x_t and p(x0)."""
    mix = 0.5
    d = DiscreteDiffusion(bins=K, steps=T, uniform_mix=mix)
    rng = np.random.default_rng(12)
    x = torch.tensor([[0, K, 3], [K, 1, 1]])
    p = rng.dirichlet(np.ones(K), size=(2, 3))
    for t, s in PAIRS:
        got = d.vanilla_posterior(x, torch.tensor(p, dtype=torch.float32), _alpha(t), _alpha(s)).numpy()
        for b, pos in itertools.product(range(2), range(3)):
            j = int(x[b, pos])
            want = sum(_between(s, t, mix)[:, j] * _between(0, s, mix)[i] * p[b, pos, i] for i in range(K))
            np.testing.assert_allclose(got[b, pos], want / want.sum(), atol=1e-6, err_msg=f"t={t} s={s} {b},{pos}")


_DRAWS = {
    "sample_noise": lambda d, g: d.sample_noise((64, 8), g),
    "q_sample": lambda d, g: d.q_sample(torch.zeros(64, 8, dtype=torch.int64), torch.full((64,), 2), g),
    "commit_step": lambda d, g: d.commit_step(
        torch.tensor([[0, 1, K, 3]]).expand(64, -1), torch.tensor([[0, 2, 1, 3]]).expand(64, -1), 0.4, 0.6, g
    ),
    "vanilla_step": lambda d, g: d.vanilla_step(
        torch.tensor([[0, 1, K, 3]]).expand(64, -1), torch.full((64, 4, K), 1.0 / K), 0.4, 0.6, g
    ),
}


@pytest.mark.parametrize("name", sorted(_DRAWS))
@pytest.mark.parametrize("mix", [0.0, 0.5])
def test_every_draw_comes_from_the_given_generator(name: str, mix: float) -> None:
    """Reproducible from the generator alone, whatever torch's global generator does, which is
    left untouched."""
    d = DiscreteDiffusion(bins=K, steps=T, uniform_mix=mix)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        state = torch.get_rng_state()
        first = _DRAWS[name](d, torch.Generator().manual_seed(5))
        assert torch.equal(torch.get_rng_state(), state)
        torch.manual_seed(1)
        again = _DRAWS[name](d, torch.Generator().manual_seed(5))
    assert torch.equal(first, again)


def _grid_rand(n: int):
    """A stand-in for torch.rand that sweeps the grid 0, 1/n, ..., (n-1)/n along the last axis: a
    uniform draw on [0, 1) enumerated, so the frequencies it gives are exact probabilities."""

    def rand(*size, generator=None, **kwargs) -> torch.Tensor:
        shape = tuple(size[0]) if len(size) == 1 and not isinstance(size[0], int) else size
        assert shape[-1] == n
        return (torch.arange(n, dtype=torch.float32) / n).expand(*shape).clone()

    return rand


def test_the_forward_process_keeps_x0_with_probability_alpha_exactly(monkeypatch: pytest.MonkeyPatch) -> None:
    """Over an enumerated uniform draw, exactly alpha_t of the tokens keep x0; at t = T none does,
    the draw 0.0 (which torch.rand can return) included."""
    n, steps = 1024, 4
    d = DiscreteDiffusion(bins=K, steps=steps)
    monkeypatch.setattr(torch, "rand", _grid_rand(n))
    xt = d.q_sample(torch.zeros(steps + 1, n, dtype=torch.int64), torch.arange(steps + 1))
    assert (xt == 0).sum(-1).tolist() == [n * (steps - t) // steps for t in range(steps + 1)]
    assert ((xt == 0) | (xt == K)).all()


@pytest.mark.parametrize("mix", [0.25, 0.5, 1.0])
def test_noise_is_a_uniform_bin_with_probability_uniform_mix_exactly(
    mix: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    n = 1024
    d = DiscreteDiffusion(bins=K, steps=T, uniform_mix=mix)
    monkeypatch.setattr(torch, "rand", _grid_rand(n))
    x = d.sample_noise((1, n), torch.Generator().manual_seed(0))
    assert int((x != K).sum()) == round(mix * n) and int(x.max()) <= K and int(x.min()) >= 0


@pytest.mark.parametrize("u", [0.0, 1.0 - 2.0**-24])  # the ends of torch.rand's range [0, 1)
def test_a_binary_draw_at_the_ends_of_the_uniform_range_follows_the_likelier_option(
    u: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With the same uniform draw for both options their Gumbel noises are equal (and finite, even
    for a draw of 0.0), so the likelier option wins."""
    d = DiscreteDiffusion(bins=K, steps=T)
    monkeypatch.setattr(torch, "rand", lambda shape, generator=None: torch.full(tuple(shape), u))
    p = torch.tensor([0.0, 0.2, 0.45, 0.55, 0.9, 1.0])
    assert d._bernoulli(p, None).tolist() == (p > 0.5).tolist()


def test_the_loss_with_score_clean_counts_every_position() -> None:
    d = DiscreteDiffusion(bins=4, steps=10)
    x0 = torch.tensor([[0, 1, 2]])
    labels = torch.nn.functional.one_hot(x0, 4).float()
    logits = torch.zeros(1, 3, 4)
    logits[0, 0, 3] = 50.0  # wrong on the clean token 0: -log softmax = 50 + log(1 + 3 e^-50)
    xt = torch.tensor([[0, 4, 4]])
    per_token = torch.tensor([50.0, float(np.log(4.0)), float(np.log(4.0))])
    want = per_token.mean() * (0.5 + 0.1)
    assert torch.isclose(d.loss(logits, x0, xt, torch.tensor([5]), labels, score_clean=True), want, rtol=1e-5)


def _probs(rows: list[list[list[float]]]) -> torch.Tensor:
    return torch.tensor(rows, dtype=torch.float32)


def test_routing_keeps_the_most_confident_tokens_and_returns_the_rest_to_noise() -> None:
    """round(L alpha_s) positions take x0_hat, chosen by confidence; the others become [MASK]
    (pure [MASK] noise), whatever their current state."""
    d = DiscreteDiffusion(bins=3, steps=10)
    probs = _probs([[[0.9, 0.05, 0.05], [0.2, 0.5, 0.3], [0.1, 0.1, 0.8], [0.4, 0.35, 0.25]]])
    x0_hat = probs.argmax(-1)  # [0, 1, 2, 0]; confidences 0.9, 0.5, 0.8, 0.4
    for a_s, want in [(0.5, [0, 3, 2, 3]), (0.75, [0, 1, 2, 3]), (0.2, [0, 3, 3, 3]), (0.1, [3, 3, 3, 3])]:
        got = d.route_step(x0_hat, probs, a_s)
        assert got.tolist() == [want], a_s


def test_routing_noise_is_drawn_from_q_noise_and_tau_randomises_the_choice() -> None:
    d = DiscreteDiffusion(bins=4, steps=10, uniform_mix=0.5)
    n, length = 4000, 4
    probs = torch.tensor([0.7, 0.1, 0.1, 0.1])[None, None].expand(n, length, -1).clone()
    probs[:, 0] = torch.tensor([0.97, 0.01, 0.01, 0.01])  # position 0 is the most confident
    x0_hat = probs.argmax(-1)
    g = torch.Generator().manual_seed(0)
    out = d.route_step(x0_hat, probs, a_s=0.25, generator=g)  # one position keeps x0_hat
    assert (out[:, 0] == 0).all()
    rest = out[:, 1:]
    # the returned positions are fresh q_noise draws: [MASK] half the time, else a uniform bin
    assert (rest == 4).float().mean().item() == pytest.approx(0.5, abs=0.02)
    counts = np.bincount(rest[rest != 4].numpy(), minlength=4) / (rest != 4).sum().item()
    np.testing.assert_allclose(counts, np.full(4, 0.25), atol=0.02)
    # with tau > 0 the less confident positions are sometimes chosen: a Gumbel race
    noisy = d.route_step(x0_hat, probs, a_s=0.25, generator=g, tau=5.0)
    kept0 = (noisy[:, 0] == 0).float().mean().item()
    assert 0.3 < kept0 < 0.99


def _argmax(logits: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    probs = torch.softmax(logits, -1)
    return probs.argmax(-1), probs


def test_routing_revises_a_wrong_early_token_where_commit_keeps_it() -> None:
    """A denoiser that is confidently wrong about token 0 early (t > T/2) and right, more
    confidently, later. Routing revises the committed token; commit (the paper's equations
    under [MASK] noise) keeps the early mistake."""
    bins, steps, wrong, right = 5, 20, 1, 3

    def denoiser(xt: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        logits = torch.full((*xt.shape, bins), -4.0)
        logits[..., 0] = 4.0  # every other token: bin 0, moderately sure
        early = t[:, None] > steps // 2
        logits[..., 0, :] = -6.0
        logits[..., 0, wrong] = torch.where(early[:, 0], torch.tensor(8.0), torch.tensor(-6.0))
        logits[..., 0, right] = torch.where(early[:, 0], torch.tensor(-6.0), torch.tensor(9.0))
        return logits

    d = DiscreteDiffusion(bins=bins, steps=steps)
    g = torch.Generator().manual_seed(1)
    early = d.route_step(*_argmax(denoiser(torch.full((1, 6), bins), torch.tensor([steps]))), a_s=0.2)
    assert early[0, 0] == wrong  # routing decodes the wrong token first: the most confident one
    flow, _ = d.sample(denoiser, batch=200, length=6, reverse="flow", generator=g, tau=0.0)
    commit, _ = d.sample(denoiser, batch=200, length=6, reverse="commit", generator=g)
    assert (flow[:, 0] == right).all()
    # commit unmasks a token in the first half of the steps with probability 1/2, and keeps it
    assert (commit[:, 0] == wrong).float().mean().item() == pytest.approx(0.5, abs=0.12)
    assert (flow[:, 1:] == 0).all() and (commit[:, 1:] == 0).all()


def test_routing_decodes_every_token_once_alpha_reaches_one() -> None:
    """On the even grid the kept count follows round(L alpha_s): monotone, all at the end."""
    d = DiscreteDiffusion(bins=K, steps=T * 2)
    rec = _Recorder(K)
    x, final = d.sample(rec, batch=8, length=10, reverse="flow", generator=torch.Generator().manual_seed(2), tau=0.0)
    decoded = [int((xs != K).sum(-1).max()) for xs in rec.xs]
    assert decoded == [round(10 * (1 - t / (T * 2))) for t in range(T * 2, 0, -1)]
    assert (x != K).all()
    torch.testing.assert_close(final, rec.probs[-1])  # every token re-decided at the last step


def test_the_step_hook_sees_every_step_and_changes_nothing() -> None:
    diffusion = DiscreteDiffusion(bins=7, steps=10, uniform_mix=0.1)

    def denoiser(xt: torch.Tensor, t: torch.Tensor) -> torch.Tensor:  # unsure, and dependent on x_t and t
        bins = torch.arange(7, dtype=torch.float32)
        return torch.sin(bins * (xt[..., None].float() + 1) + t[:, None, None].float())

    seen: list[tuple[int, int, int]] = []

    def hook(t: int, x: torch.Tensor, x_next: torch.Tensor, probs: torch.Tensor) -> None:
        seen.append((t, int((x != diffusion.mask_id).sum()), int((x_next != diffusion.mask_id).sum())))
        assert probs.shape == (2, 5, 7)

    for reverse in ("flow", "commit", "vanilla"):
        seen.clear()
        plain = diffusion.sample(denoiser, 2, 5, reverse, 4, torch.Generator().manual_seed(3))
        hooked = diffusion.sample(denoiser, 2, 5, reverse, 4, torch.Generator().manual_seed(3), on_step=hook)
        assert torch.equal(plain[0], hooked[0]) and torch.equal(plain[1], hooked[1])
        assert [t for t, _, _ in seen] == [10, 8, 5, 2]  # round(linspace(10, 0, 5)) but the last
        assert seen[-1][2] == 10  # after the last step every token holds a bin


@pytest.mark.parametrize(("tau", "a_s"), [(1.0, 0.25), (2.0, 0.5)])
def test_routing_with_tau_keeps_a_position_with_the_gumbel_max_frequencies(tau: float, a_s: float) -> None:
    """Keeping round(L a_s) positions by log-confidence plus Gumbel noise of scale c = tau (1 - a_s)
    is the Gumbel-max trick: a position is kept first with probability proportional to its
    confidence to the power 1 / c (in proportion to the confidence itself at c = 1)."""
    d = DiscreteDiffusion(bins=K, steps=T)
    n, conf = 40_000, torch.tensor([0.7, 0.4, 0.3, 0.25])
    probs = ((1.0 - conf[:, None]) / (K - 1)).expand(-1, K).clone()
    probs[torch.arange(K), torch.arange(K)] = conf  # position i: x0_hat = i, with confidence conf[i]
    length = round(1 / a_s)  # one position kept per row
    x0_hat = torch.arange(K)[:length].expand(n, -1)
    probs = probs[:length].expand(n, -1, -1)
    out = d.route_step(x0_hat, probs, a_s, torch.Generator().manual_seed(13), tau=tau)
    kept = out != K
    assert (kept.sum(-1) == 1).all() and (out[kept] == x0_hat[kept]).all()
    w = conf[:length].double() ** (1.0 / (tau * (1.0 - a_s)))
    np.testing.assert_allclose(kept.double().mean(0).numpy(), (w / w.sum()).numpy(), atol=0.01)
