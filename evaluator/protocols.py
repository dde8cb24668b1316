"""The two evaluation protocols: one code path, switched by these flags.

``poseval`` reproduces the official PoseTrack evaluator (poseval, HEAD 4258a15) number for
number, defects included; ``posetrack`` (the default) fixes them. docs/protocols.md explains
every flag and why it differs.
"""

from __future__ import annotations

from dataclasses import dataclass

# poseval's fallback score for a predicted joint without a confidence.
POSEVAL_MISSING_SCORE = -9999.0


@dataclass(frozen=True)
class Protocol:
    name: str
    # Frames: "position" (n-th prediction frame = n-th GT frame) or "image" (by image id,
    # falling back to frame id, then file name).
    align_by: str
    # Evaluated frames: "gt_persons" (frames with at least one GT person, labeled or not) or
    # "labeled" (every frame flagged is_labeled, with or without GT persons).
    evaluated_frames: str
    # Tracking skips the last evaluated frame of each sequence (a poseval defect).
    skip_last_tracking_frame: bool
    # Frames with no GT person or no predicted person add one miss and one false positive per
    # joint instead of their real counts (a poseval defect).
    dummy_entries: bool
    # A GT joint is annotated when present in the file ("present": poseval) or when, in
    # addition, its visibility flag is non-zero ("flag").
    gt_annotated: str
    # Persons without any (remaining) joint are dropped before matching.
    drop_empty_persons: bool
    # AP tie handling: "argsort" (poseval's np.argsort(scores)[::-1], order-dependent) or
    # "grouped" (equal scores form one threshold step).
    ap_ties: str
    # Score given to predicted joints without a confidence.
    missing_score: float


POSEVAL = Protocol(
    name="poseval",
    align_by="position",
    evaluated_frames="gt_persons",
    skip_last_tracking_frame=True,
    dummy_entries=True,
    gt_annotated="present",
    drop_empty_persons=False,
    ap_ties="argsort",
    missing_score=POSEVAL_MISSING_SCORE,
)

POSETRACK = Protocol(
    name="posetrack",
    align_by="image",
    evaluated_frames="labeled",
    skip_last_tracking_frame=False,
    dummy_entries=False,
    gt_annotated="flag",
    drop_empty_persons=True,
    ap_ties="grouped",
    missing_score=float("-inf"),
)

PROTOCOLS = {p.name: p for p in (POSETRACK, POSEVAL)}


def get_protocol(name: str | Protocol) -> Protocol:
    if isinstance(name, Protocol):
        return name
    try:
        return PROTOCOLS[name]
    except KeyError:
        raise ValueError(f"unknown protocol {name!r}; expected one of {sorted(PROTOCOLS)}") from None
