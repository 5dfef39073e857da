"""The echo state network (thesis §5.6.1, §7.3.2): a fixed random reservoir and a trained
linear readout, numpy only.

Reservoir (leaky-integrator tanh units, Jaeger 2001; Lukoševičius 2012 "A practical guide
to applying echo state networks"):

    x(k+1) = (1 - a) x(k) + a tanh(W_in [1; z(k)] + W x(k))

``z`` the inputs standardised with the training set's mean and spread, ``W`` sparse random
scaled to spectral radius ``rho`` (< 1: the echo state property, the input's influence fades),
``a`` the leak rate. Readout: ``y = W_out s`` with ``s = [1; z; x]`` (the direct input
terms carry the part of the swing the vehicle's acceleration shows at once).

Training: ridge regression, ``W_out = Y S^T (S S^T + B)^-1`` (``B`` diagonal: ``beta`` on
the reservoir's states, almost nothing on the bias and direct inputs), on the states of the
training runs after a wash-out. In flight, while vision is valid, recursive least squares
continues the same problem one sample at a time (``rls_update``), starting from the
training's ``P = (S S^T + B)^-1`` with exponential forgetting ``lam``: the readout
follows a changed load or cable without forgetting what training showed. Only the readout
learns; the reservoir is never changed (so the update is linear least squares, exact per
step, with none of BPTT's unrolling or gradient steps).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Reservoir:
    w_in: np.ndarray  # (N, 1 + n_in)
    w: np.ndarray  # (N, N)
    leak: float
    z_mean: np.ndarray  # (n_in,) input standardisation
    z_scale: np.ndarray  # (n_in,)

    @property
    def size(self) -> int:
        return int(self.w.shape[0])


@dataclass(frozen=True, eq=False)
class Readout:
    w_out: np.ndarray  # (n_out, 1 + n_in + N)
    p: np.ndarray  # (1 + n_in + N, same): inverse correlation for RLS


def make_reservoir(
    n_in: int,
    size: int,
    *,
    rho: float,
    leak: float,
    input_scale: float,
    density: float,
    seed: int,
    z_mean: np.ndarray,
    z_scale: np.ndarray,
) -> Reservoir:
    """A random reservoir with spectral radius ``rho`` (``density``: fraction of non-zero
    recurrent weights)."""
    if not 0.0 < rho < 1.5:
        raise ValueError(f"rho must be in (0, 1.5), got {rho}")
    if not 0.0 < leak <= 1.0:
        raise ValueError(f"leak must be in (0, 1], got {leak}")
    rng = np.random.default_rng(seed)
    w = rng.uniform(-1.0, 1.0, (size, size)) * (rng.random((size, size)) < density)
    radius = float(np.max(np.abs(np.linalg.eigvals(w)))) if size else 0.0
    if radius > 0:
        w *= rho / radius
    w_in = rng.uniform(-input_scale, input_scale, (size, 1 + n_in))
    return Reservoir(w_in, w, leak, np.asarray(z_mean, float), np.asarray(z_scale, float))


def standardise(res: Reservoir, u: np.ndarray) -> np.ndarray:
    return (u - res.z_mean) / res.z_scale


def step(res: Reservoir, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The reservoir state after input ``u`` (raw features)."""
    z = standardise(res, u)
    pre = res.w_in[:, 0] + res.w_in[:, 1:] @ z + res.w @ x
    return (1.0 - res.leak) * x + res.leak * np.tanh(pre)


def run(res: Reservoir, inputs: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
    """Reservoir states (T, N) for an input sequence (T, n_in), state after each input."""
    x = np.zeros(res.size) if x0 is None else x0
    z = (inputs - res.z_mean) / res.z_scale
    drive = res.w_in[:, 0] + z @ res.w_in[:, 1:].T
    out = np.empty((len(inputs), res.size))
    a = res.leak
    for k in range(len(inputs)):
        x = (1.0 - a) * x + a * np.tanh(drive[k] + res.w @ x)
        out[k] = x
    return out


def design(res: Reservoir, inputs: np.ndarray, states: np.ndarray) -> np.ndarray:
    """The readout's regressors ``s = [1; z; x]`` per row."""
    z = (inputs - res.z_mean) / res.z_scale
    return np.hstack([np.ones((len(inputs), 1)), z, states])


def regressor(res: Reservoir, u: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.concatenate(([1.0], standardise(res, u), x))


def fit_ridge(
    s: np.ndarray, y: np.ndarray, beta: float, n_direct: int = 0, beta_direct: float = 1e-6
) -> Readout:
    """Ridge readout for regressors ``s`` (T, M) and targets ``y`` (T, n_out). The first
    ``n_direct`` regressors (the bias and the direct inputs) get the small penalty
    ``beta_direct`` instead of ``beta``: the reservoir's states are shrunk, the physical
    input terms are not (they carry the instantaneous part, collinear pairs with large
    opposite weights that a common penalty would flatten)."""
    penalty = np.full(s.shape[1], beta)
    penalty[:n_direct] = beta_direct
    gram = s.T @ s + np.diag(penalty)
    p = np.linalg.inv(gram)
    p = 0.5 * (p + p.T)
    w_out = np.linalg.solve(gram, s.T @ y).T
    return Readout(w_out, p)


def predict(readout: Readout, s: np.ndarray) -> np.ndarray:
    return readout.w_out @ s


def rls_update(readout: Readout, s: np.ndarray, y: np.ndarray, lam: float) -> Readout:
    """One recursive-least-squares step towards target ``y`` for regressors ``s``, with
    forgetting factor ``lam`` (0 < lam <= 1). Returns a new readout (inputs untouched)."""
    ps = readout.p @ s
    k = ps / (lam + s @ ps)
    err = y - readout.w_out @ s
    w_out = readout.w_out + np.outer(err, k)
    p = (readout.p - np.outer(k, ps)) / lam
    return Readout(w_out, 0.5 * (p + p.T))
