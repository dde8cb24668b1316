"""The site icon, drawn here from one small geometry: a keypoint skeleton (a tracked pose) on a
rounded square. ``svg()`` for ``<link rel="icon">``, ``ico()`` for browsers asking for
``/favicon.ico`` (an ICO holding one 32x32 PNG, a form every current browser reads).

Nothing is downloaded or copied: the PNG is rasterised by the functions below with numpy and
zlib, once per process.
"""

from __future__ import annotations

import functools
import struct
import zlib

import numpy as np

SIZE = 32
BACKGROUND = (0x1F, 0x5F, 0xBF)  # the accent blue of static/style.css
FOREGROUND = (0xFF, 0xFF, 0xFF)
# Keypoints in a 32x32 box: head, neck, hands, hip centre, knees / feet.
POINTS = {"head": (16, 7), "neck": (16, 12), "lhand": (8, 17), "rhand": (24, 17), "hip": (16, 20),
          "lfoot": (10, 27), "rfoot": (22, 27)}
BONES = (("head", "neck"), ("neck", "lhand"), ("neck", "rhand"), ("neck", "hip"), ("hip", "lfoot"),
         ("hip", "rfoot"))
BONE_WIDTH, JOINT_RADIUS, HEAD_RADIUS, CORNER = 2.2, 2.0, 3.2, 6


def svg() -> str:
    bg = "#{:02x}{:02x}{:02x}".format(*BACKGROUND)
    lines = "".join(f'<line x1="{POINTS[a][0]}" y1="{POINTS[a][1]}" x2="{POINTS[b][0]}" y2="{POINTS[b][1]}"/>'
                    for a, b in BONES)
    dots = "".join(f'<circle cx="{x}" cy="{y}" r="{HEAD_RADIUS if name == "head" else JOINT_RADIUS}"/>'
                   for name, (x, y) in POINTS.items())
    return (f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {SIZE} {SIZE}" width="{SIZE}" height="{SIZE}">'
            f'<rect width="{SIZE}" height="{SIZE}" rx="{CORNER}" fill="{bg}"/>'
            f'<g stroke="#fff" stroke-width="{BONE_WIDTH}" stroke-linecap="round">{lines}</g>'
            f'<g fill="#fff">{dots}</g></svg>')


def _coverage() -> tuple[np.ndarray, np.ndarray]:
    """(inside the rounded square, on the skeleton) per pixel, 4x4 supersampled, in [0, 1]."""
    sub = 4
    c = (np.arange(SIZE * sub) + 0.5) / sub
    x, y = np.meshgrid(c, c)
    # Rounded square: distance to the inner rectangle shrunk by the corner radius.
    dx = np.maximum(np.abs(x - SIZE / 2) - (SIZE / 2 - CORNER), 0)
    dy = np.maximum(np.abs(y - SIZE / 2) - (SIZE / 2 - CORNER), 0)
    square = np.hypot(dx, dy) <= CORNER
    figure = np.zeros_like(square)
    for a, b in BONES:
        (ax, ay), (bx, by) = POINTS[a], POINTS[b]
        t = np.clip(((x - ax) * (bx - ax) + (y - ay) * (by - ay)) / ((bx - ax) ** 2 + (by - ay) ** 2), 0, 1)
        figure |= np.hypot(x - ax - t * (bx - ax), y - ay - t * (by - ay)) <= BONE_WIDTH / 2
    for name, (px, py) in POINTS.items():
        figure |= np.hypot(x - px, y - py) <= (HEAD_RADIUS if name == "head" else JOINT_RADIUS)

    def down(mask):
        return mask.reshape(SIZE, sub, SIZE, sub).mean(axis=(1, 3))

    return down(square), down(figure & square)


def rgba() -> np.ndarray:
    square, figure = _coverage()
    colour = np.array(BACKGROUND, float) * (1 - figure[..., None]) + np.array(FOREGROUND, float) * figure[..., None]
    alpha = square * 255
    return np.dstack([colour, alpha]).round().astype(np.uint8)


def png(pixels: np.ndarray) -> bytes:
    height, width, _ = pixels.shape

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    raw = b"".join(b"\x00" + pixels[row].tobytes() for row in range(height))  # filter type 0 per row
    header = struct.pack(">IIBBBBB", width, height, 8, 6, 0, 0, 0)  # 8-bit RGBA
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")


@functools.lru_cache(maxsize=1)
def ico() -> bytes:
    image = png(rgba())
    directory = struct.pack("<HHH", 0, 1, 1)  # reserved, type 1 (icon), one image
    entry = struct.pack("<BBBBHHII", SIZE, SIZE, 0, 0, 1, 32, len(image), 6 + 16)
    return directory + entry + image
