"""Procedural, seeded textures for the table (and floor / wall) perturbations: vivid patterns and
realistic materials (wood, laminate, marble, fabric, brushed metal).

Every texture is a pure function of ``(family, seed, size)``: the same arguments give the same
pixels on any machine (numpy's PCG64 and OpenCV drawing only).

Examples:
    >>> img = make_texture("bricks", seed=3, size=512)
    >>> img.shape, img.dtype
    ((512, 512, 3), dtype('uint8'))
"""

from __future__ import annotations

import colorsys

import cv2
import numpy as np

TEXTURE_FAMILIES = ("stripes", "checkers", "tiles", "bricks", "flowers", "numbers", "noise", "waves")
# Realistic table tops (another table in a lab): the low texture severities.
MATERIAL_FAMILIES = ("wood", "laminate", "marble", "fabric", "brushed-metal")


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
            cv2.rectangle(
                img,
                (x0 + mortar, y0 + mortar),
                (x0 + w - mortar, y0 + h - mortar),
                np.clip(colour, 0, 255).tolist(),
                -1,
            )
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
        cv2.putText(
            img,
            text,
            org,
            cv2.FONT_HERSHEY_SIMPLEX,
            scale,
            pal[1 + rng.integers(len(pal) - 1)].tolist(),
            max(2, int(3 * scale)),
            cv2.LINE_AA,
        )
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


