"""Makes the recorded-stream fixtures of armcal-drivers' webcam tests, and their expected decoding by
OpenCV (an independent decoder: libjpeg-turbo for MJPEG, cvtColor's YUYV conversion).

Streams written to crates/armcal-drivers/tests/fixtures/webcam/<name>/ (stream.toml + frameNNNNNN.raw,
as a webcam delivers them; expected/frameNNNNNN.png: OpenCV's RGB decoding), and reference.json there:
per frame, OpenCV's decoding against the source image and against Pillow's (a second decoder), and the
thresholds the Rust test asserts for armcal's decoding against OpenCV's.

  mjpeg         two Pillow JPEGs (quality 85; 4:2:2 as webcams send, then 4:2:0), with their DHT segments
  mjpeg_no_dht  the same frames with every DHT segment removed (what many UVC webcams send)
  yuyv          BT.601 limited-range YUYV 4:2:2 of two images
  yuyv_padded   the same frames with rows padded to 2 * width + 16 bytes (bytes_per_line)

Usage: bash tools/webcam/setup.sh && tools/.venv/bin/python tools/webcam/make_fixtures.py
"""

import io
import json
import pathlib

import cv2
import numpy as np
import PIL
from PIL import Image

ROOT = pathlib.Path(__file__).resolve().parents[2]
OUT = ROOT / "crates/armcal-drivers/tests/fixtures/webcam"
W, H = 160, 120
# Thresholds asserted by the Rust test (armcal's decoding vs OpenCV's), in grey levels.
MJPEG_MEAN_MAX = 1.0
YUYV_MAX = 1


