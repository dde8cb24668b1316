"""Multi-person scenes: shots of people moving in front of a moving camera.

A sequence is cut into 1-3 shots (a shot cut changes camera and people, so every person after a
cut has a new track id). In each shot, foreground people stand in 1-4 groups at 3.5-14 m (so
they overlap and occlude each other), walkers and runners cross the view (entering and leaving
the frame), and with some probability a crowd stands far away (28-50 m): too small to annotate,
it becomes an ignore region but still fires the detector.

Everything is arrays over (frame F, person P, joint 15); a person is ``present`` only in the
frames of its own shot while in front of the camera.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from evaluator.joints import JOINT_INDEX

from .. import fpmath
from .camera import FPS, IMAGE_SIZES, CameraPath
from .motion import ACTIVITIES, ACTIVITY_WEIGHTS, MOVING, activity_motion
from .occlusion import occlusion_flags
from .skeleton import BodyShape, forward_kinematics

J = JOINT_INDEX
CROWD_ACTIVITIES = ("walking", "waving", "sitting", "dancing")


@dataclass(frozen=True)
class SceneSpec:
    """Ranges a sequence is drawn from."""

    frames: tuple[int, int]  # inclusive range of sequence lengths
    people: tuple[int, int]  # inclusive range of foreground people per shot
    crowd_probability: float = 0.35
    cut_probability: float = 0.3  # probability of at least one shot cut


@dataclass(frozen=True, eq=False)
class Scene:
    """Ground-truth geometry of one sequence, all frames (labeled or not)."""

    image_size: tuple[int, int]  # (width, height)
    shot_of_frame: np.ndarray  # (F,) intp
    focal: np.ndarray  # (F,) px
    pan: np.ndarray  # (F,) rad
    shake: np.ndarray  # (F, 2) px
    joints: np.ndarray  # (F, P, 15, 2) px, NaN where the person is not present
    joint_depth: np.ndarray  # (F, P, 15) m, camera depth
    head_size: np.ndarray  # (F, P) px, perspective head length (head_bottom -> head_top)
    present: np.ndarray  # (F, P) bool
    occluded: np.ndarray  # (F, P, 15) bool, hidden by a nearer body part (depth order)
    occluder: np.ndarray  # (F, P, 15) intp, nearest hiding person, -1 when visible
    track_id: np.ndarray  # (P,) int64, -1 for crowd members (never annotated)
    crowd_group: np.ndarray  # (P,) intp, crowd index, -1 for foreground people
    shot_of_person: np.ndarray  # (P,) intp
    activity: tuple[str, ...]  # (P,)
    yaw_to_camera: np.ndarray  # (F, P) rad, 0 = facing the camera, pi = back to the camera

    @property
    def num_frames(self) -> int:
        return int(self.shot_of_frame.shape[0])

    @property
    def num_persons(self) -> int:
        return int(self.track_id.shape[0])

    def in_image(self) -> np.ndarray:
        """(F, P, 15) bool: joint projects inside the image (0 <= x < W, 0 <= y < H)."""
        width, height = self.image_size
        x, y = self.joints[..., 0], self.joints[..., 1]
        with np.errstate(invalid="ignore"):
            return (x >= 0) & (x < width) & (y >= 0) & (y < height) & self.present[..., None]

    def head_boxes(self) -> np.ndarray:
        """(F, P, 4) x1, y1, x2, y2: a 0.85 s x 1.1 s box centred between head_bottom and head_top."""
        centre = 0.5 * (self.joints[:, :, J["head_bottom"]] + self.joints[:, :, J["head_top"]])
        half = self.head_size[..., None] * np.array([0.425, 0.55])
        return np.concatenate([centre - half, centre + half], -1)

    def background_flow(self, frame_a: int | np.ndarray, frame_b: int | np.ndarray, uv: np.ndarray) -> np.ndarray:
        """Image position at ``frame_b`` of static background seen at ``uv`` in ``frame_a``.

        Zoom scales about the image centre, pan shifts by ``-f dpan``, shake adds its difference.
        """
        width, height = self.image_size
        centre = np.array([width / 2, height / 2])
        scale = (self.focal[frame_b] / self.focal[frame_a])[..., None]
        shift = np.stack([-self.focal[frame_b] * (self.pan[frame_b] - self.pan[frame_a]), np.zeros_like(scale[..., 0])], -1)
        return centre + scale * (uv - centre - self.shake[frame_a]) + shift + self.shake[frame_b]


@dataclass(frozen=True, eq=False)
class _Person:
    """One simulated person of a shot, in world coordinates."""

    world: np.ndarray  # (T, 15, 3) m
    yaw: np.ndarray  # (T,) rad, world facing angle
    head: float  # m, head_bottom -> head_top
    crowd: bool
    activity: str


def _person_world(motion, shape, yaw0, root_mid, t_mid, dt):
    """World joints (T, 15, 3) and facing angle (T,) of one person."""
    body = forward_kinematics(motion.angles, shape, motion.pelvis_height)
    yaw = yaw0 + np.cumsum(motion.yaw_rate) * dt
    yaw -= yaw[t_mid] - yaw0
    step = motion.speed * dt * np.stack([np.sin(yaw), np.cos(yaw)], -1)
    travel = np.cumsum(step, 0)
    travel -= travel[t_mid]
    root_x = root_mid[0] + travel[:, 0]
    root_z = root_mid[1] + travel[:, 1]
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    world = np.empty_like(body)
    world[..., 0] = c * body[..., 0] + s * body[..., 2] + root_x[:, None]
    world[..., 2] = -s * body[..., 0] + c * body[..., 2] + root_z[:, None]
    world[..., 1] = body[..., 1] + motion.bob[:, None]
    return world, yaw


def _sample_shot(rng, T, image_size, spec: SceneSpec):
    width, _ = image_size
    cam = CameraPath.sample(T, image_size, rng)
    t = np.arange(T) / FPS
    dt = 1.0 / FPS
    people: list[_Person] = []

    # Skewed towards few people (mode at a quarter of the range), as in PoseTrack.
    lo, hi = spec.people
    n = min(hi, int(rng.triangular(lo, lo + 0.25 * (hi - lo), hi + 1)))
    n_groups = int(rng.integers(1, 5))
    group_u = rng.uniform(0.15, 0.85, n_groups) * width
    group_depth = fpmath.exp(rng.uniform(math.log(3.5), math.log(14.0), n_groups))
    for _ in range(n):
        g = int(rng.integers(n_groups))
        depth = float(np.clip(group_depth[g] * math.exp(rng.normal(0, 0.2)), 2.5, 20.0))
        activity = str(rng.choice(ACTIVITIES, p=ACTIVITY_WEIGHTS))
        u = group_u[g] + rng.normal(0, 0.16 * width)
        t_mid = int(rng.integers(0, T))
        if MOVING[activity]:
            # Mostly across the view (profile, enters and leaves); else towards or away.
            yaw0 = rng.choice([-1, 1]) * np.pi / 2 + rng.normal(0, 0.4) if rng.random() < 0.65 else (
                rng.choice([0.0, np.pi]) + rng.normal(0, 0.5)
            )
        else:
            yaw0 = np.pi + rng.normal(0, 0.7) if rng.random() < 0.85 else rng.normal(0, 0.5)
        root_mid = cam.ground_point(u, depth, t_mid)
        motion = activity_motion(activity, t, rng)
        shape = BodyShape.sample(rng)
        world, yaw = _person_world(motion, shape, float(yaw0), root_mid, t_mid, dt)
        people.append(_Person(world, yaw, shape.head, False, activity))

    crowd_size = 0
    if rng.random() < spec.crowd_probability:
        crowd_size = int(rng.integers(6, 15))
        centre_u = rng.uniform(0.2, 0.8) * width
        centre_depth = rng.uniform(28, 50)
        cx, cz = cam.ground_point(centre_u, centre_depth, 0)
        for _ in range(crowd_size):
            activity = str(rng.choice(CROWD_ACTIVITIES))
            motion = activity_motion(activity, t, rng)
            if activity == "walking":  # milling about, not crossing the view
                motion = type(motion)(motion.activity, motion.angles, 0.3, motion.yaw_rate, motion.bob, None)
            shape = BodyShape.sample(rng)
            root = (cx + rng.normal(0, 3.0), cz + rng.normal(0, 2.0))
            world, yaw = _person_world(motion, shape, float(rng.uniform(0, 2 * np.pi)), root, 0, dt)
            people.append(_Person(world, yaw, shape.head, True, activity))
    return cam, people


def sample_scene(rng: np.random.Generator, spec: SceneSpec) -> Scene:
    """One sequence: shots, people, projection, occlusion."""
    num_frames = int(rng.integers(spec.frames[0], spec.frames[1] + 1))
    image_size = IMAGE_SIZES[int(rng.integers(len(IMAGE_SIZES)))]
    cuts = 0
    if rng.random() < spec.cut_probability and num_frames >= 24:
        cuts = 1 + int(rng.random() < 0.3 and num_frames >= 36)
    bounds = np.sort(rng.choice(np.arange(12, num_frames - 11), size=cuts, replace=False)) if cuts else np.array([], int)
    starts = np.concatenate([[0], bounds]).astype(int)
    ends = np.concatenate([bounds, [num_frames]]).astype(int)

    shots = [_sample_shot(rng, int(e - s), image_size, spec) for s, e in zip(starts, ends)]
    P = sum(len(people) for _, people in shots)
    joints = np.full((num_frames, P, 15, 2), np.nan)
    depth = np.full((num_frames, P, 15), np.nan)
    head_size = np.full((num_frames, P), np.nan)
    present = np.zeros((num_frames, P), dtype=bool)
    yaw_to_camera = np.full((num_frames, P), np.nan)
    focal = np.empty(num_frames)
    pan = np.empty(num_frames)
    shake = np.empty((num_frames, 2))
    shot_of_frame = np.empty(num_frames, dtype=np.intp)
    shot_of_person = np.empty(P, dtype=np.intp)
    crowd_group = np.full(P, -1, dtype=np.intp)
    track_id = np.full(P, -1, dtype=np.int64)
    activity: list[str] = []
    next_track = 0
    col = 0
    for shot, ((cam, people), s, e) in enumerate(zip(shots, starts, ends)):
        shot_of_frame[s:e] = shot
        focal[s:e], pan[s:e], shake[s:e] = cam.focal, cam.pan, cam.shake
        n = len(people)
        if n == 0:
            continue
        world = np.stack([p.world for p in people], 1)  # (T, n, 15, 3)
        uv, zc = cam.project(world)
        cols = slice(col, col + n)
        joints[s:e, cols] = uv
        depth[s:e, cols] = zc
        head_depth = 0.5 * (zc[:, :, J["head_bottom"]] + zc[:, :, J["head_top"]])
        with np.errstate(divide="ignore", invalid="ignore"):
            head_size[s:e, cols] = np.array([p.head for p in people])[None, :] * cam.focal[:, None] / head_depth
        # Present while the whole body is well in front of the camera.
        present[s:e, cols] = np.isfinite(uv).all((-1, -2)) & (np.nanmin(zc, -1) > 1.0)
        # Facing angle relative to the viewing ray (0: facing the camera).
        yaw = np.stack([p.yaw for p in people], 1)
        root_x = world[:, :, [J["right_hip"], J["left_hip"]], 0].mean(-1)
        root_z = world[:, :, [J["right_hip"], J["left_hip"]], 2].mean(-1)
        ray = fpmath.arctan2(root_x, root_z) + cam.pan[:, None]
        yaw_to_camera[s:e, cols] = np.abs(fpmath.wrapped_angle(yaw - ray - np.pi))
        shot_of_person[cols] = shot
        crowd = np.array([p.crowd for p in people])
        crowd_group[cols] = np.where(crowd, shot, -1)
        n_fg = int((~crowd).sum())
        track_id[col : col + n_fg] = np.arange(next_track, next_track + n_fg)  # foreground come first
        next_track += n_fg
        activity.extend(p.activity for p in people)
        col += n
    joints[~present] = np.nan
    depth[~present] = np.nan
    head_size[~present] = np.nan
    in_crowd = crowd_group >= 0
    occluded, occluder = occlusion_flags(joints, depth, head_size, present, in_crowd[:, None] & in_crowd[None, :])
    return Scene(
        image_size=image_size,
        shot_of_frame=shot_of_frame,
        focal=focal,
        pan=pan,
        shake=shake,
        joints=joints,
        joint_depth=depth,
        head_size=head_size,
        present=present,
        occluded=occluded,
        occluder=occluder,
        track_id=track_id,
        crowd_group=crowd_group,
        shot_of_person=shot_of_person,
        activity=tuple(activity),
        yaw_to_camera=yaw_to_camera,
    )
