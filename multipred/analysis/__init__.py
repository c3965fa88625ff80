"""Analyses of place recognition on plain arrays (no model is ever imported here).

RDMs and RSA (:mod:`~multipred.analysis.rdm`, :mod:`~multipred.analysis.rsa`), the random
control, a RatSLAM-style view-cell memory, the paper's ROC with VPR-Bench precision-recall
numbers, and sensor drop-out scoring. Every ``(n, n)`` matrix is float32 by default: memory is
``O(n^2)``, 400 MB per matrix at n = 10 000.
"""

from multipred.analysis.controls import random_control
from multipred.analysis.dropout import (
    ConditionScore,
    DropoutScores,
    dropout_conditions,
    mean_mse,
    per_sample_mse,
    reconstruction_mse,
    score_dropout,
)
from multipred.analysis.rdm import (
    paired_pose_distance,
    pose_distance,
    pose_rdm,
    representation_distance,
    representation_rdm,
    wrap_angle,
)
from multipred.analysis.roc import (
    ROCResult,
    cross_distances,
    place_recognition_roc,
    recall_at_n,
)
from multipred.analysis.rsa import (
    RSAResult,
    rho_critical,
    rowwise_spearman,
    rsa,
    spearman_p,
)
from multipred.analysis.trajectory import (
    align_rigid,
    ate_errors,
    ate_rmse,
    loop_closure_scores,
    read_tum,
    revisits,
    rpe,
    write_tum,
)
from multipred.analysis.viewcells import ViewCellEvent, ViewCellMemory, ViewCellResult

__all__ = [
    "ConditionScore",
    "DropoutScores",
    "ROCResult",
    "RSAResult",
    "ViewCellEvent",
    "ViewCellMemory",
    "ViewCellResult",
    "align_rigid",
    "ate_errors",
    "ate_rmse",
    "cross_distances",
    "dropout_conditions",
    "loop_closure_scores",
    "mean_mse",
    "paired_pose_distance",
    "per_sample_mse",
    "place_recognition_roc",
    "pose_distance",
    "pose_rdm",
    "random_control",
    "read_tum",
    "recall_at_n",
    "reconstruction_mse",
    "representation_distance",
    "representation_rdm",
    "revisits",
    "rho_critical",
    "rowwise_spearman",
    "rpe",
    "rsa",
    "score_dropout",
    "spearman_p",
    "wrap_angle",
    "write_tum",
]