def test_image(seed: int) -> np.ndarray:
    """A camera-like RGB image: smooth gradients, a black/white checker with sharp edges, colour
    patches, mild noise."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:H, 0:W].astype(np.float64)
    img = np.stack(
        [
            60 + 120 * x / W + 20 * np.sin(y / 9.0 + seed),
            40 + 150 * y / H,
            200 - 120 * (x + y) / (W + H),
        ],
        axis=-1,
    )
    checker = ((x // 12 + y // 12) % 2 == 0) & (x > 20 + seed * 8) & (x < 110 + seed * 8) & (y > 30) & (y < 102)
    img[checker] = 235
    img[((x // 12 + y // 12) % 2 == 1) & (x > 20 + seed * 8) & (x < 110 + seed * 8) & (y > 30) & (y < 102)] = 20
    for i, colour in enumerate([(220, 30, 30), (30, 200, 40), (30, 40, 220), (240, 220, 20)]):
        img[6:22, 120 + i * 9 : 128 + i * 9] = colour
    img += rng.normal(0, 2.0, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def jpeg_bytes(rgb: np.ndarray, subsampling: int) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(rgb, "RGB").save(buf, "JPEG", quality=85, subsampling=subsampling, optimize=False)
    return buf.getvalue()


def strip_dht(jpeg: bytes) -> bytes:
    """Removes every DHT (FF C4) segment before the start of scan."""
    out = bytearray(jpeg[:2])
    i = 2
    while jpeg[i + 1] != 0xDA:
        assert jpeg[i] == 0xFF
        length = int.from_bytes(jpeg[i + 2 : i + 4], "big")
        if jpeg[i + 1] != 0xC4:
            out += jpeg[i : i + 2 + length]
        i += 2 + length
    out += jpeg[i:]
    assert b"\xff\xc4" not in bytes(out[: out.index(b"\xff\xda")])
    return bytes(out)


def rgb_to_yuyv(rgb: np.ndarray) -> np.ndarray:
    """BT.601 limited range, chroma of each horizontal pixel pair averaged: H × W × 2 bytes."""
    r, g, b = [rgb[..., i].astype(np.float64) for i in range(3)]
    yy = 16 + (65.481 * r + 128.553 * g + 24.966 * b) / 255
    cb = 128 + (-37.797 * r - 74.203 * g + 112.0 * b) / 255
    cr = 128 + (112.0 * r - 93.786 * g - 18.214 * b) / 255
    cb2 = (cb[:, 0::2] + cb[:, 1::2]) / 2
    cr2 = (cr[:, 0::2] + cr[:, 1::2]) / 2
    out = np.empty((H, W, 2), np.uint8)
    out[..., 0] = np.clip(np.rint(yy), 0, 255)
    out[:, 0::2, 1] = np.clip(np.rint(cb2), 0, 255)
    out[:, 1::2, 1] = np.clip(np.rint(cr2), 0, 255)
    return out


def diff(a: np.ndarray, b: np.ndarray) -> dict:
    d = np.abs(a.astype(np.int32) - b.astype(np.int32))
    return {"mean_abs": round(float(d.mean()), 4), "max_abs": int(d.max())}


def write_stream(name, fmt, frames, expected, source, extra=None, pillow=None):
    d = OUT / name
    (d / "expected").mkdir(parents=True, exist_ok=True)
    meta = f'format = "{fmt}"\nwidth_px = {W}\nheight_px = {H}\n'
    if extra:
        meta += extra
    (d / "stream.toml").write_text(meta)
    entries = []
    for i, (raw, exp) in enumerate(zip(frames, expected)):
        (d / f"frame{i:06d}.raw").write_bytes(raw)
        Image.fromarray(exp, "RGB").save(d / "expected" / f"frame{i:06d}.png")
        e = {"file": f"frame{i:06d}.raw", "bytes": len(raw), "opencv_vs_source": diff(exp, source[i])}
        if pillow is not None:
            e["opencv_vs_pillow"] = diff(exp, pillow[i])
        entries.append(e)
    return {"format": fmt, "frames": entries}


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    sources = [test_image(0), test_image(1)]
    report = {
        "made_with": {"cv2": cv2.__version__, "Pillow": PIL.__version__, "numpy": np.__version__},
        "size_px": [W, H],
        "thresholds": {"mjpeg_mean_abs_max": MJPEG_MEAN_MAX, "yuyv_max_abs_max": YUYV_MAX},
        "streams": {},
    }

    # MJPEG, with and without Huffman tables; 4:2:2 (subsampling=1) and 4:2:0 (subsampling=2).
    jpegs = [jpeg_bytes(sources[0], 1), jpeg_bytes(sources[1], 2)]
    stripped = [strip_dht(j) for j in jpegs]
    for name, frames in [("mjpeg", jpegs), ("mjpeg_no_dht", stripped)]:
        expected, pillow = [], []
        for raw in frames:
            bgr = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)
            assert bgr is not None, f"OpenCV cannot decode a frame of {name}"
            expected.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
            pillow.append(np.asarray(Image.open(io.BytesIO(raw)).convert("RGB")))
        report["streams"][name] = write_stream(name, "mjpeg", frames, expected, sources, pillow=pillow)
        report["streams"][name]["frames"][0]["subsampling"] = "4:2:2"
        report["streams"][name]["frames"][1]["subsampling"] = "4:2:0"

    # YUYV, packed and with padded rows.
    yuyvs = [rgb_to_yuyv(s) for s in sources]
    expected = [cv2.cvtColor(y, cv2.COLOR_YUV2RGB_YUYV) for y in yuyvs]
    report["streams"]["yuyv"] = write_stream("yuyv", "yuyv", [y.tobytes() for y in yuyvs], expected, sources)
    pad = 16
    padded = []
    for y in yuyvs:
        rows = np.zeros((H, 2 * W + pad), np.uint8)
        rows[:, : 2 * W] = y.reshape(H, 2 * W)
        rows[:, 2 * W :] = 0x5A
        padded.append(rows.tobytes())
    report["streams"]["yuyv_padded"] = write_stream(
        "yuyv_padded", "yuyv", padded, expected, sources, extra=f"bytes_per_line = {2 * W + pad}\nfps = 30.0\n"
    )

    (OUT / "reference.json").write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
