"""Discrete diffusion over pose tokens, with the reformulated reverse process (flow decider).

Every token is a categorical variable over its own K bins plus [MASK] (index K). Each token
slot has its own vocabulary, so the transition matrix is block-diagonal by construction:
rotation tokens never move into translation bins and back.

Forward: q(x_t | x_0) = alpha_t x_0 + (1 - alpha_t) q_noise, with alpha_t falling linearly
from 1 (t = 0) to 0 (t = T) and q_noise the [MASK] state, optionally mixed with uniform bins
(``uniform_mix``).

Loss: cross-entropy of the predicted x_0 distribution against smooth labels, on the tokens
that are still noisy (x_t != x_0), or with ``score_clean`` on every token (so the network
learns to judge a decoded token, which routing needs), weighted by 1 - t/T as in
Reparameterized Discrete Diffusion (Zheng et al. 2023).

Reverse processes (``REVERSE_PROCESSES``; how we read the paper, in the package README):

- ``flow`` (default), the flow decider with confidence routing: at every step the network
  predicts x0 at *every* position, decoded ones included, and the decider sets each token's
  direction: the n_s = round(L alpha_s) positions whose prediction is most confident take
  x0_hat (a decoded token is kept if x0_hat agrees and revised if not), every other position
  returns to noise (a fresh q_noise draw) and is decoded again later. Confidence is
  log p(x0_hat | x_t) plus ``tau (1 - alpha_s)`` Gumbel noise (``tau = 0``: deterministic).
  Revision needs a network trained to judge decoded tokens: noise mixed with uniform bins
  (``uniform_mix > 0``) and the loss on every position (``score_clean``).
- ``commit``: the paper's equations as written. b_t = 1{x_t = x0_hat}. If b_t = 1 the token
  stays with probability lambda1 or is reset to noise; if b_t = 0 it jumps to x0_hat with
  probability lambda2 or stays noisy, drawn from beta_t x_t + (1 - beta_t) q_noise, where
  beta_t = alpha_t / alpha_{t-1}, lambda2 = (alpha_{t-1} - alpha_t) / (1 - alpha_t) and
  lambda1 = 1 - (1 - beta_t)(1 - alpha_{t-1}) q_noise(x_t) / (alpha_t + (1 - alpha_t) q_noise(x_t)).
  For a known x0 the two branches are exactly the posterior q(x_{t-1} | x_t, x0)
  (``tests/dicart/model/test_diffusion.py`` checks this against Bayes' rule on the transition
  matrices). Under pure [MASK] noise lambda1 = 1 on every decoded token, so nothing is ever
  reset: a token is committed, once, to the argmax of the prediction that unmasked it.
- ``vanilla``: the D3PM reverse step (Austin et al. 2021, eq. 4), for the paper's ablation:
  p(x_{t-1} = v | x_t) proportional to sum_x0 q(x_t | x_{t-1} = v) q(x_{t-1} = v | x0) p(x0 | x_t),
  which for a one-hot p(x0 | x_t) is the posterior again.

Both reverse processes may skip steps (``n_steps < T``): a step from t to s < t uses
alpha_t and alpha_s in place of alpha_{t-1}, the forward process from s to t being of the
same form with beta = alpha_t / alpha_s.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import torch
import torch.nn.functional as F

from dicart.errors import ConfigError

Denoiser = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
"""(x_t (B, L) int64, t (B,) int64) -> x0 logits (B, L, K)."""

REVERSE_PROCESSES = ("flow", "commit", "vanilla")
"""The reverse processes :meth:`DiscreteDiffusion.sample` runs (see the module docstring)."""


@dataclasses.dataclass(frozen=True)
class DiscreteDiffusion:
    """The schedule, the forward process, the loss and the reverse processes.

    Attributes:
        bins: K.
        steps: T.
        uniform_mix: Share of uniform bins in q_noise (0: pure absorbing [MASK]).
    """

    bins: int = 360
    steps: int = 100
    uniform_mix: float = 0.0

    @property
    def mask_id(self) -> int:
        """Index of the [MASK] state (K)."""
        return self.bins

    def alpha(self, t: torch.Tensor) -> torch.Tensor:
        """alpha_t = 1 - t / T."""
        return 1.0 - t.float() / self.steps

    def q_noise(self, x: torch.Tensor) -> torch.Tensor:
        """Probability (same shape as ``x``) of the state ``x`` under q_noise."""
        u = self.uniform_mix
        return torch.where(
            x == self.mask_id,
            torch.full_like(x, 1.0 - u, dtype=torch.float32),
            torch.full_like(x, u / self.bins, dtype=torch.float32),
        )

    def sample_noise(self, shape: tuple[int, ...], generator: torch.Generator | None = None) -> torch.Tensor:
        """States (``shape``, int64) drawn from q_noise: [MASK], or with probability
        ``uniform_mix`` a uniformly drawn bin."""
        x = torch.full(shape, self.mask_id, dtype=torch.int64)
        if self.uniform_mix > 0:
            use_uniform = torch.rand(shape, generator=generator) < self.uniform_mix
            x = torch.where(use_uniform, torch.randint(0, self.bins, shape, generator=generator), x)
        return x

    def q_sample(self, x0: torch.Tensor, t: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """x_t ~ q(x_t | x_0) for x0 (B, L) and t (B,)."""
        keep = torch.rand(x0.shape, generator=generator) < self.alpha(t)[:, None]
        return torch.where(keep, x0, self.sample_noise(tuple(x0.shape), generator))

    def loss(
        self,
        logits: torch.Tensor,
        x0: torch.Tensor,
        xt: torch.Tensor,
        t: torch.Tensor,
        soft_labels: torch.Tensor,
        score_clean: bool = False,
    ) -> torch.Tensor:
        """Reweighted cross-entropy on the noisy tokens (or on all of them).

        Args:
            logits: (B, L, K) predicted x0 logits.
            x0: (B, L) clean tokens.
            xt: (B, L) noisy tokens.
            t: (B,) steps.
            soft_labels: (B, L, K) smooth targets.
            score_clean: Score the prediction at every position, the clean ones too.
        """
        noisy = torch.ones_like(xt, dtype=torch.float32) if score_clean else (xt != x0).float()  # (B, L)
        ce = -(soft_labels * F.log_softmax(logits, dim=-1)).sum(-1)  # (B, L)
        weight = (1.0 - t.float() / self.steps)[:, None] + 1.0 / self.steps  # RDM 1 - t/T, kept > 0 at t = T
        return (ce * noisy * weight).sum() / noisy.sum().clamp(min=1.0)

    @torch.no_grad()
    def sample(
        self,
        denoiser: Denoiser,
        batch: int,
        length: int,
        reverse: str = "flow",
        n_steps: int | None = None,
        generator: torch.Generator | None = None,
        tau: float = 1.0,
        on_step: Callable[[int, torch.Tensor, torch.Tensor, torch.Tensor], None] | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Run the reverse process from x_T ~ q_noise; returns (x0 tokens (B, L), and per token the
        predicted x0 distribution (B, L, K) of the step at which it took its final value).

        The steps t_0 = T > t_1 > ... > t_n = 0 are evenly spaced; the denoiser is called at
        every t_i but the last with the current states and t_i.

        Args:
            denoiser: The network.
            batch: B.
            length: L.
            reverse: One of :data:`REVERSE_PROCESSES`.
            n_steps: Reverse steps (<= T, evenly spaced; default T).
            generator: Random source.
            tau: ``flow``: scale of the Gumbel noise on the routing confidences (0: none).
            on_step: Called after every step with (t, x_t, x_s, the predicted x0 distribution
                (B, L, K) at t): what ``apeloop bench-dicart --trace`` reads.
        """
        if reverse not in REVERSE_PROCESSES:
            raise ConfigError(f"reverse must be one of {REVERSE_PROCESSES}, got {reverse!r}")
        n = n_steps or self.steps
        ts = torch.linspace(self.steps, 0, n + 1).round().long()
        x = self.sample_noise((batch, length), generator)
        probs = torch.full((batch, length, self.bins), 1.0 / self.bins)
        final = probs.clone()  # per token: the distribution it was decoded from when it took its value
        for t, s in zip(ts[:-1].tolist(), ts[1:].tolist(), strict=True):
            tt = torch.full((batch,), t, dtype=torch.int64)
            probs = F.softmax(denoiser(x, tt), dim=-1)
            x0_hat = probs.argmax(-1)
            if self.uniform_mix == 0.0 and reverse != "flow":
                # The loss never scores predictions at clean positions; with absorbing noise every
                # non-[MASK] token is clean, so it is its own x0 (and keeps its distribution).
                unmasked = x != self.mask_id
                x0_hat = torch.where(unmasked, x, x0_hat)
                probs = torch.where(unmasked[..., None], final, probs)
            a_t, a_s = 1.0 - t / self.steps, 1.0 - s / self.steps
            if s == 0:
                x_next = x0_hat
            elif reverse == "flow":
                x_next = self.route_step(x0_hat, probs, a_s, generator, tau)
            elif reverse == "commit":
                x_next = self.commit_step(x, x0_hat, a_t, a_s, generator)
            else:
                x_next = self.vanilla_step(x, probs, a_t, a_s, generator)
            # flow re-decides every token from this step's prediction; the others keep the
            # distribution of the step at which the token took its value
            changed = (x_next == x0_hat) if reverse == "flow" else (x_next != x) & (x_next != self.mask_id)
            final = torch.where(changed[..., None], probs, final)
            if on_step is not None:
                on_step(t, x, x_next, probs)
            x = x_next
            if s == 0:
                break
        return x, final

    @staticmethod
    def _gumbel(shape: tuple[int, ...], generator: torch.Generator | None) -> torch.Tensor:
        u = torch.rand(shape, generator=generator).clamp(1e-12, 1 - 1e-12)
        return -torch.log(-torch.log(u))

    def _bernoulli(self, p: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
        """A binary choice with probability ``p`` (any shape), drawn by the Gumbel-max trick."""
        logits = torch.stack([torch.log(p.clamp(1e-12, 1.0)), torch.log((1 - p).clamp(1e-12, 1.0))], dim=-1)
        return (logits + self._gumbel(tuple(logits.shape), generator)).argmax(-1) == 0

    def route_step(
        self,
        x0_hat: torch.Tensor,
        probs: torch.Tensor,
        a_s: float,
        generator: torch.Generator | None = None,
        tau: float = 0.0,
    ) -> torch.Tensor:
        """One step of the flow decider with confidence routing (the module docstring).

        Args:
            x0_hat: (B, L) the prediction's argmax at every position.
            probs: (B, L, K) the predicted p(x0 | x_t).
            a_s: alpha at the next step s: round(L a_s) tokens per row take x0_hat.
            generator: Random source (the noise draws and, with ``tau > 0``, the Gumbel noise).
            tau: Scale of the Gumbel noise on the confidences, times (1 - a_s).

        Returns:
            x_s (B, L): x0_hat at the most confident positions, a q_noise draw elsewhere.
        """
        score = torch.log(probs.gather(-1, x0_hat[..., None])[..., 0].clamp(min=1e-12))  # (B, L)
        if tau > 0:
            score = score + tau * (1.0 - a_s) * self._gumbel(tuple(score.shape), generator)
        n_keep = round(x0_hat.shape[-1] * a_s)
        keep = torch.zeros_like(x0_hat, dtype=torch.bool)
        if n_keep > 0:
            keep.scatter_(-1, score.topk(n_keep, dim=-1).indices, True)
        return torch.where(keep, x0_hat, self.sample_noise(tuple(x0_hat.shape), generator))

    def commit_coefficients(self, x: torch.Tensor, a_t: float, a_s: float) -> tuple[torch.Tensor, float, float]:
        """The flow decider's probabilities for the reverse step from t to s < t.

        Args:
            x: (B, L) current states x_t.
            a_t: alpha at the current step t.
            a_s: alpha at the next step s < t (so a_s > a_t).

        Returns:
            lambda1 (B, L) (stay when x_t = x0_hat), lambda2 (jump to x0_hat otherwise) and
            beta = a_t / a_s (otherwise keep x_t rather than a fresh noise draw).
        """
        beta = a_t / a_s
        qn = self.q_noise(x)
        lam2 = (a_s - a_t) / max(1.0 - a_t, 1e-12)
        lam1 = 1.0 - (1.0 - beta) * (1.0 - a_s) * qn / (a_t + (1.0 - a_t) * qn)
        return lam1, lam2, beta

    def commit_step(
        self,
        x: torch.Tensor,
        x0_hat: torch.Tensor,
        a_t: float,
        a_s: float,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """One ``commit`` step (the paper's equations): x_s (B, L) from x_t (B, L) and x0_hat (B, L)."""
        lam1, lam2, beta = self.commit_coefficients(x, a_t, a_s)
        b = x == x0_hat
        stay = self._bernoulli(lam1, generator)
        jump = self._bernoulli(torch.full_like(lam1, lam2), generator)
        keep_noisy = self._bernoulli(torch.full_like(lam1, beta), generator)
        fresh = self.sample_noise(tuple(x.shape), generator)
        noisy_next = torch.where(keep_noisy, x, fresh)
        return torch.where(b, torch.where(stay, x, fresh), torch.where(jump, x0_hat, noisy_next))

    def vanilla_posterior(self, x: torch.Tensor, probs: torch.Tensor, a_t: float, a_s: float) -> torch.Tensor:
        """D3PM's p(x_s | x_t) (B, L, K+1) for states x_t (B, L) and predicted p(x0 | x_t) (B, L, K)."""
        beta = a_t / a_s
        k1 = self.bins + 1
        states = torch.arange(k1)
        qn_states = self.q_noise(states)  # (K+1,)
        # q(x_t | x_s = v) for every v: (B, L, K+1)
        same = (x[..., None] == states).float()
        q_xt_given_v = beta * same + (1 - beta) * self.q_noise(x)[..., None]
        # q(x_s = v | x0) marginalised over p(x0): alpha_s p(v) + (1 - alpha_s) q_noise(v)
        p0 = torch.cat([probs, torch.zeros(*probs.shape[:-1], 1)], dim=-1)  # (B, L, K+1): x0 is never [MASK]
        prior = a_s * p0 + (1 - a_s) * qn_states
        post = q_xt_given_v * prior
        return post / post.sum(-1, keepdim=True).clamp(min=1e-12)

    def vanilla_step(
        self, x: torch.Tensor, probs: torch.Tensor, a_t: float, a_s: float, generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """One D3PM reverse step: x_s (B, L) drawn from :meth:`vanilla_posterior`."""
        post = self.vanilla_posterior(x, probs, a_t, a_s)
        flat = post.reshape(-1, self.bins + 1)  # (B * L, K+1)
        return torch.multinomial(flat, 1, generator=generator).reshape(x.shape)
