"""What each task of the server is, in one place: one :class:`TaskSpec` per task.

A spec names the task, its title, its metric columns (with the stored evaluator key, direction,
shown decimals and bootstrap interval), the headline metric boards sort by, the per-joint metric,
the partner board (the scatter of mAP vs MOTA pairs the two 2D tasks), the evaluator entry points
and the file format participants upload. Leaderboards, pages, exports, the demo and the
catalogue read these specs; adding a task is one entry here plus its evaluator.

The evaluator is a pure library and knows nothing of this module: the 2D tasks are the names
``evaluator.evaluate.TASKS`` accepts, the 3D ones are evaluated by the functions the specs name
(``module:function``, imported on first use so importing the catalogue stays cheap).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

# The official PoseTrack table columns (evaluator.report.COLUMNS), restated as literals so this
# module imports nothing heavy; tests/test_server_tasks.py checks they agree.
JOINT_GROUPS = ("Head", "Shou", "Elb", "Wri", "Hip", "Knee", "Ankl")


@dataclass(frozen=True)
class MetricColumn:
    """One number of a leaderboard row: its key in ``sort=`` and exports, its header and legend."""

    key: str
    label: str
    title: str  # what the number means (header tooltip, legend, API docs)
    stored: str = ""  # ResultRow.metric whose "total" it is; "" for derived columns (joint groups)
    lower_is_better: bool = False  # errors (mm, px) sort ascending by default
    digits: int = 1
    ci: str = ""  # key of its interval in the evaluator's ``ci95``, when it reports one
    group_of: str = ""  # a joint-group column: the key of the per-joint metric it averages
    group: str = ""  # ... and which group (Head ... Ankl)


@dataclass(frozen=True)
class TaskSpec:
    name: str
    title: str
    dimension: int  # 2: PoseTrack 2D keypoints; 3: a 3D pose task
    metrics: tuple[MetricColumn, ...]
    headline: str  # metric key boards sort and rank by
    per_joint: str  # metric key whose per-joint values rows carry
    unit: str  # unit of the per-joint metric, for axis labels
    partner: str | None  # the other task of a split with which methods are compared in the scatter
    evaluator: str  # "module:function" computing the result document
    validator: str  # "module:function" checking an upload without computing metrics ("" for 2D: the
    # server's own PoseTrack validation in services.submissions)
    reader: str  # "module:function" reading a folder of this task's files ("" for 2D)
    joints: str  # "module:name" of the task's joint names; "" when they are the GT skeleton's
    file_format: str  # what participants upload, and where it is documented
    caption: str  # the board caption's explanation of the numbers
    footer: str  # the page footer of this task's board
    result_block: str = ""  # 2D: the result document's section of this task
    scatter_axis: str = ""  # "x" or "y": where its headline goes in the scatter against its partner
    headline_label: str = ""  # short name of the headline (difficulty and scatter axes)

    @property
    def is_3d(self) -> bool:
        return self.dimension == 3

    def metric(self, key: str) -> MetricColumn:
        return next(m for m in self.metrics if m.key == key)

    @property
    def stored_metrics(self) -> dict[str, str]:
        """Short key -> stored metric name of every column read straight from the results."""
        return {m.key: m.stored for m in self.metrics if m.stored}

    @property
    def lower_is_better(self) -> frozenset[str]:
        return frozenset(m.key for m in self.metrics if m.lower_is_better)

    def entry(self, which: str):
        """The evaluator object named by ``evaluator`` / ``validator`` / ``reader`` / ``joints``."""
        module, _, function = getattr(self, which).partition(":")
        return getattr(importlib.import_module(module), function)


def _groups(metric: str, label: str) -> tuple[MetricColumn, ...]:
    return tuple(MetricColumn(f"{metric}.{g}", g, f"{label} (%) of the {g} joints (mean over the joints of the column)",
                              group_of=metric, group=g) for g in JOINT_GROUPS)


_FOOTER_2D = ("Numbers are the evaluator's stored results: joints matched at PCKh@0.5 (head-size normalised "
              "distance); per-joint values, Total = mean over the 15 PoseTrack joints. Plots are rendered on the server.")
_CAPTION_2D = "Values in %; Head…Ankl are per-joint columns; bracketed ranges are 95% bootstrap intervals over sequences."

SPECS: tuple[TaskSpec, ...] = (
    TaskSpec(
        name="pose-estimation", title="Pose estimation", dimension=2,
        metrics=(MetricColumn("ap", "Total mAP", "Mean over the 15 joints of the per-joint average precision (%) "
                              "at PCKh@0.5", stored="pose_estimation.ap", ci="total_map"),
                 *_groups("ap", "AP"),
                 MetricColumn("precision", "Prec", "Precision (%) of the predicted joints at PCKh@0.5",
                              stored="pose_estimation.precision"),
                 MetricColumn("recall", "Rec", "Recall (%) of the annotated joints at PCKh@0.5",
                              stored="pose_estimation.recall")),
        headline="ap", per_joint="ap", unit="%", partner="pose-tracking",
        evaluator="evaluator.evaluate:evaluate", validator="", reader="", joints="evaluator.joints:JOINT_NAMES",
        file_format="PoseTrack JSON, one file per sequence (docs/formats.md)",
        caption=_CAPTION_2D, footer=_FOOTER_2D, result_block="pose_estimation", headline_label="mAP",
        scatter_axis="x"),
    TaskSpec(
        name="pose-tracking", title="Pose tracking", dimension=2,
        metrics=(MetricColumn("mota", "MOTA", "Multi-object tracking accuracy (%), 1 - (FN + FP + IDSW) / GT joints, "
                              "mean over the 15 joints", stored="pose_tracking.mota", ci="mota"),
                 MetricColumn("motp", "MOTP", "Multi-object tracking precision (%), 1 - mean normalised distance "
                              "of matches", stored="pose_tracking.motp"),
                 MetricColumn("precision", "Prec", "Matches / (matches + false positives), %",
                              stored="pose_tracking.precision"),
                 MetricColumn("recall", "Rec", "Matches / GT joints, %", stored="pose_tracking.recall"),
                 MetricColumn("hota", "HOTA", "Keypoint HOTA (%), geometric mean of detection and association "
                              "accuracy", stored="pose_tracking.hota.hota", ci="hota"),
                 MetricColumn("idf1", "IDF1", "Keypoint identity F1 (%)", stored="pose_tracking.idf1.idf1", ci="idf1"),
                 *_groups("mota", "MOTA")),
        headline="mota", per_joint="mota", unit="%", partner="pose-estimation",
        evaluator="evaluator.evaluate:evaluate", validator="", reader="", joints="evaluator.joints:JOINT_NAMES",
        file_format="PoseTrack JSON with track ids, one file per sequence (docs/formats.md)",
        caption=_CAPTION_2D, footer=_FOOTER_2D, result_block="pose_tracking", headline_label="MOTA",
        scatter_axis="y"),
    TaskSpec(
        name="body-3d", title="3D body pose", dimension=3,
        metrics=(MetricColumn("mpjpe", "MPJPE", "Mean per-joint position error (mm) in camera coordinates, over all "
                              "joints of all matched poses (evaluator key mpjpe)", stored="mpjpe", lower_is_better=True),
                 MetricColumn("mpjpe_root_aligned", "MPJPE root-al.", "MPJPE (mm) after subtracting each pose's root "
                              "(pelvis or hip midpoint) from GT and prediction (mpjpe_root_aligned)",
                              stored="mpjpe_root_aligned", lower_is_better=True),
                 MetricColumn("pa_mpjpe", "PA-MPJPE", "MPJPE (mm) after aligning each predicted pose to its GT by the "
                              "best similarity transform, Procrustes (pa_mpjpe)", stored="pa_mpjpe", lower_is_better=True),
                 MetricColumn("pck3d_150", "PCK@150", "Root-aligned joint errors <= 150 mm, % (pck3d_150)",
                              stored="pck3d_150"),
                 MetricColumn("auc3d_0_150", "AUC 0-150", "Normalised area under the root-aligned PCK curve on "
                              "[0, 150] mm, a fraction in [0, 1] (auc3d_0_150)", stored="auc3d_0_150", digits=3)),
        headline="mpjpe", per_joint="mpjpe", unit="mm", partner=None,
        evaluator="evaluator.pose3d.evaluate:evaluate_body3d", validator="evaluator.pose3d.evaluate:validate_body3d",
        reader="evaluator.pose3d.formats:read_body3d", joints="",
        file_format="3D body JSON, one file per sequence, joints of the GT's skeleton (docs/formats_3d.md)",
        caption="Errors in mm (lower is better), PCK in %, AUC as a fraction.",
        footer="Numbers are the evaluator's stored results: MPJPE, root-aligned and Procrustes-aligned MPJPE in mm "
               "(lower is better), PCK within 150 mm in %, its AUC on [0, 150] mm as a fraction; per-joint values "
               "over the joints of the GT's skeleton, Total over all joints of all matched poses. Plots are "
               "rendered on the server.",
        headline_label="MPJPE"),
    TaskSpec(
        name="hand-3d", title="3D hand pose", dimension=3,
        metrics=(MetricColumn("epe3d_mean", "EPE3D mean", "Mean 3D keypoint error (mm), root-relative: keypoint 0 "
                              "subtracted from GT and prediction (epe3d_mean.root_relative)",
                              stored="epe3d_mean.root_relative", lower_is_better=True),
                 MetricColumn("epe3d_median", "EPE3D median", "Median 3D keypoint error (mm), root-relative "
                              "(epe3d_median.root_relative)", stored="epe3d_median.root_relative", lower_is_better=True),
                 MetricColumn("auc3d_20_50", "AUC 20-50", "Normalised area under the root-relative 3D PCK curve on "
                              "[20, 50] mm, a fraction in [0, 1] (auc3d_20_50.root_relative)",
                              stored="auc3d_20_50.root_relative", digits=3),
                 MetricColumn("epe3d_mean_absolute", "EPE3D abs.", "Mean 3D keypoint error (mm) in camera coordinates "
                              "(epe3d_mean.absolute)", stored="epe3d_mean.absolute", lower_is_better=True),
                 MetricColumn("epe2d_mean", "EPE2D", "Mean 2D keypoint error (px) (epe2d_mean.absolute)",
                              stored="epe2d_mean.absolute", lower_is_better=True)),
        headline="epe3d_mean", per_joint="epe3d_mean", unit="mm", partner=None,
        evaluator="evaluator.pose3d.evaluate:evaluate_hand3d", validator="evaluator.pose3d.evaluate:validate_hand3d",
        reader="evaluator.pose3d.formats:read_hand3d", joints="evaluator.pose3d.skeletons:HAND_KEYPOINT_NAMES",
        file_format="3D hand JSON, one file per sequence, 21 keypoints (docs/formats_3d.md)",
        caption="Errors in mm or px (lower is better), AUC as a fraction.",
        footer="Numbers are the evaluator's stored results: 3D keypoint errors (EPE3D) in mm, root-relative unless "
               "marked absolute, the 2D error (EPE2D) in px (lower is better), the 3D PCK AUC on [20, 50] mm as a "
               "fraction; per-joint values over the 21 hand keypoints, Total over all keypoints of all matched "
               "hands. Plots are rendered on the server.",
        headline_label="EPE3D"),
)

TASKS: dict[str, TaskSpec] = {spec.name: spec for spec in SPECS}
TASK_NAMES: tuple[str, ...] = tuple(TASKS)


def spec(task: str) -> TaskSpec | None:
    return TASKS.get(task)


def is_3d(task: str) -> bool:
    found = TASKS.get(task)
    return found is not None and found.is_3d
