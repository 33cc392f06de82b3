#!/usr/bin/env python3
"""Prints the pixel variance of a PNG and exits non-zero if it is blank.

Usage: image_variance.py FILE [MIN_VARIANCE [MIN_RED_FRACTION]]

With MIN_RED_FRACTION, also fails unless at least that fraction of the
pixels is the red of the muscle layer (so a frame of sky and ground alone,
drawn before the animals' pipelines are ready, does not pass).

Decodes 8-bit RGB/RGBA PNGs with the standard library only (zlib), so CI
needs no imaging package.
"""
import struct
import sys
import zlib


def decode(path):
    data = open(path, "rb").read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("not a PNG")
    pos, idat, width, height, ctype = 8, b"", 0, 0, 0
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            width, height, depth, ctype = struct.unpack(">IIBB", body[:10])
            if depth != 8 or ctype not in (2, 6):
                raise ValueError(f"unsupported PNG (depth {depth}, colour type {ctype})")
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    bpp = 4 if ctype == 6 else 3
    raw = zlib.decompress(idat)
    stride = width * bpp
    rows, prev, i = [], bytearray(stride), 0
    for _ in range(height):
        f = raw[i]
        line = bytearray(raw[i + 1:i + 1 + stride])
        i += 1 + stride
        for x in range(stride):
            a = line[x - bpp] if x >= bpp else 0
            b = prev[x]
            c = prev[x - bpp] if x >= bpp else 0
            if f == 1:
                line[x] = (line[x] + a) & 255
            elif f == 2:
                line[x] = (line[x] + b) & 255
            elif f == 3:
                line[x] = (line[x] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                line[x] = (line[x] + pred) & 255
        rows.append(line)
        prev = line
    return width, height, bpp, rows


def main():
    path = sys.argv[1]
    minimum = float(sys.argv[2]) if len(sys.argv) > 2 else 20.0
    min_red = float(sys.argv[3]) if len(sys.argv) > 3 else 0.0
    width, height, bpp, rows = decode(path)
    n, s, s2, red = 0, 0.0, 0.0, 0
    for line in rows[::4]:
        for x in range(0, width * bpp, 4 * bpp):
            r, g, b = line[x], line[x + 1], line[x + 2]
            lum = 0.299 * r + 0.587 * g + 0.114 * b
            red += r > 140 and g < 90 and b < 90
            n += 1
            s += lum
            s2 += lum * lum
    mean = s / n
    variance = s2 / n - mean * mean
    print(
        f"{path}: {width}x{height}, mean luminance {mean:.1f}, variance {variance:.1f}, "
        f"red fraction {red / n:.4f}"
    )
    if variance < minimum:
        print(f"{path}: blank image (variance below {minimum})")
        sys.exit(1)
    if red / n < min_red:
        print(f"{path}: no muscles drawn (red fraction below {min_red})")
        sys.exit(1)


if __name__ == "__main__":
    main()
