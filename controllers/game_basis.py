"""The value's basis for integral-RL game learning (docs/models.md 9.3): every monomial of
even degree 2..D in the state, its gradient (the policy update's dV/dx), and the map
between the degree-2 weights and the value matrix P of x^T P x."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from controllers.games import GameError


@dataclass(frozen=True)
class Basis:
    """Every monomial of even degree 2..``degree`` in n variables; a term is the tuple of
    its variables' indices (with repetition), e.g. (0, 1) = x_0 x_1."""
    n: int
    terms: tuple[tuple[int, ...], ...]

    @classmethod
    def polynomial(cls, n: int, degree: int = 2) -> Basis:
        if not isinstance(degree, int) or degree < 2 or degree % 2:
            raise GameError(f"basis degree: expected an even integer >= 2, found {degree!r}")
        return cls(n, tuple(t for d in range(2, degree + 1, 2)
                            for t in itertools.combinations_with_replacement(range(n), d)))

    @property
    def quadratic(self) -> bool:
        return all(len(t) == 2 for t in self.terms)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """phi(x), (..., p)."""
        out = []
        for t in self.terms:
            v = x[..., t[0]]
            for i in t[1:]:
                v = v * x[..., i]
            out.append(v)
        return np.stack(out, axis=-1)

    def gradient(self, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        """dV/dx of V = w^T phi(x), (..., n), the terms added in order."""
        grad = np.zeros(x.shape)
        for wk, t in zip(w, self.terms, strict=True):
            if wk == 0.0:
                continue
            for pos, i in enumerate(t):
                v = np.full(x.shape[:-1], wk)
                for other, l in enumerate(t):  # noqa: E741
                    if other != pos:
                        v = v * x[..., l]
                grad[..., i] = grad[..., i] + v
        return grad

    def quadratic_weights(self, p: np.ndarray) -> np.ndarray:
        """The weights of x^T P x (zero on the higher-degree terms)."""
        return np.array([(p[t[0], t[0]] if t[0] == t[1] else 2.0 * p[t[0], t[1]])
                         if len(t) == 2 else 0.0 for t in self.terms])

    def quadratic_matrix(self, w: np.ndarray) -> np.ndarray:
        """P with x^T P x the degree-2 part of w^T phi(x)."""
        p = np.zeros((self.n, self.n))
        for wk, t in zip(w, self.terms, strict=True):
            if len(t) == 2:
                i, j = t
                if i == j:
                    p[i, i] = wk
                else:
                    p[i, j] = p[j, i] = wk / 2.0
        return p
