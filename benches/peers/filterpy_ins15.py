"""FilterPy's cost for the operations of estim's `ins15/*` and `ukf/*` benches.

Each case is the closest FilterPy equivalent of one criterion bench, at the same
dimensions (15 states, a 3-D velocity measurement, a 1-D heading fix) and with a
dense, correlated covariance like the one the Rust benches start from:

| case | FilterPy call | estim bench |
| --- | --- | --- |
| predict | `KalmanFilter.predict()`, dense F (15x15), Q | ins15/predict |
| zupt_update | `KalmanFilter.update(z)`, H 3x15 | ins15/zupt_update |
| heading_update | `KalmanFilter.update(z)`, H 1x15 | ins15/heading_update |
| ukf_step | `UnscentedKalmanFilter.predict(); update(z)`, 31 Merwe points, fx = F x | ukf/ins15_step |

FilterPy's predict is the bare `F P F^T + Q` with F given: it builds no F or Q and
runs no mechanization, which estim's `ins15/predict` includes, so the ratio flatters
FilterPy. Its UKF propagates the sigma points through a linear fx (a matrix product,
cheaper than the strapdown mechanization estim's UKF runs per point).

Timing: `timeit`, the best median of 7 repeats, each averaged over enough calls to
last about 0.2 s. Prints one JSON object (seconds per call) on stdout.
"""

import json
import platform
import statistics
import sys
import timeit

import numpy as np
import scipy
import filterpy
from filterpy.kalman import KalmanFilter, MerweScaledSigmaPoints, UnscentedKalmanFilter

N = 15
DT = 0.01


def dense_covariance(rng):
    a = rng.standard_normal((N, N)) * 0.1
    return a @ a.T + np.eye(N) * 1e-3


def transition(rng):
    return np.eye(N) + rng.standard_normal((N, N)) * DT


def time_call(fn):
    timer = timeit.Timer(fn)
    number, _ = timer.autorange()
    number = max(1, number)
    runs = timer.repeat(repeat=7, number=number)
    return statistics.median(runs) / number


def kf(rng, dim_z):
    f = KalmanFilter(dim_x=N, dim_z=dim_z)
    f.x = rng.standard_normal((N, 1)) * 0.01
    f.P = dense_covariance(rng)
    f.F = transition(rng)
    f.Q = np.eye(N) * 1e-8
    h = np.zeros((dim_z, N))
    if dim_z == 3:
        h[:, 3:6] = np.eye(3)
    else:
        h[0, 8] = 1.0
    f.H = h
    f.R = np.eye(dim_z) * 1e-4
    return f


def main():
    rng = np.random.default_rng(20261217)
    results = {}

    f = kf(rng, 3)
    p0 = f.P.copy()
    x0 = f.x.copy()

    def predict():
        f.x = x0
        f.P = p0
        f.predict()

    results["predict"] = time_call(predict)

    z3 = np.zeros((3, 1))

    def zupt():
        f.x = x0
        f.P = p0
        f.update(z3)

    results["zupt_update"] = time_call(zupt)

    g = kf(rng, 1)
    pg = g.P.copy()
    z1 = np.zeros((1, 1))

    xg = g.x.copy()

    def heading():
        g.x = xg
        g.P = pg
        g.update(z1)

    results["heading_update"] = time_call(heading)

    phi = transition(rng)
    points = MerweScaledSigmaPoints(N, alpha=1e-3, beta=2.0, kappa=0.0)
    u = UnscentedKalmanFilter(
        dim_x=N, dim_z=3, dt=DT, hx=lambda x: x[3:6], fx=lambda x, dt: phi @ x, points=points
    )
    u.x = np.zeros(N)
    pu = dense_covariance(rng)
    u.Q = np.eye(N) * 1e-8
    u.R = np.eye(3) * 1e-4
    z = np.zeros(3)

    def ukf_step():
        u.x = np.zeros(N)
        u.P = pu.copy()
        u.predict()
        u.update(z)

    results["ukf_step"] = time_call(ukf_step)

    meta = {
        "python": platform.python_version(),
        "filterpy": filterpy.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
    }
    json.dump({"meta": meta, "seconds": results}, sys.stdout)
    print()


if __name__ == "__main__":
    main()