def _value_noise(rng, size: int, cells: int, octaves: int = 3) -> np.ndarray:
    """Smooth fractal noise in [0, 1] (cubic-upsampled random grids, halving amplitude per octave)."""
    out = np.zeros((size, size), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        n = cells * 2**o
        grid = rng.uniform(0, 1, (n, n)).astype(np.float32)
        out += amp * cv2.resize(grid, (size, size), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp /= 2
    out /= total
    return np.clip((out - out.min()) / max(float(np.ptp(out)), 1e-6), 0, 1)


def _shade(base_rgb, field: np.ndarray, depth: float) -> np.ndarray:
    """A colour modulated by a [0, 1] field: base * (1 - depth/2 + depth * field)."""
    base = np.asarray(base_rgb, np.float32)
    return np.clip(base[None, None] * (1 - depth / 2 + depth * field[..., None]), 0, 255)


# Natural colours (RGB) per material: sampled per texture, never the saturated palette.
_WOODS = ((176, 124, 78), (139, 90, 52), (205, 165, 115), (110, 72, 45), (222, 190, 150), (160, 110, 75))
_MARBLES = ((236, 234, 228), (214, 210, 203), (190, 186, 180), (60, 60, 64))
_FABRICS = ((120, 130, 150), (150, 80, 70), (90, 110, 90), (200, 190, 170), (70, 80, 110), (170, 160, 150))
_METALS = ((170, 172, 176), (140, 142, 146), (196, 190, 180), (120, 118, 114))
_LAMINATES = ((232, 228, 218), (200, 196, 188), (180, 150, 120), (225, 215, 195), (150, 150, 150))


def _pick(rng, colours) -> np.ndarray:
    return np.asarray(colours[int(rng.integers(len(colours)))], np.float32) + rng.uniform(-12, 12, 3)


def _wood(rng, size, _pal):
    """Planks with growth rings and grain along them."""
    base = _pick(rng, _WOODS)
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32) / size
    plank = size // int(rng.integers(3, 7))
    warp = _value_noise(rng, size, 4) * rng.uniform(4, 10)
    rings = 0.5 + 0.5 * np.sin(2 * np.pi * (yy * rng.uniform(18, 40) + warp))
    grain = _value_noise(rng, size, 64, 2)
    field = 0.55 * rings + 0.45 * grain
    img = _shade(base, field, 0.5)
    rows = (np.arange(size) // plank) % 2  # alternate planks a little lighter or darker
    img *= (1 + rng.uniform(0.04, 0.1) * (rows[:, None, None] * 2 - 1)).astype(np.float32)
    img[(np.arange(size) % plank) < 2] *= 0.6  # the joints between planks
    return np.clip(img, 0, 255)


def _marble(rng, size, _pal):
    """Veins: a sine of a turbulent field over a pale or dark stone."""
    base = _pick(rng, _MARBLES)
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32) / size
    turb = _value_noise(rng, size, 3, 4) * rng.uniform(5, 9)
    angle = rng.uniform(0, np.pi)
    veins = np.abs(np.sin(2 * np.pi * ((xx * np.cos(angle) + yy * np.sin(angle)) * rng.uniform(2, 4) + turb)))
    field = 1 - (1 - veins) ** 8  # thin dark veins on a mostly even stone
    vein_colour = base * (0.55 if base.mean() > 128 else 1.8)
    mix = (1 - field)[..., None] * 0.8
    return np.clip(base * (1 - mix) + vein_colour * mix, 0, 255) * (0.96 + 0.08 * _value_noise(rng, size, 8))[..., None]


def _fabric(rng, size, _pal):
    """A woven twill: two thread directions with slight irregularity."""
    base = _pick(rng, _FABRICS)
    period = int(rng.integers(6, 12))
    yy, xx = np.mgrid[0:size, 0:size]
    warp = 0.5 + 0.5 * np.sin(2 * np.pi * xx / period)
    weft = 0.5 + 0.5 * np.sin(2 * np.pi * yy / period)
    over = ((xx // period + yy // period) % 2).astype(np.float32)
    field = over * warp + (1 - over) * weft
    field = 0.7 * field + 0.3 * _value_noise(rng, size, 32, 2)
    return _shade(base, field, 0.45)


def _brushed_metal(rng, size, _pal):
    """Fine parallel scratches and a soft sheen."""
    base = _pick(rng, _METALS)
    streaks = rng.normal(0, 1, (size, 1)).astype(np.float32) * np.ones((1, size), np.float32)
    streaks = cv2.GaussianBlur(
        streaks + 0.3 * rng.normal(0, 1, (size, size)).astype(np.float32), (0, 0), sigmaX=9, sigmaY=0.6
    )
    streaks = (streaks - streaks.min()) / max(float(np.ptp(streaks)), 1e-6)
    sheen = _value_noise(rng, size, 2, 1)
    field = 0.6 * streaks + 0.4 * sheen
    img = _shade(base, field, 0.35)
    return img if rng.uniform() < 0.5 else np.ascontiguousarray(img.transpose(1, 0, 2))


def _laminate(rng, size, _pal):
    """A plain laminate with a faint speckle (the mildest change: another colour, almost no pattern)."""
    base = _pick(rng, _LAMINATES)
    speckle = _value_noise(rng, size, 96, 1)
    return _shade(base, speckle, 0.12)


_MATERIAL_MAKERS = {
    "wood": _wood,
    "laminate": _laminate,
    "marble": _marble,
    "fabric": _fabric,
    "brushed-metal": _brushed_metal,
}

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


ALL_FAMILIES = MATERIAL_FAMILIES + TEXTURE_FAMILIES


def make_texture(family: str, seed: int, size: int = 512) -> np.ndarray:
    """A ``(size, size, 3)`` uint8 RGB texture, deterministic in ``(family, seed, size)``: a vivid pattern
    (:data:`TEXTURE_FAMILIES`) or a realistic table material in natural colours (:data:`MATERIAL_FAMILIES`)."""
    if family in _MATERIAL_MAKERS:
        rng = np.random.default_rng((seed, 100 + MATERIAL_FAMILIES.index(family)))
        return np.ascontiguousarray(_MATERIAL_MAKERS[family](rng, size, None).astype(np.uint8))
    if family not in _MAKERS:
        raise ValueError(f"unknown texture family {family!r}; valid: {', '.join(ALL_FAMILIES)}")
    rng = np.random.default_rng((seed, TEXTURE_FAMILIES.index(family)))
    pal = _palette(rng, int(rng.integers(3, 6)))
    return np.ascontiguousarray(_MAKERS[family](rng, size, pal).astype(np.uint8))
