"""ANFIS: first-order Sugeno fuzzy inference with Gaussian memberships and hybrid learning.

Jang (1993), as used by Martínez-de Dios & Ollero (2004) for the training-based threshold
selection of paper §3.1.2. Grid partition: ``m`` Gaussian membership functions per input and one
rule per combination (``m ** n`` rules), each rule a linear function of the inputs. Training is
Jang's hybrid rule: with the premises fixed the output is linear in the consequents, solved by
(ridge) least squares; then the premises (centres and widths) take a gradient step on the squared
error (Adam). With a validation set, the parameters of the best validation epoch are kept.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["ANFIS"]


def _as_inputs(x: object, n_inputs: int) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 1 and n_inputs == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[1] != n_inputs:
        raise ValueError(f"X: expected shape (N, {n_inputs}), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError("X: contains NaN or infinite values")
    return arr


@dataclass
class ANFIS:
    """First-order Sugeno ANFIS with a grid partition of Gaussian memberships.

    Attributes
    ----------
    centers, sigmas : (n_inputs, n_mfs) float
        Premise parameters: membership ``mu_ij(x_i) = exp(-(x_i - c_ij)^2 / (2 s_ij^2))``.
    consequents : (n_rules, n_inputs + 1) float
        Rule outputs ``f_r = p_r . x + q_r`` (last column is ``q_r``).

    Examples
    --------
    >>> x = np.linspace(-1, 1, 50)[:, None]
    >>> net = ANFIS.init(x, n_mfs=3)
    >>> _ = net.fit(x, x[:, 0] ** 2, epochs=20)
    >>> float(np.abs(net.predict(x) - x[:, 0] ** 2).max()) < 0.05
    True
    """

    centers: np.ndarray
    sigmas: np.ndarray
    consequents: np.ndarray
    _rules: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.centers = np.asarray(self.centers, np.float64)
        self.sigmas = np.asarray(self.sigmas, np.float64)
        self.consequents = np.asarray(self.consequents, np.float64)
        if self.centers.ndim != 2 or self.centers.shape != self.sigmas.shape:
            raise ValueError("ANFIS: centers and sigmas must both be (n_inputs, n_mfs)")
        n, m = self.centers.shape
        if self.consequents.shape != (m**n, n + 1):
            raise ValueError(
                f"ANFIS.consequents: expected shape {(m**n, n + 1)}, got {self.consequents.shape}"
            )
        if (self.sigmas <= 0).any():
            raise ValueError("ANFIS.sigmas: must be positive")
        # rule r uses membership _rules[r, i] of input i (grid partition).
        self._rules = np.indices((m,) * n).reshape(n, -1).T

    @property
    def n_inputs(self) -> int:
        return self.centers.shape[0]

    @property
    def n_rules(self) -> int:
        return self.consequents.shape[0]

    @classmethod
    def init(cls, X: np.ndarray, n_mfs: int = 2) -> ANFIS:
        """Memberships evenly spread over each input's range in ``X`` (N, n); zero consequents."""
        X = np.asarray(X, np.float64)
        if X.ndim != 2 or X.shape[0] < 2:
            raise ValueError(f"X: expected shape (N >= 2, n_inputs), got {X.shape}")
        if n_mfs < 1:
            raise ValueError(f"n_mfs: expected >= 1, got {n_mfs}")
        lo, hi = X.min(axis=0), X.max(axis=0)
        span = np.where(hi > lo, hi - lo, 1.0)
        t = np.linspace(0.0, 1.0, n_mfs) if n_mfs > 1 else np.array([0.5])
        centers = lo[:, None] + span[:, None] * t[None, :]
        # Neighbouring memberships cross at 0.5: s = spacing / (2 sqrt(2 ln 2)).
        spacing = span / max(n_mfs - 1, 1)
        sigmas = np.repeat((spacing / 2.3548)[:, None], n_mfs, axis=1)
        n = X.shape[1]
        return cls(centers, sigmas, np.zeros((n_mfs**n, n + 1)))

    def _layers(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Memberships (N, n, m), normalized firing strengths (N, R), rule outputs (N, R)."""
        z = (X[:, :, None] - self.centers[None]) / self.sigmas[None]
        mu = np.exp(-0.5 * z * z)
        w = np.ones((X.shape[0], self.n_rules))
        for i in range(self.n_inputs):
            w *= mu[:, i, self._rules[:, i]]
        total = w.sum(axis=1, keepdims=True)
        wn = w / np.maximum(total, 1e-300)
        f = X @ self.consequents[:, :-1].T + self.consequents[:, -1]
        return mu, wn, f

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Sugeno output ``sum_r wn_r f_r`` for inputs ``X`` (N, n_inputs) -> (N,)."""
        X = _as_inputs(X, self.n_inputs)
        _, wn, f = self._layers(X)
        return (wn * f).sum(axis=1)

    def _solve_consequents(
        self, X: np.ndarray, y: np.ndarray, wn: np.ndarray, ridge: float
    ) -> None:
        xa = np.hstack([X, np.ones((X.shape[0], 1))])
        A = (wn[:, :, None] * xa[:, None, :]).reshape(X.shape[0], -1)
        # Ridge keeps rules with little data near zero instead of wild (m**n can exceed N).
        lhs = A.T @ A + ridge * np.eye(A.shape[1])
        theta = np.linalg.solve(lhs, A.T @ y)
        self.consequents = theta.reshape(self.n_rules, self.n_inputs + 1)

    def fit(
        self,
        X: np.ndarray,
        y: np.ndarray,
        *,
        epochs: int = 100,
        lr: float = 0.01,
        ridge: float = 1e-6,
        X_val: np.ndarray | None = None,
        y_val: np.ndarray | None = None,
    ) -> dict[str, list[float]]:
        """Hybrid learning (Jang 1993): least squares on consequents, gradient on premises.

        Returns the history ``{"train_rmse": [...], "val_rmse": [...]}`` (one entry per epoch).
        """
        X = _as_inputs(X, self.n_inputs)
        y = np.asarray(y, np.float64).reshape(-1)
        if y.shape[0] != X.shape[0] or not np.isfinite(y).all():
            raise ValueError(f"y: expected {X.shape[0]} finite targets, got shape {y.shape}")
        if epochs < 1:
            raise ValueError(f"epochs: expected >= 1, got {epochs}")
        have_val = X_val is not None and y_val is not None
        if have_val:
            X_val = _as_inputs(X_val, self.n_inputs)
            y_val = np.asarray(y_val, np.float64).reshape(-1)
        history: dict[str, list[float]] = {"train_rmse": [], "val_rmse": []}
        # Adam state for the premise parameters, stepped in log-width for positivity.
        params = [self.centers, np.log(self.sigmas)]
        m1 = [np.zeros_like(p) for p in params]
        m2 = [np.zeros_like(p) for p in params]
        best = (np.inf, None)
        n = X.shape[0]
        for epoch in range(1, epochs + 1):
            self.sigmas = np.exp(params[1])
            self.centers = params[0]
            _, wn, _ = self._layers(X)
            self._solve_consequents(X, y, wn, ridge)
            mu, wn, f = self._layers(X)
            yhat = (wn * f).sum(axis=1)
            e = yhat - y
            history["train_rmse"].append(float(np.sqrt(np.mean(e * e))))
            if have_val:
                ev = self.predict(X_val) - y_val
                score = float(np.sqrt(np.mean(ev * ev)))
                history["val_rmse"].append(score)
            else:
                score = history["train_rmse"][-1]
            if score < best[0]:
                best = (score, (self.centers.copy(), self.sigmas.copy(), self.consequents.copy()))
            if epoch == epochs:
                break
            # dE/dw_k * w_k with E = mean(e^2)/2 and wn_k = w_k / sum(w).
            g = (e / n)[:, None] * (f - yhat[:, None]) * wn
            z = (X[:, :, None] - self.centers[None]) / self.sigmas[None]
            grad_c = np.zeros_like(self.centers)
            grad_ls = np.zeros_like(self.sigmas)
            for i in range(self.n_inputs):
                onehot = np.eye(self.centers.shape[1])[self._rules[:, i]]  # (R, m)
                gi = g @ onehot  # (N, m): summed over the rules that use each membership
                grad_c[i] = (gi * z[:, i] / self.sigmas[i]).sum(axis=0)
                grad_ls[i] = (gi * z[:, i] ** 2).sum(axis=0)  # d/d(log s) = s * d/ds
            for k, grad in enumerate((grad_c, grad_ls)):
                m1[k] = 0.9 * m1[k] + 0.1 * grad
                m2[k] = 0.999 * m2[k] + 0.001 * grad * grad
                mh = m1[k] / (1 - 0.9**epoch)
                vh = m2[k] / (1 - 0.999**epoch)
                params[k] = params[k] - lr * mh / (np.sqrt(vh) + 1e-12)
        self.centers, self.sigmas, self.consequents = best[1]
        return history

    def to_arrays(self, prefix: str = "anfis_") -> dict[str, np.ndarray]:
        """Parameters as arrays for ``numpy.savez``."""
        return {
            f"{prefix}centers": self.centers,
            f"{prefix}sigmas": self.sigmas,
            f"{prefix}consequents": self.consequents,
        }

    @classmethod
    def from_arrays(
        cls, arrays: dict[str, np.ndarray] | np.lib.npyio.NpzFile, prefix: str = "anfis_"
    ) -> ANFIS:
        """Inverse of :meth:`to_arrays`."""
        try:
            return cls(
                np.asarray(arrays[f"{prefix}centers"]),
                np.asarray(arrays[f"{prefix}sigmas"]),
                np.asarray(arrays[f"{prefix}consequents"]),
            )
        except KeyError as exc:
            raise ValueError(f"ANFIS arrays: missing {exc.args[0]!r}") from None
