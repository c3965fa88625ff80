"""Camera messages to RGB frames: decoding (OpenCV for compressed ones) and resizing."""

from __future__ import annotations

import numpy as np

from multipred._optional import require
from multipred.data.bags.errors import BagError

RAW_ENCODINGS = ("rgb8", "bgr8", "mono8")


def _cv2():
    return require("cv2", "decoding compressed camera frames")


def decode_image(msg, topic: str) -> np.ndarray:
    """An ``Image`` or ``CompressedImage`` message as an (h, w, 3) uint8 RGB array.

    Raw images must be ``rgb8``, ``bgr8`` or ``mono8``; compressed ones are decoded by OpenCV
    (JPEG, PNG, ...).
    """
    if hasattr(msg, "encoding"):
        enc = str(msg.encoding).lower()
        if enc not in RAW_ENCODINGS:
            raise BagError(f"topic {topic}: image encoding {msg.encoding!r} is not supported "
                           f"(expected one of {', '.join(RAW_ENCODINGS)})")
        h, w, step = int(msg.height), int(msg.width), int(msg.step)
        ch = 1 if enc == "mono8" else 3
        data = np.asarray(msg.data, dtype=np.uint8)
        if h < 1 or w < 1 or step < w * ch or data.size < h * step:
            raise BagError(f"topic {topic}: image of {h} x {w} ({enc}, step {step}) needs "
                           f"{h * step} bytes, got {data.size}")
        img = data[:h * step].reshape(h, step)[:, :w * ch].reshape(h, w, ch)
        if enc == "mono8":
            return np.repeat(img, 3, axis=2)
        return np.ascontiguousarray(img[..., ::-1] if enc == "bgr8" else img)
    cv2 = _cv2()
    buf = np.asarray(msg.data, dtype=np.uint8)
    img = cv2.imdecode(buf, cv2.IMREAD_COLOR) if buf.size else None
    if img is None:
        raise BagError(f"topic {topic}: cannot decode a compressed image (format "
                       f"{getattr(msg, 'format', '?')!r}, {buf.size} bytes)")
    return np.ascontiguousarray(img[..., ::-1])


def resize(img: np.ndarray, height: int, width: int) -> np.ndarray:
    """``img`` resized to (height, width, 3) with area averaging (unchanged if already so)."""
    if img.shape[:2] == (height, width):
        return img
    cv2 = _cv2()
    return cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)


def encode_image(img: np.ndarray, fmt: str) -> bytes:
    """An RGB frame as ``"jpeg"`` or ``"png"`` bytes (what a CompressedImage carries)."""
    cv2 = _cv2()
    ok, buf = cv2.imencode(".jpg" if fmt == "jpeg" else ".png",
                           np.ascontiguousarray(img[..., ::-1]))
    if not ok:
        raise ValueError(f"image_format {fmt!r}: OpenCV could not encode a frame of {img.shape}")
    return buf.tobytes()
