#!/usr/bin/env python3
"""make-portrait.py — draws examples/images/portrait.png procedurally.

A 640 x 640 greyscale head-and-shoulders figure built only from formulas:
a lit oval face with soft shading, eyes, brows, nose shadow and mouth, hair
of fine strands, a shirt collar and a vignetted background. Soft gradients
where the ccpd placement can relax, thin features (brows, strands) where
edges matter. Deterministic; Python standard library only:

    python3 examples/images/make-portrait.py
"""
import math
import os
import struct
import zlib

W = H = 640


def smooth(e0, e1, x):
    t = min(max((x - e0) / (e1 - e0), 0.0), 1.0)
    return t * t * (3 - 2 * t)


def scene(x, y):
    u, v = x / W - 0.5, y / H - 0.5           # centre origin, v down
    val = 0.55 - 0.35 * math.hypot(u, v)      # vignetted background
    # shoulders and collar
    if v > 0.28 and abs(u) < 0.45 - 0.6 * max(0.0, 0.36 - v):
        val = 0.18 + 0.05 * math.sin(60 * u)
        if abs(abs(u) - 0.6 * (v - 0.28)) < 0.02:
            val = 0.85                        # collar edges
    # neck
    if abs(u) < 0.07 and 0.15 < v < 0.33:
        val = 0.45 - 1.5 * (v - 0.15) * 0.3
    # face: an ellipse lit from the upper left
    fx, fy = u / 0.21, (v + 0.03) / 0.28
    r = math.hypot(fx, fy)
    if r < 1:
        nz = math.sqrt(max(0.0, 1 - r * r))
        light = 0.35 + 0.55 * max(0.0, -0.45 * fx - 0.35 * fy + 0.8 * nz)
        val = light
        for ex in (-0.08, 0.08):              # eyes: white, iris, pupil
            d = math.hypot((u - ex) / 1.6, v + 0.06)
            if d < 0.022:
                val = 0.85
            if math.hypot(u - ex, v + 0.06) < 0.014:
                val = 0.25
            if math.hypot(u - ex, v + 0.06) < 0.006:
                val = 0.03
            if abs(v + 0.105 + 0.02 * math.cos((u - ex) * 30)) < 0.006 and abs(u - ex) < 0.045:
                val = 0.12                    # brows
        if abs(u - 0.01) < 0.012 and -0.04 < v < 0.05:
            val *= 0.8                        # nose shadow
        if abs(v - 0.13 + 6 * u * u) < 0.007 and abs(u) < 0.06:
            val = 0.2                         # mouth
    # hair: fine strands over the top of the head
    hx, hy = u / 0.24, (v + 0.06) / 0.31
    if math.hypot(hx, hy) < 1 and (v < -0.2 or (abs(u) > 0.18 and v < 0.05)):
        strand = 0.5 + 0.5 * math.sin(180 * math.atan2(v + 0.1, u) + 8 * math.sin(20 * v))
        val = 0.08 + 0.18 * strand * smooth(-0.34, -0.2, v + 0.05 * math.sin(30 * u))
    return min(max(val, 0.0), 1.0)


def main():
    rows = []
    for y in range(H):
        row = bytearray([0])
        for x in range(W):
            lin = scene(x + 0.5, y + 0.5)
            enc = 12.92 * lin if lin <= 0.0031308 else 1.055 * lin ** (1 / 2.4) - 0.055
            row.append(int(round(255 * enc)))
        rows.append(bytes(row))

    def chunk(kind, data):
        c = kind + data
        return struct.pack(">I", len(data)) + c + struct.pack(">I", zlib.crc32(c) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", W, H, 8, 0, 0, 0, 0))
    png += chunk(b"sRGB", b"\x00") + chunk(b"IDAT", zlib.compress(b"".join(rows), 9)) + chunk(b"IEND", b"")
    with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "portrait.png"), "wb") as f:
        f.write(png)


if __name__ == "__main__":
    main()
