#!/usr/bin/env python3
"""Writes the seed corpus of the reader, TF and sparse-image targets (tests/fuzz/corpus/
read_*, tf): small valid files of each format and variant, a few bytes
each; and the file reproducers of issue 14 (tests/fuzz/repro/).
Usage: python3 tests/fuzz/mkseeds.py [CORPUS_DIR [REPRO_DIR]]."""
import base64, gzip, os, struct, sys, zlib

here = os.path.dirname(os.path.abspath(__file__))
out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(here, "corpus")
repro = sys.argv[2] if len(sys.argv) > 2 else os.path.join(here, "repro")

def put(target, name, data):
    d = os.path.join(out, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())

vox8 = bytes(range(1, 25))              # 2 x 3 x 4 u8
# --- .den: 62-byte VolPack header (little-endian variant, version 1)
def den(dims, data, big=False):
    e = ">" if big else "<"
    h = bytes([1, 0]) if not big else bytes([0, 1])
    shorts = [0] * 27
    shorts[24:27] = dims
    body = b"".join(struct.pack(e + "H", s) for s in shorts[:27])
    return h + body + b"\0\0" + struct.pack(e + "I", dims[0] * dims[1] * dims[2]) + data
put("read_den", "le-2x3x4", den((2, 3, 4), vox8))
put("read_den", "be-2x3x4", den((2, 3, 4), vox8, big=True))
put("read_den", "le-2x2x2", den((2, 2, 2), bytes(8)))

# --- NRRD
def nrrd(fields, data):
    return ("NRRD0004\n" + "".join("%s: %s\n" % kv for kv in fields) + "\n").encode() + data
put("read_nrrd", "u8-raw", nrrd([("type", "uint8"), ("dimension", "3"), ("sizes", "2 3 4"), ("encoding", "raw")], vox8))
put("read_nrrd", "u16-big-spacings", nrrd([("type", "ushort"), ("dimension", "3"), ("sizes", "2 2 2"),
    ("endian", "big"), ("spacings", "0.5 1 2"), ("encoding", "raw")], struct.pack(">8H", *range(8))))
put("read_nrrd", "f32-dirs", nrrd([("type", "float"), ("dimension", "3"), ("space", "left-posterior-superior"),
    ("sizes", "2 2 2"), ("space directions", "(1,0,0) (0,2,0) (0,0,3)"), ("endian", "little"),
    ("encoding", "raw"), ("k:=v", "")], struct.pack("<8f", *[i / 7 for i in range(8)])))
put("read_nrrd", "u8-gzip", nrrd([("type", "uchar"), ("dimension", "3"), ("sizes", "2 3 4"), ("encoding", "gzip")],
    gzip.compress(vox8, mtime=0)))
put("read_nrrd", "u8-skips", nrrd([("type", "uint8"), ("dimension", "3"), ("sizes", "2 2 2"), ("encoding", "raw"),
    ("line skip", "1"), ("byte skip", "2")], b"junk\nxx" + bytes(8)))
put("read_nrrd", "detached", nrrd([("type", "uint8"), ("dimension", "3"), ("sizes", "2 2 2"), ("encoding", "raw"),
    ("data file", "in.nrrd")], b""))  # the fuzz file itself
put("read_nrrd", "comment", b"NRRD0001\n# a comment\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n" + bytes(8))

# --- NIfTI-1 (.nii single file, vox_offset 352)
def nii1(dims, dt, bitpix, data, slope=0.0, inter=0.0, qform=0, sform=0, magic=b"n+1\0", big=False):
    e = ">" if big else "<"
    h = bytearray(348)
    struct.pack_into(e + "i", h, 0, 348)
    struct.pack_into(e + "8h", h, 40, 3, dims[0], dims[1], dims[2], 1, 1, 1, 1)
    struct.pack_into(e + "hh", h, 70, dt, bitpix)
    struct.pack_into(e + "8f", h, 76, 1, 1.0, 2.0, 0.5, 1, 1, 1, 1)
    struct.pack_into(e + "f", h, 108, 352.0)
    struct.pack_into(e + "ff", h, 112, slope, inter)
    struct.pack_into(e + "hh", h, 252, qform, sform)
    if qform:
        struct.pack_into(e + "6f", h, 256, 0.0, 0.0, 1.0, 10.0, 20.0, 30.0)
    if sform:
        struct.pack_into(e + "12f", h, 280, 1, 0, 0, 5, 0, 2, 0, 6, 0, 0, 0.5, 7)
    h[344:348] = magic
    return bytes(h) + bytes(4) + data
