"""The console's PNG encoder: what Pillow decodes is the array that was encoded."""

from __future__ import annotations

import io

import numpy as np
import pytest

from choicelfd.web._png import encode_png


@pytest.mark.parametrize("shape", [(5, 7), (5, 7, 1), (5, 7, 2), (3, 4, 3), (1, 1, 4), (64, 33, 3)])
def test_pillow_decodes_what_was_encoded(shape: tuple[int, ...]) -> None:
    image = pytest.importorskip("PIL.Image")
    arr = np.random.default_rng(0).integers(0, 256, shape).astype(np.uint8)
    decoded = np.asarray(image.open(io.BytesIO(encode_png(arr))))
    np.testing.assert_array_equal(decoded, arr.reshape(decoded.shape))
    assert decoded.shape[:2] == shape[:2]


def test_signature_and_integer_input() -> None:
    png = encode_png(np.full((2, 3, 3), 200, dtype=np.int64))
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and png.endswith(b"IEND\xaeB`\x82")
    assert png[16:24] == (3).to_bytes(4, "big") + (2).to_bytes(4, "big")  # width, height


@pytest.mark.parametrize(
    ("image", "match"),
    [
        (np.zeros((2, 3, 5), np.uint8), "shape"),
        (np.zeros((0, 3, 3), np.uint8), "shape"),
        (np.zeros(4, np.uint8), "shape"),
        (np.full((2, 2), 256), "8-bit"),
        (np.zeros((2, 2), np.float32), "8-bit"),
    ],
)
def test_bad_images_are_refused(image: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        encode_png(image)
