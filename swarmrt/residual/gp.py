"""``gp``: sparse Gaussian-process residual in the manner of Torrente et al. 2021 (data-driven MPC for quadrotors).

A per-state regressor: Delta-hat_j = f(v_j) for each planned row j of ``plan`` on its own (history unused; H may
be 0). As in Torrente et al., the GP regresses the residual force from velocity, with one independent GP per
output axis and a small set of representative training points selected from the data:

* inputs: the planned velocity (3,) [m/s], normalised with the training normaliser (``Normalizer.plan_*``);
  outputs: Delta (3,) [N], normalised (``Normalizer.target_*``);
* point selection (``select``): k-means (``n_points`` clusters, scikit-learn, on at most ``max_fit_rows`` random
  training rows) in normalised velocity space; ``"nearest"`` keeps, per cluster, the real sample nearest to the
  centroid (Torrente et al.'s representative points: the fitted white noise is then the per-sample noise);
  ``"mean"`` uses the cluster's mean velocity and mean Delta (averages the force noise away, so the fitted white
  noise and the predictive std describe the cluster mean, not a single tick);
* kernel per axis: ``C * RBF(ARD length scales over the 3 inputs) + White``, hyper-parameters by scikit-learn's
  marginal-likelihood optimiser (L-BFGS-B, ``n_restarts`` restarts);
* output: the GP predictive mean and std (``return_std``, which includes the fitted white noise) in N.

scikit-learn is needed only to fit: the checkpoint stores arrays (as float64 tensors: the selected points, per
axis the kernel hyper-parameters, ``alpha_`` and the target normalisation of ``normalize_y``; the Cholesky factor
is recomputed on load, as its inverse) and forecasting evaluates the GP posterior in numpy (checked against
scikit-learn's ``predict``).
"""

from __future__ import annotations

import time
import warnings
from typing import Any, Literal

import numpy as np
from pydantic import Field

from swarmrt.residual.learned import LearnedResidual, Normalizer, ResidualWindows
from swarmrt.residual.observer_fields import ObserverFields


class GPConfig(ObserverFields):
    history: int = 0
    horizon: int = 8
    n_points: int = Field(200, ge=2)
    select: Literal["nearest", "mean"] = "nearest"
    max_fit_rows: int = 50000
    n_restarts: int = 1
    length_scale: float = 1.0
    noise_level: float = 0.5
    seed: int = 0


