"""Volumes: :class:`Volume` (``spsw_volume_t``, a numpy array wrapped in
place or the library's own memory), :func:`read_volume` (the file readers)
and :func:`synthetic` (the core's procedural volumes)."""

import ctypes
from ctypes import byref, c_double, c_int

import numpy as np

from . import _lib
from ._args import _arr3, _float_n, _int3, _posint
from ._handle import _Handle
from ._lib import core


# numpy dtype (native byte order) -> spsw_dtype_t: every native dtype goes in without a copy
_DTYPES = {
    np.dtype(np.uint8): _lib.SPSW_U8,
    np.dtype(np.int8): _lib.SPSW_I8,
    np.dtype(np.uint16): _lib.SPSW_U16,
    np.dtype(np.int16): _lib.SPSW_I16,
    np.dtype(np.uint32): _lib.SPSW_U32,
    np.dtype(np.int32): _lib.SPSW_I32,
    np.dtype(np.float32): _lib.SPSW_F32,
    np.dtype(np.float64): _lib.SPSW_F64,
}
_NP_DTYPE = {v: k for k, v in _DTYPES.items()}
_DTYPE_NAMES = {"u8": _lib.SPSW_U8, "uint8": _lib.SPSW_U8, "i8": _lib.SPSW_I8, "int8": _lib.SPSW_I8,
                "u16": _lib.SPSW_U16, "uint16": _lib.SPSW_U16, "i16": _lib.SPSW_I16,
                "int16": _lib.SPSW_I16, "u32": _lib.SPSW_U32, "uint32": _lib.SPSW_U32,
                "i32": _lib.SPSW_I32, "int32": _lib.SPSW_I32, "f32": _lib.SPSW_F32,
                "float32": _lib.SPSW_F32, "f64": _lib.SPSW_F64, "float64": _lib.SPSW_F64,
                "double": _lib.SPSW_F64}
#: the supported numpy dtypes, named in TypeErrors
_SUPPORTED = "uint8, int8, uint16, int16, uint32, int32, float32 or float64"


class _ArrayView:
    """Exposes C-owned voxels to numpy and keeps their owner alive."""

    def __init__(self, owner, iface):
        self._owner = owner
        self.__array_interface__ = iface


def _finite_range(fn, name, *args):
    """(lo, hi) from the C function ``fn(*args, &lo, &hi)`` (named ``name``)
    that reports a range of a volume's finite values; its SPSW_ERANGE as an
    :class:`spsw.Error` that says the volume has no finite value."""
    lo, hi = c_double(), c_double()
    try:
        fn(*args, byref(lo), byref(hi))
    except _lib.Error as e:
        if e.name != "SPSW_ERANGE":
            raise
        raise _lib.Error(e.code, "the volume has no finite value (every voxel is NaN or "
                         "+-inf)", name) from None
    return lo.value, hi.value


