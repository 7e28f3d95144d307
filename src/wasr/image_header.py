"""The width and height of an encoded image, read from its header before any pixel is decoded.

Covers what OpenCV decodes, each format's header read as its decoder reads it: PNG, JPEG, BMP,
TIFF (and BigTIFF), WebP, GIF, PNM/PAM/PFM, Sun raster, JPEG 2000 (JP2 and codestream), Radiance
HDR, AVIF and OpenEXR.  :func:`header_size` returns None for data in none of these formats, and
raises :class:`HeaderError` for a header of one of them that it cannot follow (cut short or
garbled), so that a caller refuses what it cannot size instead of decoding it.
"""

from __future__ import annotations

import re
import struct


def _png(b):
    if b[12:16] == b"IHDR":
        return struct.unpack(">II", b[16:24])
    return None


def _gif(b):
    return struct.unpack("<HH", b[6:10])


def _bmp(b):
    if struct.unpack("<I", b[14:18])[0] == 12:  # OS/2 BITMAPCOREHEADER
        return struct.unpack("<HH", b[18:22])
    width, height = struct.unpack("<ii", b[18:26])
    return abs(width), abs(height)  # a negative height is a top-down bitmap


_JPEG_SOF = {*range(0xC0, 0xD0)} - {0xC4, 0xC8, 0xCC}  # start-of-frame markers (not DHT, JPG, DAC)


def _jpeg(b):
    """The first start-of-frame's size, finding each marker as libjpeg does: bytes other than 0xFF before a
    marker are skipped (a decoder warns and goes on), then fill bytes; 0xFF 0x00 is no marker."""
    b, i = bytes(b), 2
    while True:
        i = b.index(b"\xff", i)
        while b[i] == 0xFF:
            i += 1
        marker, i = b[i], i + 1
        if marker == 0x00 or marker == 0x01 or 0xD0 <= marker <= 0xD8:  # no marker, or one without a length
            continue
        if marker in _JPEG_SOF:
            height, width = struct.unpack(">HH", b[i + 3:i + 7])
            return width, height
        if marker in (0xD9, 0xDA):  # the end, or a scan, before any frame: a decoder gives up too
            return None
        i += struct.unpack(">H", b[i:i + 2])[0]


def _tiff(b):
    order = "<" if b[:2] == b"II" else ">"
    big = struct.unpack(order + "H", b[2:4])[0] == 43
    count_format, entry, value_at = (order + "Q", 20, 12) if big else (order + "H", 12, 8)
    offset = struct.unpack(order + ("Q" if big else "I"), b[8:16] if big else b[4:8])[0]
    size = struct.calcsize(count_format)
    count = struct.unpack(count_format, b[offset:offset + size])[0]
    found = {}
    for start in range(offset + size, offset + size + entry * min(count, 4096), entry):
        tag, kind = struct.unpack(order + "HH", b[start:start + 4])
        if tag in (256, 257):  # ImageWidth, ImageLength: SHORT, LONG or LONG8
            value_format = {3: "H", 4: "I", 16: "Q"}[kind]
            width = struct.calcsize(value_format)
            found[tag] = struct.unpack(order + value_format, b[start + value_at:start + value_at + width])[0]
    return (found[256], found[257]) if len(found) == 2 else None


