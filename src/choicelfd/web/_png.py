"""A PNG encoder for the console's frames, in the standard library (``zlib`` and ``struct``).

An environment's ``render()`` gives an ``(height, width, 3)`` array of ``uint8``; the page shows
it as a PNG. Pillow would do this too, but it is not a dependency of the ``web`` extra (it comes
only with matplotlib, in another extra), and the ``rgb_array`` case needs none of what it offers:
a truecolour PNG is a header, the rows deflated with filter 0, and an end chunk, each chunk with
its CRC-32 (PNG specification, sections 5 and 11). At deflate level 6 a 288 x 288 MiniGrid frame
takes a few milliseconds.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["encode_png"]

_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: PNG colour type by the number of channels: grey, grey + alpha, RGB, RGBA.
_COLOUR_TYPE = {1: 0, 2: 4, 3: 2, 4: 6}


def _chunk(kind: bytes, data: bytes) -> bytes:
    crc = zlib.crc32(data, zlib.crc32(kind)) & 0xFFFFFFFF
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)


def encode_png(image: ArrayLike, *, level: int = 6) -> bytes:
    """Encode an 8-bit image as PNG bytes.

    Parameters
    ----------
    image : array-like of uint8
        ``(height, width)`` grey, or ``(height, width, channels)`` with 1 to 4 channels (grey,
        grey and alpha, RGB, RGBA).
    level : int, default 6
        ``zlib`` compression level, 0 to 9.

    Returns
    -------
    bytes
    """
    arr = np.asarray(image)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if arr.ndim != 3 or arr.shape[2] not in _COLOUR_TYPE or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(
            "image must have shape (height, width) or (height, width, 1 to 4 channels); got "
            f"shape {arr.shape}"
        )
    if arr.dtype != np.uint8:
        if arr.dtype.kind not in "iu" or (arr.size and (arr.min() < 0 or arr.max() > 255)):
            raise ValueError(f"image must hold 8-bit values (uint8, 0 to 255); got {arr.dtype}")
        arr = arr.astype(np.uint8)
    height, width, channels = arr.shape
    header = struct.pack(">IIBBBBB", width, height, 8, _COLOUR_TYPE[channels], 0, 0, 0)
    rows = np.empty((height, 1 + width * channels), dtype=np.uint8)
    rows[:, 0] = 0  # filter type 0 (none) before every row
    rows[:, 1:] = np.ascontiguousarray(arr).reshape(height, width * channels)
    return b"".join(
        (
            _SIGNATURE,
            _chunk(b"IHDR", header),
            _chunk(b"IDAT", zlib.compress(rows.tobytes(), level)),
            _chunk(b"IEND", b""),
        )
    )
