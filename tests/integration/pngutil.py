"""A tiny PNG reader (8-bit RGBA / RGB, non-interlaced) for comparing frames."""
import struct
import zlib


def read_png(path):
    """Return (width, height, channels, bytes) of an 8-bit PNG."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("%s: not a PNG" % path)
    pos, idat, ihdr = 8, [], None
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos:pos + 4])
        kind = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + n]
        pos += 12 + n
        if kind == b"IHDR":
            ihdr = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
    w, h, depth, ctype, _, _, interlace = ihdr
    if depth != 8 or interlace != 0 or ctype not in (2, 6):
        raise ValueError("%s: unsupported PNG (depth %d, type %d)" % (path, depth, ctype))
    ch = 4 if ctype == 6 else 3
    raw = zlib.decompress(b"".join(idat))
    stride = w * ch
    out = bytearray(h * stride)
    prev = bytearray(stride)
    p = 0
    for y in range(h):
        ft = raw[p]
        line = bytearray(raw[p + 1:p + 1 + stride])
        p += 1 + stride
        for x in range(stride):
            a = line[x - ch] if x >= ch else 0
            b = prev[x]
            c = prev[x - ch] if x >= ch else 0
            if ft == 1:
                line[x] = (line[x] + a) & 255
            elif ft == 2:
                line[x] = (line[x] + b) & 255
            elif ft == 3:
                line[x] = (line[x] + ((a + b) >> 1)) & 255
            elif ft == 4:
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                pr = a if (pa <= pb and pa <= pc) else (b if pb <= pc else c)
                line[x] = (line[x] + pr) & 255
            elif ft != 0:
                raise ValueError("bad filter %d" % ft)
        out[y * stride:(y + 1) * stride] = line
        prev = line
    return w, h, ch, bytes(out)


def max_diff(path_a, path_b):
    """Largest per-channel difference of two PNGs of equal size."""
    wa, ha, ca, a = read_png(path_a)
    wb, hb, cb, b = read_png(path_b)
    if (wa, ha, ca) != (wb, hb, cb):
        raise ValueError("size differs: %s %s" % ((wa, ha, ca), (wb, hb, cb)))
    return max((abs(x - y) for x, y in zip(a, b)), default=0)


def nonblank(path):
    """Number of pixels that differ from the first pixel (a frame is not empty)."""
    w, h, ch, a = read_png(path)
    first = a[:ch]
    return sum(1 for i in range(0, len(a), ch) if a[i:i + ch] != first)
