"""How far the best filter must trail the smoother on MR.CLAM, in the filters' own model.

The RAMF issue (#15) asks for `ramf`'s aligned ATE within 1.5× of the GTSAM smoother's on
each of MR.CLAM dataset 7's robots (known ids). A filter reports pose k from the data up
to k, the smoother from the whole run. How much that alone costs depends on the data's
shape — how long the robot runs between sightings and what it sees — so this measures it
on each recording's own shape, in the linear-Gaussian surrogate where both optima are
known exactly:

- the model linearized at the truth (Vicon poses, surveyed landmarks): the recording's
  controls and motion model, x_{k+1} = F_k x_k + n_k with n_k ~ N(0, J_u M J_uᵀ), the
  same regularization as the smoother's odometry factors (ramf.smoothing); each of the
  recording's sightings, at its step and of its landmark, y = H_x x_k + H_l l_j + v with
  the sensor's R; x_0 known (P₀ = 0, as the filters start), landmarks with no prior;
- the data drawn from that model (`--trials` times);
- the optimal causal estimate: the Kalman filter (each landmark started from its first
  sighting, which is what an infinite prior gives); the optimal smoother: the batch
  least-squares solution of the same factors (scipy's sparse LU) — the linear cases of the
  filters and of the GTSAM reference;
- both scored as the real runs are, aligned RMSE of the positions over every step.

In a linear-Gaussian model no causal estimator has a lower expected squared error at any
step than the Kalman filter, so the unaligned ratio is a bound for the model (the
aligned one is a close reading of it: the alignment couples the steps). A real filter adds
its linearization, and the real data the model's errors, which the smoother meets too.
The filter's last pose equals the smoother's (a linear-Gaussian identity, checked).

    RAMF_DATA=DIR python experiments/filter_smoother_gap.py [--robots 1,2,3,4,5] [--trials 40]
    (≈ 2 minutes)
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import ramf
from ramf.datasets import load_mrclam
from ramf.smoothing import _regularized  # the smoother's own odometry regularization

STEP = 1e-6  # central differences of the sensor model [m, rad]


def sensor_jacobians(sensor: ramf.RangeBearingSensor, pose: np.ndarray, landmark: np.ndarray):
    """∂z/∂x (2×3) and ∂z/∂l (2×2) of the sensor's own model, by central differences."""

    def column(f, x, i):
        d = np.zeros_like(x)
        d[i] = STEP
        return (f(x + d) - f(x - d)) / (2 * STEP)

    def z_of_pose(x):
        return np.asarray(sensor.predict(x, landmark))

    def z_of_landmark(m):
        return np.asarray(sensor.predict(pose, m))

    h_x = np.column_stack([column(z_of_pose, pose, i) for i in range(3)])
    h_l = np.column_stack([column(z_of_landmark, landmark, i) for i in range(2)])
    return h_x, h_l