put("read_nifti", "u8", nii1((2, 3, 4), 2, 8, vox8))
put("read_nifti", "i16-scaled-qform", nii1((2, 2, 2), 4, 16, struct.pack("<8h", *range(-4, 4)), 0.5, 10, qform=1))
put("read_nifti", "f32-sform-big", nii1((2, 2, 2), 16, 32, struct.pack(">8f", *range(8)), sform=2, big=True))
put("read_nifti", "u8-gz", gzip.compress(nii1((2, 3, 4), 2, 8, vox8), mtime=0))
h2 = bytearray(540)
struct.pack_into("<i", h2, 0, 540)
h2[4:12] = b"n+2\0\r\n\x1a\n"
struct.pack_into("<hh", h2, 12, 64, 64)          # datatype f64, bitpix
struct.pack_into("<8q", h2, 16, 3, 2, 2, 2, 1, 1, 1, 1)
struct.pack_into("<8d", h2, 104, 1, 1, 1, 1, 1, 1, 1, 1)
struct.pack_into("<q", h2, 168, 544)
put("read_nifti", "nifti2-f64", bytes(h2) + bytes(4) + struct.pack("<8d", *range(8)))

# --- .vti
def vti(piece, head_attrs="", appended=b""):
    s = ('<?xml version="1.0"?>\n<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian" '
         'header_type="UInt32"%s>\n<ImageData WholeExtent="0 1 0 2 0 3" Origin="1 2 3" Spacing="0.5 1 2" '
         'Direction="0 -1 0 1 0 0 0 0 1">\n<Piece Extent="0 1 0 2 0 3">\n<PointData Scalars="d">\n%s'
         '</PointData>\n</Piece>\n</ImageData>\n' % (head_attrs, piece)).encode()
    if appended:
        s += b'<AppendedData encoding="raw">\n _' + appended + b"\n</AppendedData>\n"
    return s + b"</VTKFile>\n"
put("read_vti", "ascii-u8", vti('<DataArray type="UInt8" Name="d" format="ascii">%s</DataArray>\n'
    % " ".join(str(v) for v in vox8)))
blk = struct.pack("<I", 48) + struct.pack("<24h", *range(24))
put("read_vti", "binary-i16", vti('<DataArray type="Int16" Name="d" format="binary">\n  %s\n</DataArray>\n'
    % base64.b64encode(blk).decode()))
put("read_vti", "appended-f32", vti('<DataArray type="Float32" Name="d" format="appended" offset="0"/>\n',
    appended=struct.pack("<I", 96) + struct.pack("<24f", *[i / 3 for i in range(24)])))
z = zlib.compress(struct.pack("<24h", *range(24)))
zh = struct.pack("<4I", 1, 48, 48, len(z))
put("read_vti", "zlib-i16", vti('<DataArray type="Int16" Name="d" format="binary">\n  %s%s\n</DataArray>\n'
    % (base64.b64encode(zh).decode(), base64.b64encode(z).decode()), ' compressor="vtkZLibDataCompressor"'))

# --- raw: 8 option bytes (dims-2 each, dtype, header bytes u16, flags) + data
put("read_raw", "u8-2x3x4", bytes([0, 1, 2, 1, 0, 0, 0, 0]) + vox8)
put("read_raw", "u16-be-hdr", bytes([0, 0, 0, 2, 4, 0, 1, 1]) + b"HEAD" + struct.pack(">8H", *range(8)))
put("read_raw", "f32", bytes([0, 0, 0, 3, 0, 0, 0, 0]) + struct.pack("<8f", *range(8)))

