"""The thesis's one-class SVM baseline (Sec. 5.4.1): scikit-learn's RBF ``OneClassSVM`` fitted on
standardized vectors of feasible assemblies, kept as plain arrays so that it saves and loads safely."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["OneClassModel", "fit_ocsvm"]


@dataclass
class OneClassModel:
    """A fitted RBF one-class SVM as plain arrays: ``f(x) = sum_i a_i exp(-gamma |x' - s_i|^2) + b`` with
    ``x' = (x - mean) / scale`` (scikit-learn's ``decision_function``; positive inside the learned region).

    :param support: (S, F) support vectors (standardized).
    :param dual_coef: (S,) their coefficients.
    :param intercept: the offset ``b``.
    :param gamma: the RBF kernel width.
    :param mean, scale: (F,) the input standardization.
    """

    support: np.ndarray
    dual_coef: np.ndarray
    intercept: float
    gamma: float
    mean: np.ndarray
    scale: np.ndarray

    def decision(self, x: np.ndarray) -> np.ndarray:
        """Decision values (N,) of raw vectors ``x`` (N, F)."""
        z = (np.asarray(x, dtype=np.float64).reshape(-1, self.support.shape[1]) - self.mean) / self.scale
        d2 = (z * z).sum(1)[:, None] + (self.support * self.support).sum(1)[None, :] - 2.0 * z @ self.support.T
        return np.exp(-self.gamma * np.maximum(d2, 0.0)) @ self.dual_coef + self.intercept

    def to_plain(self) -> dict:
        return {"support": self.support.tolist(), "dual_coef": self.dual_coef.tolist(),
                "intercept": float(self.intercept), "gamma": float(self.gamma),
                "mean": self.mean.tolist(), "scale": self.scale.tolist()}

    @classmethod
    def from_plain(cls, d: dict) -> OneClassModel:
        return cls(np.asarray(d["support"], dtype=np.float64), np.asarray(d["dual_coef"], dtype=np.float64),
                   float(d["intercept"]), float(d["gamma"]), np.asarray(d["mean"], dtype=np.float64),
                   np.asarray(d["scale"], dtype=np.float64))


def fit_ocsvm(x: np.ndarray, nu: float = 0.1) -> OneClassModel:
    """Fit scikit-learn's ``OneClassSVM(kernel="rbf", gamma="scale", nu=nu)`` on standardized ``x`` (N, F)
    (deterministic: libsvm's solver has no randomness)."""
    from sklearn.svm import OneClassSVM

    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or len(x) < 2:
        raise ValueError(f"fit_ocsvm: need at least 2 training vectors of shape (N, F), got {x.shape}")
    mean, scale = x.mean(axis=0), np.maximum(x.std(axis=0), 1e-6)
    z = (x - mean) / scale
    svm = OneClassSVM(kernel="rbf", gamma="scale", nu=float(nu)).fit(z)
    return OneClassModel(np.asarray(svm.support_vectors_, dtype=np.float64),
                         np.asarray(svm.dual_coef_, dtype=np.float64).ravel(), float(svm.intercept_[0]),
                         float(svm._gamma), mean, scale)
