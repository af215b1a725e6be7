"""The calibrated sensor model: how Stage II's calibrated answer is distributed per state.

A generative ``P(o | s)`` over a few bins of the calibrated P(Interact). The POMDP and the
value-of-information gate use it to ask "what would one more answer look like?"; the
runtime belief filter uses the Bayes bridge on the actual answer instead (for a calibrated
``q``, ``q / pi`` is proportional to ``P(o | s)``, so the two agree).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from readtheroom.errors import ConfigError, DecisionError

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SensorModel:
    """``likelihood[s, k] = P(answer in bin k | s)`` for s in (Interact, Not).

    ``edges`` are the ``n_bins + 1`` bin edges over [0, 1] of the calibrated answer.
    """

    likelihood: FloatArray
    edges: FloatArray
    # The belief filter's evidence weight w (``BayesBridge``): what-if posteriors are
    # tempered the same way, so the gate and the POMDP expect the update the filter makes.
    evidence_weight: float = 1.0

    def __post_init__(self) -> None:
        lik = np.asarray(self.likelihood, dtype=float)
        edges = np.asarray(self.edges, dtype=float)
        if lik.ndim != 2 or lik.shape[0] != 2 or edges.shape != (lik.shape[1] + 1,):
            raise ConfigError(
                f"SensorModel: likelihood must be 2 x n and edges n + 1 long, got "
                f"{lik.shape} and {edges.shape}"
            )
        if np.any(lik < 0) or not np.allclose(lik.sum(axis=1), 1.0):
            raise ConfigError("SensorModel: each likelihood row must be a distribution")
        if not 0.0 < self.evidence_weight <= 1.0:
            raise ConfigError(f"SensorModel.evidence_weight = {self.evidence_weight}; need (0, 1]")
        object.__setattr__(self, "likelihood", lik)
        object.__setattr__(self, "edges", edges)

    @property
    def n_bins(self) -> int:
        return int(self.likelihood.shape[1])

    @classmethod
    def symmetric(cls, accuracy: float = 0.8) -> SensorModel:
        """Two bins (``q < 0.5``, ``q >= 0.5``) that are right with probability ``accuracy``."""
        if not 0.0 <= accuracy <= 1.0:
            raise ConfigError(f"SensorModel.symmetric accuracy = {accuracy}; must be in [0, 1]")
        lik = np.array([[1.0 - accuracy, accuracy], [accuracy, 1.0 - accuracy]])
        return cls(lik, np.array([0.0, 0.5, 1.0]))

    @classmethod
    def fit(
        cls,
        q_calibrated: npt.ArrayLike,
        y: npt.ArrayLike,
        n_bins: int = 5,
        alpha: float = 0.5,
    ) -> SensorModel:
        """Histogram of calibrated answers per true state, with ``alpha`` pseudo-counts."""
        q = np.asarray(q_calibrated, dtype=float).ravel()
        labels = np.asarray(y, dtype=float).ravel()
        if q.shape != labels.shape or q.size == 0:
            raise DecisionError("SensorModel.fit: need as many labels as answers, and some")
        edges = np.linspace(0.0, 1.0, n_bins + 1)
        k = cls.bin_of(q, edges)
        counts = np.full((2, n_bins), alpha)
        np.add.at(counts[0], k[labels == 1], 1.0)
        np.add.at(counts[1], k[labels == 0], 1.0)
        return cls(counts / counts.sum(axis=1, keepdims=True), edges)

    @staticmethod
    def bin_of(q: npt.ArrayLike, edges: FloatArray) -> npt.NDArray[np.int64]:
        idx = np.searchsorted(edges, np.asarray(q, dtype=float), side="right") - 1
        return np.clip(idx, 0, len(edges) - 2).astype(np.int64)

    def posteriors(self, p_interact: FloatArray) -> tuple[FloatArray, FloatArray]:
        """For beliefs ``p`` (shape ``(n,)``): ``P(k | b)`` and ``P(I | b, k)``, both ``(n, K)``.

        Where ``P(k | b) = 0`` the posterior is irrelevant; it is set to the prior belief.
        With ``evidence_weight`` w < 1 the posterior uses the tempered likelihoods ``L^w``
        (as the filter does); ``P(k | b)`` is the untempered predictive.
        """
        p = np.asarray(p_interact, dtype=float)[:, None]
        joint_i = p * self.likelihood[0][None, :]
        joint_n = (1.0 - p) * self.likelihood[1][None, :]
        p_obs = joint_i + joint_n
        w = self.evidence_weight
        if w != 1.0:
            joint_i = p * self.likelihood[0][None, :] ** w
            joint_n = (1.0 - p) * self.likelihood[1][None, :] ** w
        norm = joint_i + joint_n
        safe = np.where(norm > 0, norm, 1.0)
        post = np.where(p_obs > 0, joint_i / safe, np.broadcast_to(p, p_obs.shape))
        return p_obs, post

    def tempered(self, evidence_weight: float) -> SensorModel:
        return SensorModel(self.likelihood, self.edges, evidence_weight)
