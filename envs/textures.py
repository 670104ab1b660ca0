"""Procedural, vibrant, seeded textures for the table (and floor / wall) perturbations.

Every texture is a pure function of ``(family, seed, size)``: the same arguments give the same
pixels on any machine (numpy's PCG64 and OpenCV drawing only).

Example:
    >>> img = make_texture("bricks", seed=3, size=512)
    >>> img.shape, img.dtype
    ((512, 512, 3), dtype('uint8'))
"""

from __future__ import annotations

import colorsys

import cv2
import numpy as np

TEXTURE_FAMILIES = ("stripes", "checkers", "tiles", "bricks", "flowers", "numbers", "noise", "waves")


def _palette(rng: np.random.Generator, n: int) -> np.ndarray:
    """n vibrant colours (high saturation and value, spread hues) as uint8 RGB."""
    base = rng.uniform()
    hues = (base + np.arange(n) / n + rng.uniform(-0.05, 0.05, n)) % 1.0
    rgb = [colorsys.hsv_to_rgb(h, rng.uniform(0.7, 1.0), rng.uniform(0.75, 1.0)) for h in hues]
    return (np.array(rgb) * 255).astype(np.uint8)


def _stripes(rng, size, pal):
    width = int(rng.integers(size // 32, size // 8))
    angle = rng.uniform(0, np.pi)
    yy, xx = np.mgrid[0:size, 0:size]
    band = ((xx * np.cos(angle) + yy * np.sin(angle)) // width).astype(int) % len(pal)
    return pal[band]


def _checkers(rng, size, pal):
    cell = int(rng.integers(size // 16, size // 4))
    yy, xx = np.mgrid[0:size, 0:size]
    return pal[((xx // cell + yy // cell) % 2)]


def _tiles(rng, size, pal):
    cell = int(rng.integers(size // 12, size // 5))
    grout = max(2, cell // 12)
    n = size // cell + 1
    colours = pal[rng.integers(0, len(pal), (n, n))]
    img = np.kron(colours, np.ones((cell, cell, 1), np.uint8))[:size, :size].copy()
    yy, xx = np.mgrid[0:size, 0:size]
    img[((yy % cell) < grout) | ((xx % cell) < grout)] = 235
    return img


def _bricks(rng, size, pal):
    h = int(rng.integers(size // 20, size // 8))
    w = 2 * h
    mortar = max(2, h // 8)
    img = np.full((size, size, 3), 220, np.uint8)
    for row in range(size // h + 1):
        offset = (w // 2) * (row % 2)
        for col in range(-1, size // w + 2):
            x0, y0 = col * w + offset, row * h
            colour = pal[rng.integers(len(pal))].astype(int) + rng.integers(-20, 20, 3)
            cv2.rectangle(img, (x0 + mortar, y0 + mortar), (x0 + w - mortar, y0 + h - mortar),
                          np.clip(colour, 0, 255).tolist(), -1)  # fmt: skip
    return img


def _flowers(rng, size, pal):
    img = np.empty((size, size, 3), np.uint8)
    img[:] = pal[0]
    for _ in range(int(rng.integers(25, 60))):
        cx, cy = rng.integers(0, size, 2)
        r = int(rng.integers(size // 40, size // 12))
        petals, colour = int(rng.integers(5, 9)), pal[1 + rng.integers(len(pal) - 1)].tolist()
        for k in range(petals):
            a = 2 * np.pi * k / petals
            px, py = int(cx + 1.2 * r * np.cos(a)), int(cy + 1.2 * r * np.sin(a))
            cv2.circle(img, (px, py), r, colour, -1, lineType=cv2.LINE_AA)
        cv2.circle(img, (int(cx), int(cy)), max(2, r // 2), (255, 220, 40), -1, lineType=cv2.LINE_AA)
    return img


def _numbers(rng, size, pal):
    img = np.empty((size, size, 3), np.uint8)
    img[:] = pal[0]
    for _ in range(int(rng.integers(30, 70))):
        text = str(int(rng.integers(0, 100)))
        scale = rng.uniform(1.0, 3.5) * size / 512
        org = (int(rng.integers(-20, size)), int(rng.integers(20, size + 20)))
        cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, pal[1 + rng.integers(len(pal) - 1)].tolist(),
                    max(2, int(3 * scale)), cv2.LINE_AA)  # fmt: skip
    return img


def _noise(rng, size, pal):
    cells = int(rng.integers(6, 24))
    field = rng.uniform(0, len(pal) - 1, (cells, cells)).astype(np.float32)
    field = cv2.resize(field, (size, size), interpolation=cv2.INTER_CUBIC)
    idx = np.clip(field, 0, len(pal) - 1.001)
    lo = np.floor(idx).astype(int)
    frac = (idx - lo)[..., None]
    return ((1 - frac) * pal[lo] + frac * pal[lo + 1]).astype(np.uint8)


def _waves(rng, size, pal):
    yy, xx = np.mgrid[0:size, 0:size] / size
    f1, f2 = rng.uniform(2, 8, 2)
    phase = np.sin(2 * np.pi * (f1 * xx + 0.3 * np.sin(2 * np.pi * f2 * yy)))
    band = ((phase + 1) / 2 * (len(pal) - 1e-3)).astype(int)
    return pal[band]


_MAKERS = {
    "stripes": _stripes,
    "checkers": _checkers,
    "tiles": _tiles,
    "bricks": _bricks,
    "flowers": _flowers,
    "numbers": _numbers,
    "noise": _noise,
    "waves": _waves,
}


def make_texture(family: str, seed: int, size: int = 512) -> np.ndarray:
    """A vibrant ``(size, size, 3)`` uint8 RGB texture, deterministic in ``(family, seed, size)``."""
    if family not in _MAKERS:
        raise ValueError(f"unknown texture family {family!r}; valid: {', '.join(TEXTURE_FAMILIES)}")
    rng = np.random.default_rng((seed, TEXTURE_FAMILIES.index(family)))
    pal = _palette(rng, int(rng.integers(3, 6)))
    return np.ascontiguousarray(_MAKERS[family](rng, size, pal).astype(np.uint8))
