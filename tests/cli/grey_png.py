"""Writes a uniform mid-grey 8-bit PNG (a photo without features: fog, a grey card) with the standard library only.
Usage: python3 grey_png.py WIDTH HEIGHT OUT.png"""
import struct
import sys
import zlib

w, h, out = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
raw = b"".join(b"\x00" + b"\x80" * w for _ in range(h))


def chunk(kind, data):
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


with open(out, "wb") as f:
    f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))