class GPResidual(LearnedResidual):
    name = "gp"
    Config = GPConfig

    def __init__(self, cfg: GPConfig, normalizer: Normalizer | None = None) -> None:
        super().__init__(cfg, normalizer)
        self.points: np.ndarray | None = None  # (m, 3) normalised inputs
        self.axes: list[
            dict[str, np.ndarray]
        ] = []  # per output axis: const, length (3,), noise, alpha, L, y_mean, y_std
        self.sklearn_gps: list[Any] = []

    def _inputs(self, plan: np.ndarray) -> np.ndarray:
        n = self.normalizer
        return ((plan[..., 3:6] - n.plan_mean[3:6]) / n.plan_std[3:6]).reshape(-1, 3)

    def select_points(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Representative points from normalised x (n, 3), y (n, 3) -> (m, 3), (m, 3)."""
        from sklearn.cluster import KMeans

        rng = np.random.default_rng(self.cfg.seed)
        if len(x) > self.cfg.max_fit_rows:
            idx = rng.choice(len(x), self.cfg.max_fit_rows, replace=False)
            x, y = x[idx], y[idx]
        m = min(self.cfg.n_points, len(x))
        km = KMeans(n_clusters=m, n_init=1, random_state=self.cfg.seed).fit(x)
        if self.cfg.select == "mean":
            keep = [c for c in range(m) if np.any(km.labels_ == c)]
            xs = np.stack([x[km.labels_ == c].mean(0) for c in keep])
            ys = np.stack([y[km.labels_ == c].mean(0) for c in keep])
            return xs, ys
        d = ((x[:, None, :] - km.cluster_centers_[None]) ** 2).sum(-1) if len(x) * m < 2e7 else None
        if d is None:
            near = np.array([np.argmin(((x - c) ** 2).sum(-1)) for c in km.cluster_centers_])
        else:
            near = d.argmin(0)
        near = np.unique(near)
        return x[near], y[near]

    def fit(self, train: ResidualWindows, val: ResidualWindows | None = None, progress: bool = True) -> dict:
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel
        from tqdm import tqdm

        if not len(train):
            raise ValueError("gp: no training windows")
        wall = time.perf_counter()
        self.normalizer = Normalizer.fit(train)
        x = self._inputs(train.plan)
        y = self.normalizer.target_to(train.target).reshape(-1, 3)
        xs, ys = self.select_points(x, y)
        self.points, self.axes, kernels = xs, [], []
        self.sklearn_gps = []  # the fitted estimators, in memory only (not saved; tests compare with them)
        for axis in tqdm(range(3), desc="gp axes", unit="axis", disable=not progress):
            kernel = ConstantKernel(1.0, (1e-3, 1e2)) * RBF(
                [self.cfg.length_scale] * 3, (1e-2, 1e3)
            ) + WhiteKernel(self.cfg.noise_level, (1e-5, 1e1))
            gp = GaussianProcessRegressor(
                kernel, normalize_y=True, n_restarts_optimizer=self.cfg.n_restarts, random_state=self.cfg.seed
            )
            with (
                warnings.catch_warnings()
            ):  # a length scale at its bound just means "linear/flat in that input"
                warnings.simplefilter("ignore", ConvergenceWarning)
                gp.fit(xs, ys[:, axis])
            k = gp.kernel_
            self.axes.append(
                {
                    "const": np.float64(k.k1.k1.constant_value),
                    "length": np.broadcast_to(
                        np.asarray(k.k1.k2.length_scale, dtype=np.float64), (3,)
                    ).copy(),
                    "noise": np.float64(k.k2.noise_level),
                    "alpha": np.asarray(gp.alpha_, dtype=np.float64).ravel(),
                    "y_mean": np.float64(np.ravel(gp._y_train_mean)[0]),
                    "y_std": np.float64(np.ravel(gp._y_train_std)[0]),
                }
            )
            self._factor(self.axes[-1], float(gp.alpha))
            kernels.append(str(k))
            self.sklearn_gps.append(gp)
        metrics: dict = {"n_points": len(xs), "fit_s": time.perf_counter() - wall, "kernels": kernels}
        if val is not None and len(val):
            from swarmrt.residual.data import forecast_windows, rmse

            metrics["val"] = rmse(forecast_windows(self, val)[0], val.target)
        return metrics

    def _factor(self, ax: dict[str, np.ndarray], jitter: float = 1e-10) -> None:
        """``ax["Linv"]``: inverse of the lower Cholesky factor of K(points, points) + (noise + jitter) I (as
        scikit-learn's ``L_`` with its default ``alpha`` jitter), so the predictive variance is one matmul."""
        d = (self.points[:, None, :] - self.points[None]) / ax["length"]
        k = ax["const"] * np.exp(-0.5 * (d**2).sum(-1))
        k[np.diag_indices_from(k)] += float(ax["noise"]) + jitter
        ell = np.linalg.cholesky(k)
        ax["Linv"] = np.linalg.solve(ell, np.eye(len(ell)))

    def _posterior(self, x: np.ndarray, ax: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Normalised x (n, 3) -> GP predictive mean, std (n,) of one axis (normalised target units)."""
        d = (x[:, None, :] - self.points[None]) / ax["length"]
        ks = ax["const"] * np.exp(-0.5 * (d**2).sum(-1))  # (n, m)
        mean = ks @ ax["alpha"]
        v = ks @ ax["Linv"].T  # (L^-1 k*)^T
        var = np.maximum(ax["const"] + ax["noise"] - (v**2).sum(1), 0.0)
        return mean * ax["y_std"] + ax["y_mean"], np.sqrt(var) * ax["y_std"]

    def _forecast(self, hist: np.ndarray, plan: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.points is None or len(self.axes) != 3:
            raise RuntimeError("gp residual model has no fitted GPs")
        x = self._inputs(plan)
        ms = [self._posterior(x, ax) for ax in self.axes]
        n, shape = self.normalizer, (plan.shape[0], plan.shape[1], 3)
        mean = np.stack([m for m, _ in ms], -1).reshape(shape)
        std = np.stack([s for _, s in ms], -1).reshape(shape)
        return n.target_from(mean), std * n.target_std

    def get_state(self) -> dict[str, Any]:
        return {
            "points": self.points,
            "axes": [{k: v for k, v in ax.items() if k != "Linv"} for ax in self.axes],
        }

    def set_state(self, state: dict[str, Any]) -> None:
        self.points = np.asarray(state["points"], dtype=np.float64)
        self.axes = [{k: np.asarray(v, dtype=np.float64) for k, v in ax.items()} for ax in state["axes"]]
        for ax in self.axes:
            self._factor(ax)
