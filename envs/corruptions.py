"""Camera faults: ImageNet-C's image corruptions, applied to a rendered frame before the encoder.

The formulas and severity constants are ImageNet-C's (Hendrycks & Dietterich, 2019), as the
maintained ``imagecorruptions`` package implements them; that package does not import on numpy 2 /
SciPy 1.14 (``np.float_``, ``scipy.ndimage.interpolation``, ``pkg_resources``), so they are written
again here with numpy, OpenCV and Pillow, and ``tests/test_corruptions.py`` checks every kind
against ``imagecorruptions`` (shimmed) on the same image and random seed.

The corruption *factor* (``perturbation="corruption"``) grades them on pvr-gym's own scale
(:data:`ALPHA_SEVERITY`: ImageNet-C's severities are far past what a PVR policy tolerates).

Randomness comes from the ``numpy.random.RandomState`` passed in, drawn in the order
``imagecorruptions`` draws from numpy's global state, so ``np.random.seed(s)`` there and
``RandomState(s)`` here give the same frame.

| kind | split | what it models |
|---|---|---|
| ``gaussian_noise``, ``shot_noise`` | eval | sensor noise (read noise, photon counting) |
| ``defocus_blur``, ``motion_blur`` | eval | a lens out of focus, camera shake |
| ``jpeg_compression`` | eval | a compressed video stream |
| ``brightness``, ``contrast`` | eval | exposure and gain |
| ``fog`` | eval | haze |
| ``speckle_noise``, ``gaussian_blur``, ``saturate`` | train | ImageNet-C's held-out corruptions |

Examples:
    >>> out = corrupt(frame, "motion_blur", severity=3, rng=np.random.RandomState(0))   # ImageNet-C's severity 3
    >>> out.shape == frame.shape and out.dtype == np.uint8
    True
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable

import numpy as np

EVAL_KINDS = (
    "gaussian_noise",
    "shot_noise",
    "defocus_blur",
    "motion_blur",
    "jpeg_compression",
    "brightness",
    "contrast",
    "fog",
)
TRAIN_KINDS = ("speckle_noise", "gaussian_blur", "saturate")
KINDS = EVAL_KINDS + TRAIN_KINDS
# Kinds whose random draw is a property of the episode (one haze pattern, one shake direction), not of
# each frame as sensor noise is: their generator is seeded per episode, the noises' per frame.
EPISODE_STATIC = frozenset({"motion_blur", "fog"})


def _unit(x: np.ndarray) -> np.ndarray:
    return np.asarray(x, np.float64) / 255.0


def gaussian_noise(x, severity, rng):
    c = [0.08, 0.12, 0.18, 0.26, 0.38][severity - 1]
    x = _unit(x)
    return np.clip(x + rng.normal(size=x.shape, scale=c), 0, 1) * 255


def shot_noise(x, severity, rng):
    c = [60, 25, 12, 5, 3][severity - 1]
    x = _unit(x)
    return np.clip(rng.poisson(x * c) / float(c), 0, 1) * 255


def speckle_noise(x, severity, rng):
    c = [0.15, 0.2, 0.35, 0.45, 0.6][severity - 1]
    x = _unit(x)
    return np.clip(x + x * rng.normal(size=x.shape, scale=c), 0, 1) * 255


def gaussian_blur(x, severity, rng):
    from scipy import ndimage

    c = [1, 2, 3, 4, 6][severity - 1]
    # skimage.filters.gaussian(..., channel_axis=-1): SciPy's filter, sigma 0 across channels, edges 'nearest'.
    x = ndimage.gaussian_filter(_unit(x), sigma=(c, c, 0), mode="nearest", truncate=4.0)
    return np.clip(x, 0, 1) * 255


def _disk(radius: float, alias_blur: float) -> np.ndarray:
    import cv2

    span: np.ndarray
    if radius <= 8:
        span, ksize = np.arange(-8, 8 + 1), (3, 3)
    else:
        span, ksize = np.arange(-radius, radius + 1), (5, 5)
    xx, yy = np.meshgrid(span, span)
    disk = np.array((xx**2 + yy**2) <= radius**2, dtype=np.float32)
    disk /= np.sum(disk)
    return cv2.GaussianBlur(disk, ksize=ksize, sigmaX=alias_blur)


def defocus_blur(x, severity, rng):
    import cv2

    c = [(3, 0.1), (4, 0.5), (6, 0.5), (8, 0.5), (10, 0.5)][severity - 1]
    x = _unit(x)
    kernel = _disk(radius=c[0], alias_blur=c[1])
    channels = np.array([cv2.filter2D(x[:, :, d], -1, kernel) for d in range(3)]).transpose((1, 2, 0))
    return np.clip(channels, 0, 1) * 255


def _shift(image: np.ndarray, dx: int, dy: int) -> np.ndarray:
    if dx < 0:
        shifted = np.roll(image, shift=image.shape[1] + dx, axis=1)
        shifted[:, dx:] = shifted[:, dx - 1 : dx]
    elif dx > 0:
        shifted = np.roll(image, shift=dx, axis=1)
        shifted[:, :dx] = shifted[:, dx : dx + 1]
    else:
        shifted = image
    if dy < 0:
        shifted = np.roll(shifted, shift=image.shape[0] + dy, axis=0)
        shifted[dy:, :] = shifted[dy - 1 : dy, :]
    elif dy > 0:
        shifted = np.roll(shifted, shift=dy, axis=0)
        shifted[:dy, :] = shifted[dy : dy + 1, :]
    return shifted


def motion_blur(x, severity, rng):
    radius, sigma = [(10, 3), (15, 5), (15, 8), (15, 12), (20, 15)][severity - 1]
    x = np.array(x)
    angle = rng.uniform(-45, 45)
    width = radius * 2 + 1
    kernel = np.exp(-(np.arange(width) ** 2) / (2 * sigma**2)) / (np.sqrt(2 * np.pi) * sigma)
    kernel = kernel / np.sum(kernel)
    point = (width * np.sin(np.deg2rad(angle)), width * np.cos(np.deg2rad(angle)))
    hypot = math.hypot(point[0], point[1])
    blurred = np.zeros_like(x, dtype=np.float32)
    for i in range(width):
        dy = -math.ceil(((i * point[0]) / hypot) - 0.5)
        dx = -math.ceil(((i * point[1]) / hypot) - 0.5)
        if abs(dy) >= x.shape[0] or abs(dx) >= x.shape[1]:
            break  # the simulated motion left the image
        blurred = blurred + kernel[i] * _shift(x, dx, dy)
    return np.clip(blurred, 0, 255)


def _plasma_fractal(rng, mapsize: int = 256, wibbledecay: float = 3) -> np.ndarray:
    """A diamond-square heightmap in [0, 1] (ImageNet-C's fog)."""
    assert mapsize & (mapsize - 1) == 0
    maparray = np.empty((mapsize, mapsize), dtype=np.float64)
    maparray[0, 0] = 0
    stepsize = mapsize
    wibble = 100.0

    def wibbledmean(array):
        return array / 4 + wibble * rng.uniform(-wibble, wibble, array.shape)

    while stepsize >= 2:
        cornerref = maparray[0:mapsize:stepsize, 0:mapsize:stepsize]
        squareaccum = cornerref + np.roll(cornerref, shift=-1, axis=0)
        squareaccum += np.roll(squareaccum, shift=-1, axis=1)
        maparray[stepsize // 2 : mapsize : stepsize, stepsize // 2 : mapsize : stepsize] = wibbledmean(squareaccum)
        drgrid = maparray[stepsize // 2 : mapsize : stepsize, stepsize // 2 : mapsize : stepsize]
        ulgrid = maparray[0:mapsize:stepsize, 0:mapsize:stepsize]
        ltsum = drgrid + np.roll(drgrid, 1, axis=0) + ulgrid + np.roll(ulgrid, -1, axis=1)
        maparray[0:mapsize:stepsize, stepsize // 2 : mapsize : stepsize] = wibbledmean(ltsum)
        ttsum = drgrid + np.roll(drgrid, 1, axis=1) + ulgrid + np.roll(ulgrid, -1, axis=0)
        maparray[stepsize // 2 : mapsize : stepsize, 0:mapsize:stepsize] = wibbledmean(ttsum)
        stepsize //= 2
        wibble /= wibbledecay
    maparray -= maparray.min()
    return maparray / maparray.max()


def fog(x, severity, rng):
    c = [(1.5, 2), (2.0, 2), (2.5, 1.7), (2.5, 1.5), (3.0, 1.4)][severity - 1]
    h, w = x.shape[:2]
    side = max(x.shape)
    map_size = 1 if side == 0 else 2 ** (int(side) - 1).bit_length()
    x = _unit(x)
    max_val = x.max()
    x += c[0] * _plasma_fractal(rng, mapsize=map_size, wibbledecay=c[1])[:h, :w][..., np.newaxis]
    return np.clip(x * max_val / (max_val + c[0]), 0, 1) * 255


def contrast(x, severity, rng):
    c = [0.4, 0.3, 0.2, 0.1, 0.05][severity - 1]
    x = _unit(x)
    means = np.mean(x, axis=(0, 1), keepdims=True)
    return np.clip((x - means) * c + means, 0, 1) * 255


def _rgb2hsv(rgb: np.ndarray) -> np.ndarray:
    """scikit-image's ``rgb2hsv`` (floats in [0, 1])."""
    v = rgb.max(-1)
    delta = np.ptp(rgb, -1)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(delta == 0, 0.0, delta / v)
        h = np.zeros_like(v)
        for channel, offset, a, b in ((0, 0.0, 1, 2), (1, 2.0, 2, 0), (2, 4.0, 0, 1)):  # on ties the last wins
            idx = rgb[..., channel] == v
            h[idx] = offset + (rgb[idx, a] - rgb[idx, b]) / delta[idx]
    h = (h / 6.0) % 1.0
    h[delta == 0] = 0.0
    out = np.stack([h, s, v], axis=-1)
    out[np.isnan(out)] = 0
    return out


def _hsv2rgb(hsv: np.ndarray) -> np.ndarray:
    """scikit-image's ``hsv2rgb``."""
    h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    hi = np.floor(h * 6)
    f = h * 6 - hi
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    hi = np.stack([hi, hi, hi], axis=-1).astype(np.uint8) % 6
    choices = np.stack(
        [np.stack(c, axis=-1) for c in ((v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q))]
    )
    return np.choose(hi, choices)


def brightness(x, severity, rng):
    c = [0.1, 0.2, 0.3, 0.4, 0.5][severity - 1]
    x = _rgb2hsv(_unit(x))
    x[:, :, 2] = np.clip(x[:, :, 2] + c, 0, 1)
    return np.clip(_hsv2rgb(x), 0, 1) * 255


def saturate(x, severity, rng):
    c = [(0.3, 0), (0.1, 0), (2, 0), (5, 0.1), (20, 0.2)][severity - 1]
    x = _rgb2hsv(_unit(x))
    x[:, :, 1] = np.clip(x[:, :, 1] * c[0] + c[1], 0, 1)
    return np.clip(_hsv2rgb(x), 0, 1) * 255


def jpeg_compression(x, severity, rng):
    from PIL import Image

    quality = [25, 18, 15, 10, 7][severity - 1]
    buf = io.BytesIO()
    Image.fromarray(np.asarray(x, np.uint8)).save(buf, "JPEG", quality=quality)
    return np.array(Image.open(buf))


CORRUPTIONS: dict[str, Callable] = {
    f.__name__: f
    for f in (
        gaussian_noise,
        shot_noise,
        speckle_noise,
        gaussian_blur,
        defocus_blur,
        motion_blur,
        fog,
        contrast,
        brightness,
        saturate,
        jpeg_compression,
    )
}


# pvr-gym's severities 1-5 per kind: ImageNet-C's severity 5 of the kind blended over the frame at alpha,
# alpha chosen so each level moves EfficientNet-Lite2's global feature about as far whatever the kind
# (0.3 / 0.6 / 1.0 / 1.8 / 3.0 times the median distance between two clean starts, on 8 dev starts of
# CoffeePull, Disassemble and PegInsertSide: scripts/corruption_scale.py). ImageNet-C's own severity 1
# already moves it 3.5-3.9x and its severities 2-5 put the rank suite's policies near the floor
# (docs/corruption-severity.md), so they are the named points easy / medium / hard (severities 1 / 3 / 5,
# unblended). Brightness and saturation never move it 3x (2.2x and 2.9x at full strength): level 5 is
# ImageNet-C's severity 5 for them.
ALPHA_SEVERITY: dict[str, tuple[float, ...]] = {
    "gaussian_noise": (0.0034, 0.004, 0.0052, 0.013, 0.052),
    "shot_noise": (0.0033, 0.0039, 0.0049, 0.014, 0.055),
    "defocus_blur": (0.043, 0.089, 0.16, 0.31, 0.45),
    "motion_blur": (0.039, 0.09, 0.16, 0.3, 0.47),
    "jpeg_compression": (0.043, 0.08, 0.13, 0.22, 0.35),
    "brightness": (0.084, 0.18, 0.36, 0.75, 1.0),
    "contrast": (0.051, 0.13, 0.23, 0.44, 0.66),
    "fog": (0.016, 0.053, 0.12, 0.27, 0.52),
    "speckle_noise": (0.0036, 0.0046, 0.0082, 0.021, 0.09),
    "gaussian_blur": (0.042, 0.094, 0.17, 0.32, 0.5),
    "saturate": (0.022, 0.064, 0.18, 0.55, 1.0),
}


def blend(image: np.ndarray, corrupted: np.ndarray, alpha: float) -> np.ndarray:
    """``image + alpha (corrupted - image)``, rounded to uint8 (``alpha=1``: ``corrupted`` itself)."""
    if alpha >= 1.0:
        return corrupted
    out = image.astype(np.float64) + alpha * (corrupted.astype(np.float64) - image)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def corrupt(image: np.ndarray, kind: str, severity: int, rng: np.random.RandomState) -> np.ndarray:
    """``image`` (uint8 ``[H, W, 3]``) with corruption ``kind`` at ``severity`` 1-5; uint8, same shape."""
    if kind not in CORRUPTIONS:
        raise ValueError(f"unknown corruption {kind!r}; valid: {', '.join(KINDS)}")
    if severity not in (1, 2, 3, 4, 5):
        raise ValueError(f"corruption severity must be 1..5, got {severity!r}")
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected a uint8 [H, W, 3] frame, got {image.dtype} {image.shape}")
    return np.asarray(CORRUPTIONS[kind](image, severity, rng)).astype(np.uint8)  # truncates, as imagecorruptions
