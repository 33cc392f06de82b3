#!/usr/bin/env python3
"""Frames recorded headlessly by the menagerie into one looping APNG.

    xvfb-run -a -s "-screen 0 1280x720x24" target/debug/examples/menagerie \
        --only husky --clip Walk --yaw 90 --size 560x315 --fps 30 \
        --frames 200 --record 32 --screenshot /tmp/rec/walk.png
    python3 docs/animate.py /tmp/rec/walk docs/screenshots/husky-walk.png 30

Needs Pillow (`pip install pillow`); only for remaking the README's
animation, never in CI.
"""
import glob
import os
import sys

from PIL import Image


def main() -> int:
    if len(sys.argv) != 4:
        print(__doc__, file=sys.stderr)
        return 2
    prefix, out, fps = sys.argv[1], sys.argv[2], float(sys.argv[3])
    paths = sorted(glob.glob(f"{prefix}_[0-9][0-9][0-9].png"))
    if not paths:
        print(f"animate.py: no frames {prefix}_000.png ...", file=sys.stderr)
        return 1
    frames = [Image.open(p).convert("RGB") for p in paths]
    frames[0].save(
        out + ".tmp.png",
        format="PNG",
        save_all=True,
        append_images=frames[1:],
        duration=round(1000 / fps),
        loop=0,
        optimize=True,
    )
    os.replace(out + ".tmp.png", out)
    size = os.path.getsize(out)
    print(f"{out}: {len(frames)} frames, {size / 1e6:.2f} MB")
    return 0 if size <= 2_000_000 else 1


if __name__ == "__main__":
    sys.exit(main())
