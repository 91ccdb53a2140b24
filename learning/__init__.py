"""Learning: GMM/GMR, the paper-1 loss, DMPs and TP-DMPs. Pure maths and torch; it imports
nothing robot-specific.

- :class:`GmmParameterisation`: network outputs (B, 45) <-> 5 means and Cholesky factors (paper 1, II-B).
- :class:`GaussianMixture`: EM with k-means++ seeding and covariance regularisation.
- :func:`gaussian_mixture_regression` (torch, batched, differentiable) and
  :func:`gaussian_mixture_regression_numpy` (paper 1, II-C).
- :func:`trajectory_loss`: paper 1, eq. 7; :func:`coverage_loss`, a term beside it (not in the paper).
- :class:`Dmp`, :func:`rollout`, :func:`rollout_torch`: paper 2, eqs. 1-2.
- :class:`TpDmp`: paper 2, II-B, the teacher of the D-DMP.
- :class:`DatasetWriter`, :class:`DemoDataset`: demonstration sets on disk (HDF5,
  checksummed, resumable), :func:`merge_datasets` (DAgger's aggregation), with torch views
  :class:`WipeTorchDataset` and :class:`SweepTorchDataset`.
- :class:`WipeAugmenter`, :class:`SweepAugmenter`: the papers' augmentations, on the fly.
- :class:`GmmPlanner` (paper 1) and :class:`DdmpPlanner` (paper 2) behind one
  :class:`Planner` interface (:func:`load_planner`, ``plan``, ``plan_many``), and
  :func:`train` (checkpoints, resume, DDP).
"""

from tableclean.learning.augmentation import (
    PAPER_FACTOR,
    SweepAugmentationConfig,
    SweepAugmenter,
    WipeAugmentationConfig,
    WipeAugmenter,
    materialise,
)
from tableclean.learning.checkpoint import read_checkpoint, write_checkpoint
from tableclean.learning.ddmp_planner import DdmpNetwork, DdmpPlanner, DdmpPlannerConfig, spatial_soft_argmax
from tableclean.learning.demo_dataset import (
    DatasetWriter,
    DemoDataset,
    SplitConfig,
    SweepDemo,
    SweepTorchDataset,
    WipeDemo,
    WipeTorchDataset,
    merge_datasets,
)
from tableclean.learning.dmp import (
    Dmp,
    DmpConfig,
    DmpRollout,
    basis_forcing,
    clock,
    forcing_targets,
    rollout,
    rollout_torch,
)
from tableclean.learning.gaussian_mixture import GaussianMixture, kmeans_plusplus
from tableclean.learning.gmm_parameterisation import GmmFactors, GmmParameterisation
from tableclean.learning.gmm_planner import GmmNetwork, GmmPlanner, GmmPlannerConfig
from tableclean.learning.gmr import GmrResult, gaussian_mixture_regression, gaussian_mixture_regression_numpy
from tableclean.learning.planner import DdmpOutputs, GmmOutputs, Planner, PlanOptions, PlanResult
from tableclean.learning.planner import load as load_planner
from tableclean.learning.planner_evaluation import (
    DdmpEvaluation,
    GmmEvaluation,
    PositionAccuracy,
    evaluate_ddmp,
    evaluate_gmm,
    forcing_nrms,
    trajectory_mae,
)
from tableclean.learning.tp_dmp import TpDmp, TpDmpConfig
from tableclean.learning.train import TrainConfig, TrainResult, train
from tableclean.learning.trajectory_loss import (
    COVERAGE_SCALE_M,
    GAMMA_PAPER,
    TrajectoryLoss,
    coverage_loss,
    trajectory_loss,
)

__all__ = [
    "COVERAGE_SCALE_M",
    "GAMMA_PAPER",
    "PAPER_FACTOR",
    "DatasetWriter",
    "DdmpEvaluation",
    "DdmpNetwork",
    "DdmpOutputs",
    "DdmpPlanner",
    "DdmpPlannerConfig",
    "DemoDataset",
    "Dmp",
    "DmpConfig",
    "DmpRollout",
    "GaussianMixture",
    "GmmEvaluation",
    "GmmFactors",
    "GmmNetwork",
    "GmmOutputs",
    "GmmParameterisation",
    "GmmPlanner",
    "GmmPlannerConfig",
    "GmrResult",
    "PlanOptions",
    "PlanResult",
    "Planner",
    "PositionAccuracy",
    "SplitConfig",
    "SweepAugmentationConfig",
    "SweepAugmenter",
    "SweepDemo",
    "SweepTorchDataset",
    "TpDmp",
    "TpDmpConfig",
    "TrainConfig",
    "TrainResult",
    "TrajectoryLoss",
    "WipeAugmentationConfig",
    "WipeAugmenter",
    "WipeDemo",
    "WipeTorchDataset",
    "basis_forcing",
    "clock",
    "coverage_loss",
    "evaluate_ddmp",
    "evaluate_gmm",
    "forcing_nrms",
    "forcing_targets",
    "gaussian_mixture_regression",
    "gaussian_mixture_regression_numpy",
    "kmeans_plusplus",
    "load_planner",
    "materialise",
    "merge_datasets",
    "read_checkpoint",
    "rollout",
    "rollout_torch",
    "spatial_soft_argmax",
    "train",
    "trajectory_loss",
    "trajectory_mae",
    "write_checkpoint",
]
