r"""Task-parameterised DMP (TP-DMP), paper 2 II-B: the teacher that makes paper 2's training data.

Each demonstration m, made for task parameters T_m (say the trash position),
gives forcing targets F_tar(s) by paper 2, II-A (:func:`forcing_targets`).
One GMM is fitted by EM to the joint samples (s, T_m, F_tar(s)) of all the
demonstrations. For new task parameters T, GMR conditioned on (s, T) gives
the forcing term

    F(s, T) = E[F | s, T],

and a DMP (paper 2, eqs. 1-2) rolls it out from a start to a goal.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import NotFittedError
from tableclean.learning.dmp import DmpConfig, DmpRollout, clock, forcing_targets, rollout
from tableclean.learning.gaussian_mixture import GaussianMixture
from tableclean.learning.input_checks import (
    check_float_array,
    check_positive,
    check_positive_int,
    check_shape,
)


@dataclass(frozen=True)
class TpDmpConfig:
    """Settings of the TP-DMP.

    Attributes:
        n_components: K of the GMM over (s, T, F). Default 15: one component
            per 1/15 of the movement, so that GMR follows the shape of F along s.
        reg_covar: EM covariance regularisation in standardised units (every
            column scaled to unit variance before the fit). Default 1e-4.
        em_iterations: EM iterations after the time-segment start. Default 3.
            With a few demonstrations the task parameters take only M distinct
            values, and EM run to convergence shrinks components onto single
            demonstrations (their task-parameter variance falls to reg_covar
            and the likelihood keeps rising): the "data scarcity problem" of
            paper 2, II-B. Stopping after a few iterations keeps every
            component spanning all demonstrations, which is what lets GMR
            interpolate between them; ``tests/test_tp_dmp.py`` shows both.
        dmp: the DMP constants.
    """

    n_components: int = 15
    reg_covar: float = 1e-4
    em_iterations: int = 3
    dmp: DmpConfig = field(default_factory=DmpConfig)

    def __post_init__(self) -> None:
        check_positive_int("n_components", self.n_components)
        check_positive("reg_covar", self.reg_covar)
        check_positive_int("em_iterations", self.em_iterations)


class TpDmp:
    """TP-DMP: a GMM over (s, task parameters, forcing terms), GMR, and a DMP rollout.

    Args:
        config: the settings; default TpDmpConfig(). The fit is deterministic
            (EM starts from time segments), so there is no random_state.

    Attributes:
        mixture_: the fitted GaussianMixture, in standardised units.
        n_task_params_: P, the number of task parameters.
        n_dofs_: D, the number of DoFs.
        tau_: duration of the demonstrations [s].
        dt_: their sample period [s].
        n_samples_: N, their number of samples.
    """

    def __init__(self, config: TpDmpConfig | None = None) -> None:
        self.config = config or TpDmpConfig()
        self.mixture_: GaussianMixture | None = None
        self.n_task_params_ = 0
        self.n_dofs_ = 0
        self.tau_ = 0.0
        self.dt_ = 0.0
        self.n_samples_ = 0
        self._offset = np.zeros(0)
        self._scale = np.zeros(0)

    def fit(self, t: ArrayLike, demos: ArrayLike, task_params: ArrayLike) -> TpDmp:
        """Fit the GMM to the forcing targets of a few demonstrations.

        Args:
            t: (N,) sample times shared by the demonstrations [s], strictly increasing.
            demos: (M, N, D) demonstrated positions [m], M >= 1.
            task_params: (M, P) task parameters of each demonstration.

        Returns:
            self.

        Raises:
            LearningInputError: on wrong shapes, non-finite values or times that do not increase.
        """
        times = check_float_array("t", t)
        n_samples = check_shape("t", times, ("N",))["N"]
        paths = check_float_array("demos", demos)
        sizes = check_shape("demos", paths, ("M", n_samples, "D"))
        n_demos, n_dofs = sizes["M"], sizes["D"]
        params = check_float_array("task_params", task_params)
        n_params = check_shape("task_params", params, (n_demos, "P"))["P"]
        rows = []
        for path, param in zip(paths, params, strict=True):
            targets = forcing_targets(times, path, self.config.dmp)
            rows.append(
                np.column_stack([targets.s, np.broadcast_to(param, (n_samples, n_params)), targets.forcing])
            )
        samples = np.concatenate(rows)  # (M N, 1 + P + D)
        # Start EM from K equal time segments, each holding every demonstration: a component
        # then spans the task parameters at one phase of the movement, and GMR interpolates
        # between demonstrations through its covariance instead of picking the nearest one.
        time_bins = np.tile(np.arange(n_samples) * self.config.n_components // n_samples, n_demos)
        # EM's k-means++ seeding and reg_covar are not scale invariant: fit on unit-variance
        # columns and map the GMM back. A constant column (one demonstration) keeps scale 1.
        self._offset = samples.mean(0)
        spread = samples.std(0)
        self._scale = np.where(spread > 1e-12 * np.abs(samples).max(0).clip(min=1.0), spread, 1.0)
        cfg = self.config
        self.mixture_ = GaussianMixture(
            cfg.n_components, reg_covar=cfg.reg_covar, max_iter=cfg.em_iterations
        ).fit((samples - self._offset) / self._scale, init_labels=time_bins)
        self.n_task_params_, self.n_dofs_, self.n_samples_ = n_params, n_dofs, n_samples
        self.tau_ = float(times[-1] - times[0])
        self.dt_ = self.tau_ / (n_samples - 1)
        return self

    def forcing(self, task_params: ArrayLike, s: ArrayLike) -> NDArray[np.float64]:
        """F(s, T) by GMR: (N, D) forcing terms [m] for task parameters (P,) at clock values s (N,)."""
        mixture = self._fitted()
        param = check_float_array("task_params", task_params)
        check_shape("task_params", param, (self.n_task_params_,))
        clock_values = check_float_array("s", s)
        n = check_shape("s", clock_values, ("N",))["N"]
        inputs = np.column_stack([clock_values, np.broadcast_to(param, (n, self.n_task_params_))])
        n_in = 1 + self.n_task_params_
        standard = (inputs - self._offset[:n_in]) / self._scale[:n_in]
        return mixture.regress(standard).means * self._scale[n_in:] + self._offset[n_in:]

    def rollout(
        self,
        task_params: ArrayLike,
        x0: ArrayLike,
        goal: ArrayLike,
        *,
        n_steps: int | None = None,
        tau: float | None = None,
    ) -> DmpRollout[NDArray[np.float64]]:
        """The movement for task parameters T from x0 to goal.

        Args:
            task_params: (P,) task parameters.
            x0: (D,) start [m].
            goal: (D,) goal [m].
            n_steps: samples of the rollout; default the demonstrations'.
            tau: duration [s]; default the demonstrations'.

        Returns:
            DmpRollout with t, s (N,) and x, v (N, D).
        """
        self._fitted()
        steps = self.n_samples_ if n_steps is None else check_positive_int("n_steps", n_steps, minimum=2)
        duration = self.tau_ if tau is None else check_positive("tau", tau)
        dt = self.dt_ * duration / self.tau_
        s = clock(np.arange(steps) * dt, duration, self.config.dmp)
        return rollout(self.forcing(task_params, s), x0, goal, duration, dt, self.config.dmp)

    def _fitted(self) -> GaussianMixture:
        if self.mixture_ is None:
            raise NotFittedError("this TpDmp has not been fitted; call fit(t, demos, task_params) first")
        return self.mixture_
