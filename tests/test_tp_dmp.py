"""The TP-DMP teacher (paper 2, II-B)."""

from __future__ import annotations

import numpy as np
import pytest
from gmr import GMM

from tableclean.errors import LearningInputError, NotFittedError
from tableclean.learning import TpDmp, TpDmpConfig

N = 200
TAU = 2.0  # [s]
START = np.array([0.0, 0.0])  # [m]
GOAL = np.array([0.4, 0.0])  # [m], the dustpan
TASK_PARAMS = np.array([[0.10, 0.05], [0.10, -0.08], [-0.05, 0.10], [0.00, -0.10]])  # trash positions [m]


def sweep(task: np.ndarray) -> np.ndarray:
    """A sweep from START to GOAL that bulges towards the trash position ``task`` (N, 2) [m]."""
    p = np.linspace(0.0, 1.0, N)
    sigma = (10 * p**3 - 15 * p**4 + 6 * p**5)[:, None]
    bulge = np.sin(np.pi * sigma) * np.array([0.5 * task[0], task[1]])
    wiggle = 0.05 * np.sin(2 * np.pi * sigma) * np.array([0.0, 1.0])
    return START + (GOAL - START) * sigma + bulge + wiggle


def fitted(config: TpDmpConfig | None = None) -> TpDmp:
    t = np.linspace(0.0, TAU, N)
    demos = np.stack([sweep(task) for task in TASK_PARAMS])
    return TpDmp(config).fit(t, demos, TASK_PARAMS)


def test_each_of_four_demonstrations_is_reproduced_to_5_mm() -> None:
    model = fitted()
    for task in TASK_PARAMS:
        path = model.rollout(task, START, GOAL)
        assert np.abs(path.x - sweep(task)).max() < 0.005


def test_unseen_task_parameters_interpolate_smoothly() -> None:
    model = fitted()
    # a line of unseen trash positions between the first and the third demonstration
    line = np.linspace(0.0, 1.0, 11)[:, None]
    tasks = TASK_PARAMS[0] + line * (TASK_PARAMS[2] - TASK_PARAMS[0])
    paths = np.stack([model.rollout(task, START, GOAL).x for task in tasks])
    for task, path in zip(tasks, paths, strict=True):
        assert np.abs(path - sweep(task)).max() < 0.01
    # the demonstrations depend linearly on the task, so should the rollouts: small second differences
    second = paths[2:] - 2 * paths[1:-1] + paths[:-2]
    first = np.abs(paths[1:] - paths[:-1]).max()
    assert np.abs(second).max() < 0.1 * first


def test_full_em_would_collapse_onto_the_demonstrations() -> None:
    """Why em_iterations is small: EM run long shrinks components onto single demonstrations."""
    unseen = np.array([0.05, 0.0])
    short = fitted().rollout(unseen, START, GOAL).x
    long = fitted(TpDmpConfig(em_iterations=100)).rollout(unseen, START, GOAL).x
    short_error = np.abs(short - sweep(unseen)).max()
    long_error = np.abs(long - sweep(unseen)).max()
    assert short_error < 0.005 < long_error


def test_forcing_terms_come_from_gmr_on_clock_and_task() -> None:
    model = fitted()
    s = np.exp(-4.6 * np.linspace(0, 1, N))
    forcing = model.forcing(TASK_PARAMS[1], s)
    assert forcing.shape == (N, 2) and np.isfinite(forcing).all()
    assert not np.allclose(forcing, model.forcing(TASK_PARAMS[2], s), atol=1e-3)
    # the same conditional mean from the gmr library, on the mixture mapped back to data units
    mixture = model.mixture_
    assert mixture is not None and mixture.priors_ is not None
    assert mixture.means_ is not None and mixture.covariances_ is not None
    scale, offset = model._scale, model._offset
    reference = GMM(
        len(mixture.priors_),
        priors=mixture.priors_,
        means=mixture.means_ * scale + offset,
        covariances=mixture.covariances_ * np.outer(scale, scale),
    )
    inputs = np.column_stack([s, np.broadcast_to(TASK_PARAMS[1], (N, len(TASK_PARAMS[1])))])
    expected = reference.predict(np.arange(inputs.shape[1]), inputs)
    np.testing.assert_allclose(forcing, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())


def test_bad_input_raises_the_package_error() -> None:
    t = np.linspace(0.0, TAU, N)
    demos = np.stack([sweep(task) for task in TASK_PARAMS])
    with pytest.raises(LearningInputError, match="shape"):
        TpDmp().fit(t, demos, TASK_PARAMS[:3])
    with pytest.raises(LearningInputError, match="shape"):
        TpDmp().fit(t[:-1], demos, TASK_PARAMS)
    with pytest.raises(LearningInputError, match="n_components"):
        TpDmpConfig(n_components=0)
    with pytest.raises(NotFittedError, match="fit"):
        TpDmp().rollout(TASK_PARAMS[0], START, GOAL)
    model = fitted()
    with pytest.raises(LearningInputError, match="task_params"):
        model.rollout(np.zeros(3), START, GOAL)
