"""Makes the README's video strip: evenly spaced frames of one stride of a replay video.

    .venv/bin/python docs/video_strip.py runs/demo/run.mp4 docs/demo_strip.png

The frames are those of the video `gaitsim demo` renders (`replay.render_video`, the model's
``track`` camera, with the time / step / phase overlay); nothing is re-rendered here.
"""

import sys

import numpy as np
from PIL import Image

import replay  # noqa: F401  (points mediapy at imageio-ffmpeg's ffmpeg)

import mediapy  # noqa: E402  (after replay)


def main(video: str, png: str, n: int = 6, span: float = 1.0, width: int = 320) -> None:
    """Writes ``n`` frames spread over the first ``span`` seconds (1 s: two steps of the demo)."""
    frames = mediapy.read_video(video)
    last = min(len(frames) - 1, round(span * frames.metadata.fps))
    picks = [int(i) for i in np.linspace(0, last, n).round()]
    tiles = []
    for i in picks:
        img = Image.fromarray(frames[i])
        tiles.append(img.resize((width, round(img.height * width / img.width)), Image.LANCZOS))
    strip = Image.new("RGB", (sum(t.width for t in tiles) + 4 * (n - 1), tiles[0].height), "white")
    x = 0
    for t in tiles:
        strip.paste(t, (x, 0))
        x += t.width + 4
    strip.save(png, optimize=True)
    print(f"{png}: frames {picks} of {len(frames)} at {frames.metadata.fps:g} fps")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
