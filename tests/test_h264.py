"""`replay.h264.H264Writer`: the same file as mediapy's writer, byte for byte, and its errors."""

import subprocess
import sys

import numpy as np
import pytest

import replay  # noqa: F401  (points mediapy at imageio-ffmpeg's ffmpeg)
from replay.h264 import H264Writer


def _frames(n=12, shape=(48, 64)):
    """Moving colour ramps: frames that differ from each other and within themselves."""
    h, w = shape
    y, x = np.mgrid[0:h, 0:w]
    return [
        np.stack([x * 3 + 2 * k, y * 4 + k, np.full_like(x, 128)], axis=-1).astype(np.uint8)
        for k in range(n)
    ]


@pytest.mark.parametrize(
    "fps, qp, args",
    [(30, 16, ["-preset", "ultrafast", "-threads", "1"]), (12.5, 26, ["-preset", "superfast"])],
)
def test_the_file_is_mediapys_byte_for_byte(tmp_path, fps, qp, args):
    import mediapy

    frames = _frames()
    ours, theirs = tmp_path / "ours.mp4", tmp_path / "theirs.mp4"
    with H264Writer(ours, (48, 64), fps=fps, qp=qp, ffmpeg_args=args) as w:
        for f in frames:
            w.add_image(f)
    with mediapy.VideoWriter(theirs, shape=(48, 64), fps=fps, qp=qp, ffmpeg_args=args) as w:
        for f in frames:
            w.add_image(f)
    assert ours.read_bytes() == theirs.read_bytes()
    back = mediapy.read_video(ours)
    assert back.shape == (12, 48, 64, 3)
    # the lossy codec stays near the frames (qp 16: within a few levels on smooth ramps)
    if qp == 16:
        assert np.abs(back.astype(int) - np.array(frames, dtype=int)).mean() < 3.0


def test_the_video_module_does_not_import_mediapy():
    code = "import replay.video, sys; print('mediapy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_bad_frames_and_sizes_are_errors(tmp_path):
    with pytest.raises(ValueError, match="even"):
        H264Writer(tmp_path / "a.mp4", (47, 64), fps=30, qp=16)
    with pytest.raises(ValueError, match="fps"):
        H264Writer(tmp_path / "a.mp4", (48, 64), fps=0, qp=16)
    with pytest.raises(ValueError, match=r"uint8 \(48, 64, 3\), got uint8 \(48, 62, 3\)"):
        with H264Writer(tmp_path / "a.mp4", (48, 64), fps=30, qp=16) as w:
            w.add_image(np.zeros((48, 62, 3), np.uint8))
    with pytest.raises(ValueError, match="float64"):
        with H264Writer(tmp_path / "b.mp4", (48, 64), fps=30, qp=16) as w:
            w.add_image(np.zeros((48, 64, 3)))


def test_a_failing_ffmpeg_names_the_file_and_its_error(tmp_path):
    path = tmp_path / "missing" / "a.mp4"  # ffmpeg cannot open it
    with pytest.raises(RuntimeError, match=r"Error writing '.*a\.mp4': .+"):
        with H264Writer(path, (48, 64), fps=30, qp=16) as w:
            for f in _frames(60):
                w.add_image(f)
    assert not path.exists()