class Volume(_Handle):
    """A scalar volume for rendering (``spsw_volume_t``).

    ``Volume(array, spacing=None)`` wraps a numpy array of dtype uint8,
    int8, uint16, int16, uint32, int32, float32 or float64 (host byte order;
    float64 -- numpy's default -- is rendered in place too, each voxel
    rounded to float32 when the renderer loads it) shaped (nz, ny, nx), i.e. indexed
    ``array[z, y, x]``.  The array's byte strides, in any order and of any
    sign, are passed to the C core as they are: a strided view (a slice, a
    transposed or Fortran-ordered array, a block with a halo) is rendered in
    place without a copy.  The volume keeps a reference to the array; when
    the array's contents change, the next render sees them: renderers keep
    preprocessed forms of a volume (see :meth:`touch`), so a volume that
    wraps an array starts a new data generation before each render unless
    it is marked ``static`` (then call :meth:`touch` after writing into the
    array yourself, and repeated renders reuse the preprocessing).  Only arrays the
    core cannot address in place -- broadcast (zero) strides or misaligned
    data -- are copied, explicitly (``copied`` is then True).  With
    ``copy=True`` the core copies the voxels into its own memory.

    ``spacing`` is the world size of a voxel (x, y, z), default 1.  For a
    simulation rank's block inside a larger domain, give ``offset`` (global
    index (x, y, z) of ``array[0, 0, 0]``) and ``domain`` (global size
    (x, y, z)).

    Orientation: ``axes`` (3x3: ``axes[i]`` is the RAS+ unit direction of
    array axis i = x, y, z) and ``origin`` (the world position of voxel
    (0, 0, 0)) are what the anatomical named views (:meth:`Camera.view`)
    use; None means unknown.  :meth:`from_nifti` and :func:`read_volume`
    of a NIfTI file set them from the file (sform, else qform, else
    pixdim's identity); :meth:`from_vti` sets ``origin`` (VTK's frame is
    not RAS, so ``axes`` stays None and ``file_info["axes"]`` has VTK's
    Direction).  The voxels stay in index space: nothing is reoriented.
    """

    _destroy = core.spsw_volume_destroy
    #: what the reader found in the file (a dict; see read_volume), None otherwise
    file_info = None
    #: RAS+ direction of each array axis (3 tuples of 3), None when unknown
    axes = None
    #: world position of voxel (0, 0, 0), None when unknown
    origin = None

    def __init__(self, array, spacing=None, *, offset=None, domain=None, copy=False, axes=None,
                 origin=None):
        if axes is not None:
            axes = _axes(axes)
        if origin is not None:
            origin = tuple(_float_n(origin, 3, "origin"))
        desc, arr, copied = self._describe(array, spacing, offset, domain, bool(copy))
        ptr = _lib.VolumeP()
        core.spsw_volume_create(byref(ptr), byref(desc), None)
        self._ptr = ptr
        self._array = None if copy else arr
        self.copied = copied
        self._layout = (arr.shape, arr.strides, arr.dtype)
        # a copy (ours or the core's) cannot change behind the core's back
        self.static = bool(copy) or copied
        self.axes = axes
        self.origin = origin

    @staticmethod
    def _check_array(array):
        if not isinstance(array, np.ndarray):
            raise TypeError("spsw.Volume needs a numpy array (%s, shaped (nz, ny, nx)), got %s"
                            % (_SUPPORTED, type(array).__name__))
        dt = array.dtype
        if dt.newbyteorder("=") in _DTYPES and not dt.isnative:
            raise TypeError("spsw.Volume: array has non-native byte order (%s); convert it with "
                            "array.astype(array.dtype.newbyteorder('='))" % dt.str)
        if dt not in _DTYPES:
            raise TypeError("spsw.Volume: unsupported dtype %s; use %s "
                            "(e.g. array.astype(numpy.float32))" % (dt, _SUPPORTED))
        if array.ndim != 3:
            raise ValueError("spsw.Volume: array must be 3-D, shaped (nz, ny, nx); got shape %r"
                             % (array.shape,))
        if min(array.shape) < 1:
            raise ValueError("spsw.Volume: array has an empty axis, shape %r" % (array.shape,))
        if not array.flags.aligned or 0 in array.strides:
            return np.ascontiguousarray(array), True
        return array, False

    @classmethod
    def _describe(cls, array, spacing, offset, domain, copy):
        arr, copied = cls._check_array(array)
        nz, ny, nx = arr.shape
        dims = (nx, ny, nz)
        off = (0, 0, 0) if offset is None else _int3(offset, "offset", 0)
        dom = dims if domain is None else _int3(domain, "domain", 1)
        if min(dom) < 2:
            raise ValueError("spsw.Volume: the domain must be >= 2 voxels on every axis, got "
                             "(x, y, z) = %r (array shape %r)" % (dom, arr.shape))
        if any(o + d > D for o, d, D in zip(off, dims, dom)):
            raise ValueError("spsw.Volume: the array (dims %r at offset %r) does not fit in the "
                             "domain %r" % (dims, off, dom))
        sp = (1.0, 1.0, 1.0) if spacing is None else _float_n(spacing, 3, "spacing", True)
        desc = _lib.VolumeDesc()
        desc.dtype = _DTYPES[arr.dtype]
        desc.dims[:] = dims
        sz, sy, sx = arr.strides
        desc.strides[:] = (sx, sy, sz)
        desc.data = arr.ctypes.data
        desc.offset[:] = off
        desc.domain[:] = dom
        desc.spacing[:] = sp
        desc.copy = 1 if copy else 0
        return desc, arr, copied

    @classmethod
    def _from_ptr(cls, ptr):
        self = cls.__new__(cls)
        self._ptr = ptr
        self._array = None
        self.copied = False
        self._layout = None
        self.static = True  # the library's own memory, read-only from Python
        return self

    @classmethod
    def synthetic(cls, name, n=0):
        """A procedural volume of the core: "marschner-lobb" (float32),
        "sphere" or "blobs" (uint8), n voxels per side (0 = default)."""
        if not isinstance(name, str):
            raise TypeError("synthetic volume name must be a str, got %r" % (name,))
        n = _posint(n, "n", 0)
        ptr = _lib.VolumeP()
        core.spsw_volume_synthetic(byref(ptr), name.encode(), n, None)
        return cls._from_ptr(ptr)

    @classmethod
    def from_nifti(cls, image, max_bytes=0):
        """A volume from a NIfTI-1/-2 (or Analyze) file -- a path to .nii,
        .nii.gz, .hdr/.img -- read by the core (:func:`read_volume`), or from
        a nibabel image (``nibabel.load(...)``, a ``Nifti1Image`` or
        ``Nifti2Image``), whose voxels are then wrapped without a copy where
        numpy allows (nibabel's ``[x, y, z]`` array is the transposed view
        spsw wants; scaled data becomes float, as nibabel computes it;
        4-D images give their first volume).  Either way the volume keeps
        the orientation: ``axes`` (RAS+ direction of each array axis, from
        the sform, else the qform, else -- neither code set -- the identity
        as the core's reader has it, not nibabel's x-flipped fallback),
        ``origin``, and ``spacing`` from the voxel sizes, so
        :meth:`Camera.view` names work."""
        if isinstance(image, (str, bytes)) or hasattr(image, "__fspath__"):
            vol = read_volume(image, max_bytes=max_bytes)
            if vol.file_info["format"] not in ("nifti-1", "nifti-2", "analyze"):
                fmt = vol.file_info["format"]
                vol.close()
                raise ValueError("from_nifti: %s is not a NIfTI or Analyze file (read as %s); use "
                                 "spsw.read_volume" % (image, fmt))
            return vol
        if not hasattr(image, "affine") or not hasattr(image, "dataobj"):
            raise TypeError("from_nifti needs a path or a nibabel image (with .affine and "
                            ".dataobj), got %s" % type(image).__name__)
        data = np.asanyarray(image.dataobj)
        while data.ndim > 3:
            data = data[..., 0]
        if data.ndim != 3:
            raise ValueError("from_nifti: the image has %d dimensions, need 3" % data.ndim)
        data = np.asarray(data)
        if data.dtype not in _DTYPES:
            native = data.dtype.newbyteorder("=")
            data = data.astype(native if native in _DTYPES else np.float32)
        aff = np.asarray(image.affine, dtype=np.float64)
        hdr = getattr(image, "header", None)
        try:
            coded = int(hdr["sform_code"]) > 0 or int(hdr["qform_code"]) > 0
        except (TypeError, KeyError, ValueError):
            coded = True
        if not coded:
            # neither qform nor sform: NIfTI's method 1, the identity scaled by
            # pixdim (what the core's reader does; nibabel's affine would flip x)
            zooms = [abs(float(z)) for z in hdr.get_zooms()[:3]]
            aff = np.diag([z if z > 0 and np.isfinite(z) else 1.0 for z in zooms] + [1.0])
        cols = aff[:3, :3]
        sp = np.linalg.norm(cols, axis=0)
        sp = np.where(sp > 0, sp, 1.0)
        axes = tuple(tuple(float(v) for v in cols[:, i] / sp[i]) for i in range(3))
        vol = cls(data.T, spacing=tuple(float(v) for v in sp), axes=axes,
                  origin=tuple(float(v) for v in aff[:3, 3]))
        vol.static = True   # nibabel's array is ours to read, not a simulation's to change
        return vol

    @classmethod
    def from_vti(cls, path, array=None, max_bytes=0):
        """A volume from a VTK XML ImageData file (:func:`read_volume`):
        ``array`` names the point-data array.  ``origin`` and the spacing
        come from the file; VTK's Direction is in ``file_info["axes"]``
        (its world frame is not RAS, so ``axes`` stays None and only the
        +x..-z views apply)."""
        vol = read_volume(path, array=array, max_bytes=max_bytes)
        if vol.file_info["format"] != "vti":
            fmt = vol.file_info["format"]
            vol.close()
            raise ValueError("from_vti: %s is not a .vti file (read as %s)" % (path, fmt))
        return vol

    def desc(self):
        """The C description (``spsw_volume_desc_t``)."""
        d = _lib.out_struct(_lib.VolumeDesc)
        core.spsw_volume_get_desc(self._handle(), byref(d))
        return d

    def _domain_and_spacing(self):
        """(domain, spacing): what a camera or a partition of this volume uses."""
        d = self.desc()
        return tuple(d.domain), tuple(d.spacing)

    @property
    def dims(self):
        """Voxels of the array, (x, y, z)."""
        return tuple(self.desc().dims)

    @property
    def shape(self):
        """numpy shape of the array, (nz, ny, nx)."""
        return tuple(reversed(self.desc().dims))

    @property
    def domain(self):
        """Size of the global domain, (x, y, z)."""
        return tuple(self.desc().domain)

    @property
    def offset(self):
        """Global index (x, y, z) of the array's voxel (0, 0, 0)."""
        return tuple(self.desc().offset)

    @property
    def spacing(self):
        """World size of a voxel, (x, y, z)."""
        return tuple(self.desc().spacing)

    @property
    def dtype(self):
        return _NP_DTYPE[self.desc().dtype]

    @property
    def array(self):
        """The voxels as a numpy array (nz, ny, nx): the wrapped array itself,
        or a read-only view of the library's memory (valid while this object
        lives; the view keeps it alive)."""
        if self._array is not None:
            return self._array
        d = self.desc()
        dt = _NP_DTYPE[d.dtype]
        st = list(d.strides)
        if st == [0, 0, 0]:
            st = [dt.itemsize, dt.itemsize * d.dims[0], dt.itemsize * d.dims[0] * d.dims[1]]
        iface = {"version": 3, "shape": tuple(reversed(d.dims)), "typestr": dt.str,
                 "data": (d.data, True), "strides": tuple(reversed(st))}
        return np.asarray(_ArrayView(self, iface))

    def touch(self):
        """Say that the array's contents changed in place
        (``spsw_volume_touch``): renderers drop what they preprocessed for
        the old contents.  Needed only for a ``static`` volume."""
        core.spsw_volume_touch(self._handle())

    @property
    def generation(self):
        """The data generation (``spsw_volume_generation``): new after
        :meth:`touch`, :meth:`set_data`, and -- for a non-static wrapped
        array -- before every render."""
        return core.spsw_volume_generation(self._handle())

    def _before_render(self):
        if not getattr(self, "static", True):
            core.spsw_volume_touch(self._handle())

    def minmax(self):
        """(min, max) of the finite scalars (scans the array, in double; NaN
        and +-inf are skipped).  Raises :class:`spsw.Error` (SPSW_ERANGE,
        "the volume has no finite value") when there is none."""
        return _finite_range(core.spsw_volume_minmax, "spsw_volume_minmax", self._handle())

    def set_data(self, array):
        """Point a wrapped volume at a new array of exactly the same shape,
        strides and dtype (in situ: the next time step), without a copy."""
        if self._layout is None or self._array is None:
            raise ValueError("set_data needs a volume that wraps a numpy array without copy")
        arr, copied = self._check_array(array)
        if arr.dtype != self._layout[2]:
            raise TypeError("set_data needs dtype %s like the volume's, got %s"
                            % (self._layout[2], arr.dtype))
        if copied or (arr.shape, arr.strides, arr.dtype) != self._layout:
            raise ValueError("set_data needs an array of the same layout: shape %r strides %r "
                             "dtype %s, got %r %r %s" % (self._layout + (array.shape,
                                                         array.strides, array.dtype)))
        core.spsw_volume_set_data(self._handle(), ctypes.c_void_p(arr.ctypes.data))
        self._array = arr

    def copy_region(self, lo, hi):
        """Copy the global region [lo, hi) (x, y, z) into a new packed array
        shaped (nz, ny, nx)."""
        lo = _int3(lo, "lo")
        hi = _int3(hi, "hi")
        if any(h <= l for l, h in zip(lo, hi)):
            raise ValueError("empty region lo=%r hi=%r" % (lo, hi))
        out = np.empty((hi[2] - lo[2], hi[1] - lo[1], hi[0] - lo[0]), dtype=self.dtype)
        core.spsw_volume_copy_region(self._handle(), _arr3(c_int, lo), _arr3(c_int, hi),
                                     ctypes.c_void_p(out.ctypes.data), out.nbytes)
        return out

    def __repr__(self):
        if self.closed:
            return "<spsw.Volume closed>"
        return "<spsw.Volume dims(x,y,z)=%r dtype=%s spacing=%r>" % (self.dims, self.dtype,
                                                                     self.spacing)