def _webp(b):
    chunk = b[12:16]
    if chunk == b"VP8X":
        return 1 + int.from_bytes(b[24:27], "little"), 1 + int.from_bytes(b[27:30], "little")
    if chunk == b"VP8L" and b[20] == 0x2F:
        bits = int.from_bytes(b[21:25], "little")
        return (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1
    if chunk == b"VP8 " and b[23:26] == b"\x9d\x01\x2a":
        width, height = struct.unpack("<HH", b[26:30])
        return width & 0x3FFF, height & 0x3FFF
    return None


def _netpbm(b):
    text = bytes(b[:4096]).decode("latin-1")
    if text[:2] == "P7":  # PAM: WIDTH and HEIGHT lines
        found = dict(re.findall(r"^(WIDTH|HEIGHT)\s+(\d+)", text, re.M))
        return (int(found["WIDTH"]), int(found["HEIGHT"])) if len(found) == 2 else None
    tokens = re.sub(r"#[^\n]*", " ", text[2:]).split()  # P1-P6, PF, Pf: width and height follow
    return int(tokens[0]), int(tokens[1])


def _sun_raster(b):
    return struct.unpack(">II", b[4:12])


def _jp2(b):
    at = bytes(b[:4096]).find(b"ihdr")
    if at < 0:
        return None
    height, width = struct.unpack(">II", b[at + 4:at + 12])
    return width, height


def _j2k(b):  # the codestream's SIZ segment: Xsiz, Ysiz, XOsiz, YOsiz
    xsiz, ysiz, xo, yo = struct.unpack(">IIII", b[8:24])
    return xsiz - xo, ysiz - yo


def _radiance(b):
    text = bytes(b[:8192]).decode("latin-1")
    found = re.search(r"\n\n([-+])([XY]) (\d+) ([-+])([XY]) (\d+)", text)
    if not found:
        return None
    first, second = int(found.group(3)), int(found.group(6))
    return (second, first) if found.group(2) == "Y" else (first, second)


def _avif(b):
    head = bytes(b[:65536])
    sizes = [struct.unpack(">II", head[m.end() + 4:m.end() + 12]) for m in re.finditer(b"ispe", head)]
    return max(sizes, key=lambda s: s[0] * s[1]) if sizes else None


def _exr(b):  # the dataWindow attribute (box2i: xMin, yMin, xMax, yMax), in a header of name, type, size, value
    i = 8
    while b[i] != 0:
        name_end = i + bytes(b[i:i + 256]).index(b"\x00")
        type_end = name_end + 1 + bytes(b[name_end + 1:name_end + 257]).index(b"\x00")
        size = struct.unpack("<i", b[type_end + 1:type_end + 5])[0]
        if bytes(b[i:name_end]) == b"dataWindow" and size == 16:
            x0, y0, x1, y1 = struct.unpack("<iiii", b[type_end + 5:type_end + 21])
            return x1 - x0 + 1, y1 - y0 + 1
        i = type_end + 5 + size
    return None


class HeaderError(ValueError):
    """The header of a known image format that states no size that can be read."""


_FORMATS = (  # (name, test of the first bytes, reader)
    ("PNG", lambda b: b[:8] == b"\x89PNG\r\n\x1a\n", _png),
    ("JPEG", lambda b: b[:2] == b"\xff\xd8", _jpeg),  # a decoder skips anything between SOI and a marker
    ("BMP", lambda b: b[:2] == b"BM", _bmp),
    ("TIFF", lambda b: b[:4] in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+"), _tiff),
    ("WebP", lambda b: b[:4] == b"RIFF" and b[8:12] == b"WEBP", _webp),
    ("GIF", lambda b: b[:6] in (b"GIF87a", b"GIF89a"), _gif),
    ("PNM", lambda b: re.match(rb"P[1-7Ff]\s", b) is not None, _netpbm),
    ("Sun raster", lambda b: b[:4] == b"\x59\xa6\x6a\x95", _sun_raster),
    ("JPEG 2000", lambda b: b[:12] == b"\x00\x00\x00\x0cjP  \r\n\x87\n", _jp2),
    ("JPEG 2000 codestream", lambda b: b[:4] == b"\xff\x4f\xff\x51", _j2k),
    ("Radiance HDR", lambda b: b[:2] == b"#?", _radiance),
    ("AVIF", lambda b: b[4:8] == b"ftyp" and b[8:12] in (b"avif", b"avis"), _avif),
    ("OpenEXR", lambda b: b[:4] == b"\x76\x2f\x31\x01", _exr),
)


def header_size(data) -> tuple[int, int] | None:
    """``(width, height)`` that the header of the encoded image ``data`` (bytes or a buffer) states.

    None when the format is none of the module's; a :class:`HeaderError` naming the format when its
    header states no size (cut short, garbled, or a size of 0 or less).
    """
    b = memoryview(data).cast("B")
    head = bytes(b[:16])
    for name, test, reader in _FORMATS:
        if test(head):
            try:
                size = reader(b)
            except (struct.error, IndexError, KeyError, ValueError):  # a header cut short or garbled
                size = None
            if not size or min(int(size[0]), int(size[1])) <= 0:
                raise HeaderError(f"its {name} header states no image size (cut short or garbled)")
            return int(size[0]), int(size[1])
    return None
