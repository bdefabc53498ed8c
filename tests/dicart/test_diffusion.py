import torch

from dicart.diffusion import DiscreteDiffusion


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
        for reverse in ("flow", "vanilla"):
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
    nxt = d._flow_step(x, x0_hat, a_t=0.2, a_s=0.5, generator=torch.Generator().manual_seed(3), tau=1.0)
    still = (nxt == 8).float().mean().item()
    assert abs(still - (1 - 0.5) / (1 - 0.2)) < 0.02