def read_volume(path, dims=None, dtype=None, header_bytes=0, big_endian=False, spacing=None,
                array=None, max_bytes=0, region=None):
    """Read a volume file, chosen by extension: .den (VolPack), .nrrd/.nhdr,
    .nii/.nii.gz/.hdr/.img (NIfTI-1, NIfTI-2, Analyze), .vti (VTK XML
    ImageData); anything else is raw (then ``dims`` (x, y, z) and ``dtype``
    ("u8", "i8", "u16", "i16", "u32", "i32", "f32", "f64", their long names,
    or a numpy dtype) are required).

    ``array`` names the .vti point-data array (default: the active Scalars,
    else the first); ``max_bytes`` (0 = none) caps the bytes of the volume.
    The file's type is kept when it is a native dtype (uint8, int8,
    uint16, int16, uint32, int32, float32, float64): the volume's array
    then has that numpy dtype.  NIfTI data with scl_slope/scl_inter
    becomes float32 with the scaling applied (in double, rounded once);
    64-bit integers become float32.

    The returned :class:`Volume` carries ``axes`` and ``origin`` for a
    NIfTI file (see :class:`Volume`; ``origin`` also for .vti) and
    ``file_info``, a dict of what the reader found: format, file_type, dtype, dims, spacing, scl_slope,
    scl_inter, scaled, qform_code, sform_code, orient_source, origin, axes
    (unit world direction of each array axis, RAS+ for NIfTI), axcodes
    ("LPS"...), extra_volumes, whole_extent, extent, array.

    ``region`` (a :class:`Box` or a pair ``(lo, hi)`` of global (x, y, z)
    voxel indices, half-open) reads only that box of the file: the volume's
    ``dims`` are the box's size, its ``offset`` the box's ``lo`` and its
    ``domain`` the file's dims (raw, .den, NRRD raw and gzip, NIfTI, .vti of
    one piece of raw appended data; gzip data is inflated up to the box's
    last byte);
    ``max_bytes`` then caps the box's bytes.  See docs/FORMATS.md.
    """
    opts = _lib.ReadOpts()
    if dims is not None:
        opts.dims[:] = _int3(dims, "dims", 1)
    if dtype is not None:
        if isinstance(dtype, str) and dtype in _DTYPE_NAMES:
            opts.dtype = _DTYPE_NAMES[dtype]
        else:
            try:
                dt = np.dtype(dtype)
            except TypeError:
                raise TypeError("dtype must be one of %s or a numpy dtype, got %r"
                                % (", ".join(sorted(_DTYPE_NAMES)), dtype))
            if dt not in _DTYPES:
                raise TypeError("unsupported dtype %s; use %s" % (dt, _SUPPORTED))
            opts.dtype = _DTYPES[dt]
    opts.header_bytes = _posint(header_bytes, "header_bytes", 0)
    opts.big_endian = 1 if big_endian else 0
    if spacing is not None:
        opts.spacing[:] = _float_n(spacing, 3, "spacing", True)
    opts.max_bytes = _posint(max_bytes, "max_bytes", 0)
    name = None
    if array is not None:
        if not isinstance(array, str):
            raise TypeError("array must be a str, got %r" % (array,))
        name = array.encode("utf-8")
        opts.array = name              # kept alive by `name` for the call
    info = _lib.ReadInfo()
    ptr = _lib.VolumeP()
    err = _lib.errbuf()
    if region is not None:
        if hasattr(region, "lo") and hasattr(region, "hi"):   # a Box (not imported: a layer above)
            lo, hi = region.lo, region.hi
        else:
            try:
                lo, hi = region
            except (TypeError, ValueError):
                raise TypeError("region must be a Box or a pair (lo, hi), got %r" % (region,))
        box = _lib.BoxStruct()
        box.lo[:] = _int3(lo, "region lo", 0)
        box.hi[:] = _int3(hi, "region hi", 0)
        bpath = _lib.as_bytes_path(path)
        core.spsw_volume_read_header(bpath, byref(opts), byref(info), err, len(err))
        core.spsw_volume_read_region(byref(ptr), bpath, byref(box), byref(opts), err, len(err))
    else:
        core.spsw_volume_read_info(byref(ptr), _lib.as_bytes_path(path), byref(opts), byref(info),
                                   err, len(err))
    vol = Volume._from_ptr(ptr)
    vol.file_info = fi = _info_dict(info)
    if fi["orient_source"] in ("sform", "qform", "pixdim"):
        vol.axes = fi["axes"]              # RAS+: the anatomical named views apply
    if fi["orient_source"] != "none":
        vol.origin = fi["origin"]
    return vol