class Surrogate:
    """The recording's model linearized at the truth (module docs)."""

    def __init__(self, s: ramf.Scenario) -> None:
        n = len(s.controls)
        truth = s.true_poses
        noise = np.diag(np.square(s.motion.control_sigmas))
        self.f = np.empty((n, 3, 3))
        self.q_chol = np.empty((n, 3, 3))
        for k, u in enumerate(s.controls):
            j_x, j_u = s.motion.jacobians(truth[k], u)
            self.f[k] = j_x
            self.q_chol[k] = np.linalg.cholesky(_regularized(j_u @ noise @ j_u.T))
        ids = sorted({int(i) for i in s.observations[:, 3]})
        column = {j: c for c, j in enumerate(ids)}
        self.steps = s.observations[:, 0].astype(int)
        self.landmark = np.array([column[int(j)] for j in s.observations[:, 3]])
        self.h_x = np.empty((len(self.steps), 2, 3))
        self.h_l = np.empty((len(self.steps), 2, 2))
        for i, (k, j) in enumerate(zip(self.steps, s.observations[:, 3].astype(int), strict=True)):
            self.h_x[i], self.h_l[i] = sensor_jacobians(s.sensor, truth[k], s.landmarks[j])
        r = s.sensor
        sigma_b2 = r.sigma_bearing**2 + r.beam_resolution**2 / 12
        self.r = np.diag([r.sigma_range**2, sigma_b2])
        self.n_steps, self.n_landmarks = n, len(ids)

    def draw(self, rng: np.random.Generator, trials: int):
        """Truth deviations x (steps+1, 3, trials), landmarks at 0, and the readings y."""
        x = np.zeros((self.n_steps + 1, 3, trials))
        w = rng.standard_normal((self.n_steps, 3, trials))
        for k in range(self.n_steps):
            x[k + 1] = self.f[k] @ x[k] + self.q_chol[k] @ w[k]
        v = np.linalg.cholesky(self.r) @ rng.standard_normal((len(self.steps), 2, trials))
        y = np.einsum("nij,njt->nit", self.h_x, x[self.steps]) + v
        return x, y

    def kalman(self, y: np.ndarray) -> np.ndarray:
        """The Kalman filter's pose at every step from the readings up to it."""
        dim = 3 + 2 * self.n_landmarks
        trials = y.shape[2]
        mean = np.zeros((dim, trials))
        cov = np.zeros((dim, dim))
        started = np.zeros(self.n_landmarks, bool)
        out = np.empty((self.n_steps + 1, 3, trials))
        reading = 0
        for k in range(self.n_steps + 1):
            if k > 0:
                f = self.f[k - 1]
                mean[:3] = f @ mean[:3]
                cov[:3] = f @ cov[:3]
                cov[:, :3] = cov[:, :3] @ f.T
                q = self.q_chol[k - 1]
                cov[:3, :3] += q @ q.T
            while reading < len(self.steps) and self.steps[reading] == k:
                j, h_x, h_l = self.landmark[reading], self.h_x[reading], self.h_l[reading]
                cols = slice(3 + 2 * j, 5 + 2 * j)
                if not started[j]:  # l = H_l⁻¹ (y − H_x x): all the reading says of it
                    g = np.linalg.inv(h_l)
                    mean[cols] = g @ (y[reading] - h_x @ mean[:3])
                    cross = -g @ h_x @ cov[:3]
                    cov[cols] = cross
                    cov[:, cols] = cross.T
                    cov[cols, cols] = g @ (h_x @ cov[:3, :3] @ h_x.T + self.r) @ g.T
                    started[j] = True
                else:
                    h = np.zeros((2, dim))
                    h[:, :3], h[:, cols] = h_x, h_l
                    s = h @ cov @ h.T + self.r
                    gain = np.linalg.solve(s, h @ cov).T
                    mean += gain @ (y[reading] - h @ mean)
                    cov -= gain @ s @ gain.T
                    cov = (cov + cov.T) / 2
                reading += 1
            out[k] = mean[:3]
        return out

    def smoother(self, y: np.ndarray) -> np.ndarray:
        """The batch least-squares poses given every reading (x_0 = 0 held, no landmark prior)."""
        n, m = self.n_steps, self.n_landmarks
        unknowns = 3 * n + 2 * m
        rows, cols, vals, row = [], [], [], 0

        def block(r0, c0, a):
            ii, jj = np.meshgrid(np.arange(a.shape[0]), np.arange(a.shape[1]), indexing="ij")
            rows.append((r0 + ii).ravel())
            cols.append((c0 + jj).ravel())
            vals.append(a.ravel())

        for k in range(n):  # whitened x_{k+1} − F_k x_k
            w = np.linalg.inv(self.q_chol[k])
            block(row, 3 * k, w)
            if k > 0:
                block(row, 3 * (k - 1), -w @ self.f[k])
            row += 3
        white = np.linalg.inv(np.linalg.cholesky(self.r))
        for i, (k, j) in enumerate(zip(self.steps, self.landmark, strict=True)):
            if k > 0:
                block(row + 2 * i, 3 * (k - 1), white @ self.h_x[i])
            block(row + 2 * i, 3 * n + 2 * j, white @ self.h_l[i])
        total = row + 2 * len(self.steps)
        jac = sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(total, unknowns),
        )
        rhs = np.zeros((total, y.shape[2]))
        rhs[row:] = np.einsum("ij,njt->nit", white, y).reshape(-1, y.shape[2])
        normal = spla.splu((jac.T @ jac).tocsc())
        solution = normal.solve(jac.T @ rhs)
        for _ in range(2):  # iterative refinement: the normal equations square the condition
            solution += normal.solve(jac.T @ (rhs - jac @ solution))
        poses = np.zeros((n + 1, 3, y.shape[2]))
        poses[1:] = solution[: 3 * n].reshape(n, 3, -1)
        return poses


def scores(truth: np.ndarray, error: np.ndarray) -> tuple[float, float]:
    """Mean over trials of the aligned and the unaligned position RMSE."""
    aligned, raw = [], []
    for t in range(error.shape[2]):
        estimate = truth[:, :2] + error[:, :2, t]
        aligned.append(ramf.metrics.aligned_rmse(estimate, truth[:, :2]))
        raw.append(float(np.sqrt(np.mean(np.sum(error[:, :2, t] ** 2, axis=1)))))
    return float(np.mean(aligned)), float(np.mean(raw))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default="1,2,3,4,5")
    parser.add_argument("--trials", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if not os.environ.get("RAMF_DATA"):
        sys.exit(__doc__)
    data = Path(os.environ["RAMF_DATA"]) / "mrclam-dataset7"
    print(
        "| robot | steps, sightings | Kalman filter: aligned / raw m | smoother: aligned / raw m "
        "| filter ÷ smoother: aligned, mean of the trials' ratios (± 2 s.e.) / raw | "
        "last pose |Δ| m |"
    )
    print("| --- " * 6 + "|")
    rng = np.random.default_rng(args.seed)
    for robot in map(int, args.robots.split(",")):
        s = load_mrclam(data, robot).scenario
        model = Surrogate(s)
        x, y = model.draw(rng, args.trials)
        filtered, smoothed = model.kalman(y), model.smoother(y)
        last = float(np.max(np.abs(filtered[-1] - smoothed[-1])))
        if last > 1e-6:  # the two solvers disagree where the theory says they agree
            sys.exit(f"robot {robot}: the filter's last pose is {last:.1e} from the smoother's")
        per_trial = [
            scores(s.true_poses, e[:, :, None])
            for t in range(args.trials)
            for e in (filtered[:, :, t] - x[:, :, t], smoothed[:, :, t] - x[:, :, t])
        ]
        kf = np.array(per_trial[0::2])
        rts = np.array(per_trial[1::2])
        ratio = kf[:, 0] / rts[:, 0]
        se = ratio.std(ddof=1) / np.sqrt(len(ratio))
        print(
            f"| {robot} | {model.n_steps}, {len(model.steps)} "
            f"| {kf[:, 0].mean():.3f} / {kf[:, 1].mean():.3f} "
            f"| {rts[:, 0].mean():.3f} / {rts[:, 1].mean():.3f} "
            f"| {ratio.mean():.2f} (± {2 * se:.2f}) "
            f"/ {kf[:, 1].mean() / rts[:, 1].mean():.2f} | {last:.1e} |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
