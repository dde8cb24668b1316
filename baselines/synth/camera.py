"""Moving pinhole camera: pan, zoom and hand-held shake over a shot.

World frame: y up, ground plane y = 0, the camera at ``(x0, height, 0)`` looking along +z, tilted
down by ``tilt``. At frame t the camera pans (yaw ``pan[t]``), zooms (focal ``f0 * zoom[t]``)
and shakes (an AR(1) image-space jitter ``shake[t]``, pixels). A world point is projected as

    [Xc, Yc, Zc] = R_tilt R_pan(t) (P - C),   u = cx + f(t) Xc / Zc + shake_u(t),
                                                v = cy - f(t) Yc / Zc + shake_v(t)

so the image scale of a person is ``f / depth``: perspective scale from depth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import fpmath

# PoseTrack videos are mostly 16:9 at these sizes (YouTube sources).
IMAGE_SIZES = ((1280, 720), (1920, 1080), (854, 480), (1280, 720), (640, 360))
FPS = 25.0


@dataclass(frozen=True, eq=False)
class CameraPath:
    image_size: tuple[int, int]  # (width, height)
    height: float  # m above the ground
    tilt: float  # rad, downwards
    focal: np.ndarray  # (T,) px, zoom included
    pan: np.ndarray  # (T,) rad
    shake: np.ndarray  # (T, 2) px

    @staticmethod
    def sample(num_frames: int, image_size: tuple[int, int], rng: np.random.Generator) -> CameraPath:
        width, _ = image_size
        t = np.arange(num_frames) / FPS
        f0 = width * rng.uniform(0.8, 1.4)
        # Zoom: half of the shots zoom smoothly in or out by up to 35%.
        zoom_amount = rng.uniform(-0.35, 0.35) if rng.random() < 0.5 else 0.0
        ramp = np.clip((t - t[-1] * rng.uniform(0, 0.5)) / max(t[-1] * 0.5, 1e-6), 0, 1)
        focal = f0 * (1 + zoom_amount * (3 * ramp**2 - 2 * fpmath.power(ramp, 3.0)))
        # Pan: a slow sweep (following people) plus drift.
        pan_rate = rng.normal(0, 0.08) if rng.random() < 0.6 else 0.0
        pan = pan_rate * t + 0.02 * np.sin(2 * np.pi * rng.uniform(0.05, 0.2) * t + rng.uniform(0, 6))
        # Shake: AR(1) jitter, strong for hand-held shots.
        amplitude = rng.choice([0.3, 1.0, 4.0], p=[0.4, 0.4, 0.2])
        noise = rng.normal(0, amplitude, size=(num_frames, 2))
        shake = np.zeros((num_frames, 2))
        for i in range(num_frames):  # T <= 150 steps: cheap and exact AR(1)
            shake[i] = (0.8 * shake[i - 1] if i else 0.0) + noise[i]
        return CameraPath(
            image_size=image_size,
            height=float(rng.uniform(1.3, 3.0)),
            tilt=float(np.deg2rad(rng.uniform(0, 12))),
            focal=focal,
            pan=pan,
            shake=shake,
        )

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points (T, ..., 3) -> image points (T, ..., 2) and depths Zc (T, ..., ).

        Points at depth below 0.3 m (behind or inside the camera) come back as NaN.
        """
        width, height = self.image_size
        shape = points.shape
        pts = points.reshape(shape[0], -1, 3)
        x = pts[..., 0]
        y = pts[..., 1] - self.height
        z = pts[..., 2]
        cp, sp = np.cos(self.pan)[:, None], np.sin(self.pan)[:, None]
        xc = cp * x - sp * z
        zc = sp * x + cp * z
        ct, st = np.cos(self.tilt), np.sin(self.tilt)
        yc = ct * y + st * zc
        zc = -st * y + ct * zc
        f = self.focal[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = width / 2 + f * xc / zc + self.shake[:, 0:1]
            v = height / 2 - f * yc / zc + self.shake[:, 1:2]
        behind = zc < 0.3
        u[behind] = np.nan
        v[behind] = np.nan
        uv = np.stack([u, v], -1).reshape(*shape[:-1], 2)
        return uv, zc.reshape(shape[:-1])

    def ground_point(self, u: float, depth: float, frame: int = 0) -> tuple[float, float]:
        """World (x, z) on the ground seen at image column ``u`` and camera depth ``depth``."""
        width, _ = self.image_size
        xc = (u - width / 2) * depth / self.focal[frame]
        # Undo the pan of that frame (tilt changes depth little for ground points; ignored).
        c, s = np.cos(self.pan[frame]), np.sin(self.pan[frame])
        return float(c * xc + s * depth), float(-s * xc + c * depth)
