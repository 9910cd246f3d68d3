#!/usr/bin/env python3
"""make-landscape.py — draws examples/images/landscape.png procedurally.

A 768 x 768 greyscale scene built only from formulas: a sky gradient with
a bright sun and halo, three mountain ridges of layered sines, a lake with
ripples reflecting the sun, a tree silhouette, a zone plate (rings of
rising frequency) in the lower left as a fine-detail test, and a row of
bars of known contrast. Deterministic; needs only Python's standard
library (zlib for the PNG). Run it from anywhere:

    python3 examples/images/make-landscape.py
"""
import math
import os
import struct
import zlib

W = H = 768


def ridge(x, base, amps):
    return base + sum(a * math.sin(f * x + p) for a, f, p in amps)


def scene(x, y):
    u, v = x / W, y / H                    # v = 0 at the top
    # sky: darker at the zenith, bright near the horizon, with a sun and halo
    val = 0.25 + 0.55 * v ** 0.8
    d = math.hypot(u - 0.68, v - 0.22)
    val += 0.5 * math.exp(-(d / 0.12) ** 2) + (0.6 if d < 0.05 else 0.0)
    # three ridges, farther ones lighter (aerial perspective)
    for base, shade, amps in (
        (0.42, 0.55, ((0.03, 9.0, 0.3), (0.015, 23.0, 1.1))),
        (0.50, 0.38, ((0.05, 6.0, 2.0), (0.02, 17.0, 0.2), (0.006, 61.0, 0.0))),
        (0.60, 0.22, ((0.04, 4.0, 1.0), (0.025, 13.0, 2.5), (0.008, 47.0, 0.7))),
    ):
        if v > ridge(u, base, amps):
            val = shade + 0.05 * math.sin(40 * u + 25 * v)   # a little texture
    # lake: reflects the sky, with ripples and the sun's glitter path
    if v > 0.70:
        val = 0.30 + 0.25 * (1.0 - v) + 0.04 * math.sin(160 * v + 6 * math.sin(12 * u))
        val += 0.35 * math.exp(-((u - 0.68) / 0.04) ** 2) * (0.5 + 0.5 * math.sin(220 * v))
    # tree: a trunk and a crown of overlapping discs, dark
    if 0.18 < u < 0.205 and 0.48 < v < 0.74:
        val = 0.05
    for cx, cy, r in ((0.19, 0.44, 0.07), (0.15, 0.49, 0.05), (0.235, 0.50, 0.055), (0.19, 0.37, 0.05)):
        if math.hypot(u - cx, v - cy) < r:
            val = 0.07 + 0.04 * math.sin(300 * u) * math.sin(300 * v)
    # zone plate: rings whose frequency rises outwards (fine detail)
    dz = math.hypot(u - 0.13, v - 0.87)
    if dz < 0.11:
        val = 0.5 + 0.4 * math.cos(2400 * dz * dz)
    # contrast bars along the bottom right
    if 0.92 < v < 0.97 and 0.40 < u < 0.95:
        k = int((u - 0.40) / 0.055)
        val = 0.5 + (0.05 * (k + 1)) * (1 if int(u * 400) % 2 else -1)
    return min(max(val, 0.0), 1.0)


def main():
    rows = []
    for y in range(H):
        row = bytearray([0])                       # filter: none
        for x in range(W):
            lin = scene(x + 0.5, y + 0.5)
            enc = 12.92 * lin if lin <= 0.0031308 else 1.055 * lin ** (1 / 2.4) - 0.055
            row.append(int(round(255 * enc)))
        rows.append(bytes(row))

    def chunk(kind, data):
        c = kind + data
        return struct.pack(">I", len(data)) + c + struct.pack(">I", zlib.crc32(c) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n"
    png += chunk(b"IHDR", struct.pack(">IIBBBBB", W, H, 8, 0, 0, 0, 0))
    png += chunk(b"sRGB", b"\x00")
    png += chunk(b"IDAT", zlib.compress(b"".join(rows), 9))
    png += chunk(b"IEND", b"")
    out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "landscape.png")
    with open(out, "wb") as f:
        f.write(png)


if __name__ == "__main__":
    main()
