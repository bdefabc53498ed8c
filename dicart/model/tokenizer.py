"""Pose tokens: every part's pose as 3 Euler-angle and 3 translation tokens of K bins each.

Rotations use the extrinsic ``zyx`` Euler convention (scipy's lowercase), in the model's frame
(:mod:`dicart.frames`): there its middle angle stays at least 58 degrees away from gimbal lock
for drawers and laptop lids alike (measured on rendered validation data;
``tests/dicart/model/test_tokenizer_on_tasks.py`` checks the margin on the tasks' poses). The first and last angles are periodic over
[-pi, pi) (bin 0 neighbours bin K-1); the middle angle spans only [-pi/2, pi/2] and is binned
over that range. Translations are the part's box centre relative to the point-cloud
centroid, binned uniformly over [-range, range] per axis.

Decoding takes bin centres; :meth:`PoseTokenizer.decode_probs` refines them with the predicted
distribution: a circular (atan2) mean for the periodic angles, a local expectation around the
most likely bin for the others (over the bins of a window that exist: at the ends of the range
the window is cut, never wrapped or padded).

Token layout of an object: parts in the category's order (root first), 6 tokens each:
``[euler_0, euler_1, euler_2, t_x, t_y, t_z]``; the token of slot ``s`` takes values 0..K-1,
and K is the [MASK] state of the diffusion.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from scipy.spatial.transform import Rotation

EULER = "zyx"
TOKENS_PER_PART = 6
PERIODIC = (True, False, True, False, False, False)  # per token slot within a part


@dataclasses.dataclass(frozen=True)
class PoseTokenizer:
    """Uniform binning of part poses.

    Attributes:
        bins: K, bins per token (the [MASK] state is index K).
        trans_range: Half-width of the translation range, metres.
    """

    bins: int = 360
    trans_range: float = 0.5

    @property
    def mask_id(self) -> int:
        """Index of the [MASK] state (K)."""
        return self.bins

    def _lo_hi(self, slot: int) -> tuple[float, float]:
        """Range (lo, hi) a token slot bins uniformly: radians for the angles, metres otherwise."""
        if slot == 1:
            return -np.pi / 2, np.pi / 2
        if slot in (0, 2):
            return -np.pi, np.pi
        return -self.trans_range, self.trans_range

    def encode(self, rotations: np.ndarray, translations: np.ndarray) -> np.ndarray:
        """Tokens (..., P * 6) int64 of rotations (..., P, 3, 3) and centroid-relative
        translations (..., P, 3) in metres. Values outside a bounded slot's range take its
        first or last bin; periodic angles wrap."""
        shape = rotations.shape[:-2]  # (..., P)
        euler = Rotation.from_matrix(rotations.reshape(-1, 3, 3)).as_euler(EULER).reshape(*shape, 3)  # (..., P, 3)
        values = np.concatenate([euler, translations], axis=-1)  # (..., P, 6)
        tokens = np.empty(values.shape, dtype=np.int64)
        for slot in range(TOKENS_PER_PART):
            lo, hi = self._lo_hi(slot)
            x = (values[..., slot] - lo) / (hi - lo) * self.bins
            tokens[..., slot] = (
                np.mod(np.floor(x), self.bins) if PERIODIC[slot] else np.clip(np.floor(x), 0, self.bins - 1)
            )
        return tokens.reshape(*shape[:-1], -1)  # (..., P * 6)

    def centres(self, slot: int) -> np.ndarray:
        """Bin centres (K,) of a token slot."""
        lo, hi = self._lo_hi(slot)
        return lo + (np.arange(self.bins) + 0.5) * (hi - lo) / self.bins

    def decode(self, tokens: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotations (..., P, 3, 3) and translations (..., P, 3) of tokens (..., P * 6), from bin
        centres."""
        t = tokens.reshape(*tokens.shape[:-1], -1, TOKENS_PER_PART)  # (..., P, 6)
        values = np.stack([self.centres(s)[t[..., s]] for s in range(TOKENS_PER_PART)], axis=-1)
        return self._to_pose(values)

    def decode_probs(self, probs: np.ndarray, window: int = 4) -> tuple[np.ndarray, np.ndarray]:
        """Refined decoding from per-token distributions.

        Args:
            probs: (..., P * 6, K) per-token distributions over the bins.
            window: Half-width (bins) of the local expectation of the bounded slots.

        Returns:
            Rotations (..., P, 3, 3) and translations (..., P, 3), metres.
        """
        p = probs.reshape(*probs.shape[:-2], -1, TOKENS_PER_PART, self.bins)  # (..., P, 6, K)
        values = np.empty(p.shape[:-1])  # (..., P, 6)
        for s in range(TOKENS_PER_PART):
            c = self.centres(s)
            ps = p[..., s, :]  # (..., P, K)
            if PERIODIC[s]:
                values[..., s] = np.arctan2((ps * np.sin(c)).sum(-1), (ps * np.cos(c)).sum(-1))
            else:
                k = ps.argmax(-1)
                idx = k[..., None] + np.arange(-window, window + 1)  # (..., P, 2 * window + 1)
                inside = (idx >= 0) & (idx < self.bins)  # the window is cut at the ends of the range
                idx = np.clip(idx, 0, self.bins - 1)
                w = np.take_along_axis(ps, idx, axis=-1) * inside
                values[..., s] = (w * c[idx]).sum(-1) / np.maximum(w.sum(-1), 1e-12)
        return self._to_pose(values)

    @staticmethod
    def _to_pose(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotations (..., P, 3, 3) and translations (..., P, 3) of token values (..., P, 6)."""
        shape = values.shape[:-1]
        rot = (
            Rotation.from_euler(EULER, values[..., :3].reshape(-1, 3)).as_matrix().reshape(*shape, 3, 3)
        )  # (..., P, 3, 3)
        return rot, values[..., 3:]

    def slot_of(self, n_tokens: int) -> torch.Tensor:
        """Slot index (0..5) of every token position of a sequence of ``n_tokens``."""
        return torch.arange(n_tokens) % TOKENS_PER_PART

    def soft_labels(self, tokens: torch.Tensor, sigma: float = 1.0) -> torch.Tensor:
        """'Smooth classification' targets (..., L, K) of tokens (..., L): a Gaussian of ``sigma``
        bins around the true bin, normalised over the K bins; the distance between bins is
        circular for the periodic angles (bin 0 neighbours bin K-1) and linear for the others."""
        k = torch.arange(self.bins, device=tokens.device)
        d = (k - tokens[..., None]).abs().float()
        periodic = torch.tensor(PERIODIC, device=tokens.device)[self.slot_of(tokens.shape[-1]).to(tokens.device)]
        d = torch.where(periodic[..., None], torch.minimum(d, self.bins - d), d)
        w = torch.exp(-0.5 * (d / sigma) ** 2)
        return w / w.sum(-1, keepdim=True)
