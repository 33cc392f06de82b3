#!/usr/bin/env python3
"""Compares two PNG captures of the same scene; exits non-zero when they
differ by more than MAX_MEAN (mean absolute difference per channel, 0-255,
below the top TOP rows, which hold the frame-rate text), or when fewer than
MIN_WARM of A's pixels there are warm (red well above green and blue: a
cat's fur; so two captures taken before the animal is drawn do not pass).

Usage: image_diff.py A.png B.png MAX_MEAN [MIN_WARM [TOP]]
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from image_variance import decode  # noqa: E402


def main():
    a, b, limit = sys.argv[1], sys.argv[2], float(sys.argv[3])
    min_warm = float(sys.argv[4]) if len(sys.argv) > 4 else 0.0
    top = int(sys.argv[5]) if len(sys.argv) > 5 else 80
    wa, ha, ba, ra = decode(a)
    wb, hb, bb, rb = decode(b)
    if (wa, ha) != (wb, hb):
        sys.exit(f"{a} is {wa}x{ha}, {b} is {wb}x{hb}")
    total, n, worst, warm = 0, 0, 0, 0
    for la, lb in zip(ra[top:], rb[top:]):
        for x in range(wa):
            r, g, bl = la[x * ba], la[x * ba + 1], la[x * ba + 2]
            warm += r > g + 30 and r > bl + 60
            for c in range(3):
                d = abs(la[x * ba + c] - lb[x * bb + c])
                total += d
                worst = max(worst, d)
                n += 1
    mean = total / n
    warm /= n / 3
    print(f"{a} vs {b}: mean difference {mean:.3f}, largest {worst}; warm pixels {warm:.4f}")
    if mean > limit:
        sys.exit(f"the captures differ (mean {mean:.3f} above {limit})")
    if warm < min_warm:
        sys.exit(f"{a}: no animal drawn (warm pixels {warm:.4f} below {min_warm})")


if __name__ == "__main__":
    main()
