#!/usr/bin/env python3
"""Writes seeds/font_file/tiny-hinted.ttf: a TrueType font of four glyphs (.notdef, space, a
hinted square and a triangle) with fpgm, prep and cvt programs, a format 12 character map of
the characters the font_file target lays out, and horizontal metrics. Small enough to mutate
whole (about 600 bytes); egui-icons.ttf (egui's own) is the other seed, without hinting."""
import struct
import sys

UPEM = 1000


def simple_glyph(points, instructions=b""):
    xs = [x for x, _ in points]
    ys = [y for _, y in points]
    data = struct.pack(">hhhhh", 1, min(xs), min(ys), max(xs), max(ys))
    data += struct.pack(">H", len(points) - 1)
    data += struct.pack(">H", len(instructions)) + instructions
    data += bytes([1] * len(points))  # on curve, int16 coordinate deltas
    for coords in (xs, ys):
        prev = 0
        for c in coords:
            data += struct.pack(">h", c - prev)
            prev = c
    return data + b"\0" * (-len(data) % 4)


# PUSHB[1] 3; MDAP[round]: round point 3 to the grid.
square = simple_glyph([(100, 0), (100, 700), (600, 700), (600, 0)], b"\xb0\x03\x2f")
triangle = simple_glyph([(50, 0), (350, 700), (650, 0)])
glyphs = [square, b"", square, triangle]
advances = [700, 300, 700, 700]

loca, offset = [], 0
for g in glyphs:
    loca.append(offset)
    offset += len(g)
loca.append(offset)

# Characters of the target's text, mapped to the square (Latin) or the triangle (CJK).
chars = {ord(" "): 1}
for c in "Soft—A":
    chars[ord(c)] = 2
for c in "柔らかい":
    chars[ord(c)] = 3
groups = b"".join(struct.pack(">III", c, c, g) for c, g in sorted(chars.items()))
cmap12 = struct.pack(">HHIII", 12, 0, 16 + len(groups), 0, len(chars)) + groups
cmap = struct.pack(">HHHHI", 0, 1, 3, 10, 12) + cmap12

tables = {
    b"head": struct.pack(
        ">IIIIHHqqhhhhHHhhh", 0x00010000, 0x00010000, 0, 0x5F0F3CF5, 0x000B, UPEM,
        0, 0, 0, 0, 700, 700, 0, 8, 2, 1, 0),
    b"hhea": struct.pack(
        ">IhhhHhhhhhhhhhhhH", 0x00010000, 800, -200, 0, max(advances),
        0, 0, 650, 1, 0, 0, 0, 0, 0, 0, 0, len(glyphs)),
    b"maxp": struct.pack(
        ">IHHHHHHHHHHHHHH", 0x00010000, len(glyphs), 4, 1, 0, 0, 2, 0, 0, 1, 0, 16, 4, 0, 0),
    b"hmtx": b"".join(struct.pack(">Hh", a, 0) for a in advances),
    b"loca": b"".join(struct.pack(">I", o) for o in loca),
    b"glyf": b"".join(glyphs),
    b"cmap": cmap,
    # Function 0 pops its argument; prep calls it with 5.
    b"fpgm": b"\xb0\x00\x2c\x21\x2d",
    b"prep": b"\xb1\x05\x00\x2b",
    b"cvt ": struct.pack(">hh", 0, 100),
}

n = len(tables)
entry_selector = n.bit_length() - 1
search_range = 16 << entry_selector
out = struct.pack(">IHHHH", 0x00010000, n, search_range, entry_selector, n * 16 - search_range)
data_offset = 12 + 16 * n
body = b""
for tag in sorted(tables):
    t = tables[tag]
    padded = t + b"\0" * (-len(t) % 4)
    checksum = sum(struct.unpack(">%dI" % (len(padded) // 4), padded)) & 0xFFFFFFFF
    out += struct.pack(">4sIII", tag, checksum, data_offset + len(body), len(t))
    body += padded
sys.stdout.buffer.write(out + body)