def _axes(axes):
    a = np.asarray(axes, dtype=np.float64)
    if a.shape != (3, 3) or not np.all(np.isfinite(a)):
        raise ValueError("axes must be 3x3 finite numbers (axes[i] = RAS+ direction of array "
                         "axis i), got %r" % (axes,))
    return tuple(tuple(float(v) for v in row) for row in a)


def _info_dict(info):
    dec = lambda b: b.decode("utf-8", "replace")  # noqa: E731
    inv = {v: k for k, v in _DTYPES.items()}
    return {
        "format": dec(info.format),
        "file_type": dec(core.spsw_file_type_name(info.file_type)),
        "dtype": np.dtype(inv[info.dtype]) if info.dtype in inv else None,
        "dims": tuple(info.dims),
        "spacing": tuple(info.spacing),
        "scl_slope": info.scl_slope,
        "scl_inter": info.scl_inter,
        "scaled": bool(info.scaled),
        "qform_code": info.qform_code,
        "sform_code": info.sform_code,
        "orient_source": dec(info.orient_source),
        "origin": tuple(info.origin),
        "axes": tuple(tuple(row) for row in info.axes),
        "axcodes": dec(info.axcodes),
        "extra_volumes": info.extra_volumes,
        "whole_extent": tuple(info.whole_extent),
        "extent": tuple(info.extent),
        "array": dec(info.array),
    }


def synthetic(name, n=0):
    """Shorthand for :meth:`Volume.synthetic`."""
    return Volume.synthetic(name, n)
