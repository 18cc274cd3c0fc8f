"""The declared model at the measured conditions: errors, noise level, residual and score."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .labels import pct
from .noise import estimate_noise
from .problem import Problem
from .scoring import aicc
from .thresholds import LOO_MAX


@dataclass
class Baseline:
    """The declared model's predictions ``p``, ``x``, relative errors ``ep``, ``ex``, the noise level
    (report dict), the normalised residual ``r`` and its chi^2, and the score every candidate is
    measured against (leave-one-out chi^2 with ``use_loo``, else AICc)."""

    p: np.ndarray
    x: np.ndarray
    ep: np.ndarray
    ex: np.ndarray
    noise: dict
    r: np.ndarray
    chi2: float
    use_loo: bool
    score: float

    @property
    def n_res(self) -> int:
        return len(self.r)

    @property
    def criterion(self) -> str:
        return "LOO" if self.use_loo else "AICc"

    @property
    def excess(self) -> float:
        """chi^2 above its expectation under the noise alone."""
        return self.chi2 - self.n_res

    @property
    def noise_var(self) -> float:
        """Relative variance of the noise level itself."""
        return self.noise["rel_var"]


def evaluate_baseline(prob: Problem, cfg0: dict, loo: str, log) -> Baseline:
    """The declared model at the data; sets the problem's noise level (``sigma_p``, ``sigma_x``)."""
    p0, x0 = prob.predict(cfg0)
    ep0, ex0 = prob.rel_errors(p0, x0)
    noise = estimate_noise(prob, cfg0, p0, x0)
    prob.sigma_p, prob.sigma_x = noise.pop("sigma_p"), noise.pop("sigma_x")
    r0 = prob.residuals(cfg0)
    chi2_0 = float(r0 @ r0)
    use_loo = (loo == "on") or (loo == "auto" and prob.data.n <= LOO_MAX)
    score0 = chi2_0 if use_loo else aicc(chi2_0, 0, len(r0))
    log(f"baseline: p rms {100 * np.sqrt(np.mean(ep0 ** 2)):.3f} %, x rms {100 * np.sqrt(np.mean(ex0 ** 2)):.3f} %, "
        f"noise p {noise['p_pct']:.3f} % x {pct(noise['x_pct'])} %")
    return Baseline(p0, x0, ep0, ex0, noise, r0, chi2_0, use_loo, score0)