# --- TF
put("tf", "simple", "range 0 255\nentries 256\npoint 0 0 0 0 0\npoint 255 1 1 1 1\n")
put("tf", "gradient", "# comment\nrange 0 1\ngradient 0.01 0.2\npoint 0 1 0 0 0\npoint 0.5 0 1 0 0.5 # mid\npoint 1 0 0 1 1\n")
put("tf", "defaults", "point 10 0.5 0.5 0.5 0.5\n")
put("tf", "wide", "# wide\nrange -1e300 1e300\npoint -1e300 0 0 0 0\npoint 1e300 1 1 1 1\n")
with open(os.path.join(here, "..", "..", "examples", "insitu", "grayscott.tf")) as f:
    put("tf", "grayscott", f.read())

# --- reproducers (issue 14): each failed (hang, NaN, huge allocation) before its fix
# --- sparse images (spsw_plane_merge_sparse): u8 w-1, u8 h-1, u8 mode | 16*front, encoding
def sparse(w, h, mode, rows, extra=b""):
    body = b""
    for runs in rows:
        body += struct.pack("<I", len(runs))
        for x0, px in runs:
            body += struct.pack("<II", x0, len(px))
            for p in px:
                body += struct.pack("<4f", *p)
    return bytes([w - 1, h - 1, mode]) + body + extra
put("sparse", "empty-4x2", sparse(4, 2, 0, [[], []]))
put("sparse", "runs-8x3", sparse(8, 3, 0, [[(0, [(0.1, 0.2, 0.3, 0.5)]), (3, [(0.5, 0.5, 0.5, 1.0), (0.2, 0, 0, 0.2)])],
                                          [], [(7, [(0, 0, 0.1, 0.1)])]]))
put("sparse", "mip-5x1", sparse(5, 1, 1, [[(1, [(3, 2, 0, 0), (7, 1, 0, 0)])]]))
put("sparse", "avg-front-3x1", sparse(3, 1, 3 | 16, [[(0, [(9, 3, 0, 0), (1, 1, 0, 0), (2, 2, 0, 0)])]]))
put("sparse", "bad-past-row", sparse(4, 1, 0, [[(3, [(1, 1, 1, 1), (1, 1, 1, 1)])]]))
put("sparse", "bad-overlap", sparse(6, 1, 0, [[(0, [(1, 1, 1, 1), (1, 1, 1, 1)]), (1, [(1, 1, 1, 1)])]]))
put("sparse", "bad-trailing", sparse(2, 1, 0, [[]], b"\x00"))
put("sparse", "bad-huge-count", bytes([3, 0, 0]) + struct.pack("<III", 1, 0, 0xFFFFFFFF))

out = repro
# defect 4: TF range of width inf (NaN entries, p[1] of one point read)
put("tf", "range-overflow", "range -1.7e308 1.7e308\npoint 0 1 1 1 1\n")
put("tf", "entries-overflow", "entries 99999999999\npoint 0 1 1 1 1\n")
# defect 5: a line skip that looped forever at EOF
put("read_nrrd", "line-skip-huge", nrrd([("type", "uint8"), ("dimension", "3"), ("sizes", "2 2 2"),
    ("encoding", "raw"), ("line skip", "9223372036854775807")], b"12345678"))
put("read_nrrd", "byte-skip-huge-gzip", nrrd([("type", "uint8"), ("dimension", "3"), ("sizes", "2 2 2"),
    ("encoding", "gzip"), ("byte skip", "9223372036854775807")], gzip.compress(bytes(8), mtime=0)))
# defect 7: headers announcing 4-8 GiB in a few bytes (allocated before the size check)
put("read_nrrd", "short-73-bytes-8GiB", b"NRRD0004\ntype: float\ndimension:   3\nsizes: 1024 1024 2048\nencoding: raw\n\n")
d = bytearray(den((2, 2, 2), b""))
struct.pack_into("<3H", d, 50, 1024, 1024, 4095)
struct.pack_into("<I", d, 58, 1024 * 1024 * 4095)
put("read_den", "short-62-bytes-4GiB", bytes(d))
put("read_nifti", "short-8GiB", nii1((1024, 1024, 2048), 16, 32, b""))
put("read_nrrd", "data-file-dev-zero", nrrd([("type", "float"), ("dimension", "3"), ("sizes", "1024 1024 1024"),
    ("encoding", "raw"), ("data file", "/dev/zero")], b""))

