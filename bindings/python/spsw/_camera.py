"""The view: :class:`Camera` (a description resolved against a volume and
an image size) and :class:`Factor`, the shear-warp factorisation of a view
for a whole domain (``spsw_factor_t``)."""

import ctypes
import warnings
from ctypes import byref, c_double, c_int

import numpy as np

from . import _lib
from ._args import _arr3, _domain_spacing, _float_n, _number, _posint, _size, _supersample
from ._box import _box_struct
from ._lib import core
from ._tf import TransferFunction
from ._volume import Volume, _axes

_UP_AXES = {"x": 0, "y": 1, "z": 2, "+x": 0, "+y": 1, "+z": 2, "-x": 3, "-y": 4, "-z": 5}


def _distance_fov(distance, fov):
    """The eye distance and field of view of a view or an orbit as the C
    side takes them: 0 for None (automatic distance, parallel projection)."""
    distance = 0.0 if distance is None else _number(distance, "distance")
    fov = 0.0 if fov is None else _number(fov, "fov")
    if fov < 0 or fov >= 170:
        raise ValueError("fov must be in (0, 170) degrees, or None for parallel; got %r" % fov)
    if distance < 0:
        raise ValueError("distance must be > 0, or None for automatic; got %r" % distance)
    return distance, fov


class Camera:
    """A view description, resolved against a volume and an image size when
    it is used (:meth:`struct`); one Camera serves volumes of any size.

    * ``Camera.orbit(azimuth=30, elevation=20, distance=None, fov=None, up="z",
      zoom=1)`` is exactly the CLI's ``--azimuth A --elevation E [--distance D]
      [--perspective FOV] [--up AXIS] [--zoom Z]``: degrees; ``fov=None`` is
      parallel projection
      (screen height = the domain's bounding-sphere diameter), ``distance=None``
      is the CLI's automatic distance; ``up`` the world axis that points up on
      screen ("x", "y", "z", "-x", "-y", "-z"; brainsmall.den has "-y").  It
      calls ``spsw_camera_orbit_axis`` with the volume's domain and spacing
      at render time, then ``spsw_camera_zoom`` (magnification about the
      screen centre) when zoom != 1.  ``up="superior"`` is the CLI's ``--up
      superior``: the orbit in the patient's frame of the volume's ``axes``
      (``spsw_camera_orbit_superior``: azimuth 0 is the anterior view, 90 the
      left one, counter-clockwise seen from above).
    * ``Camera.look_at(eye, center=(0, 0, 0), up=(0, 0, 1), fov=None,
      height=None)`` in world coordinates (the domain is centred on the
      origin); parallel when ``fov`` is None, with ``height`` the world height
      of the screen (None: the same height an orbit camera would use).
    * ``Camera.view(name, axes=None, distance=None, fov=None, zoom=1,
      fit=True)`` is the CLI's ``--view NAME [--fit]`` (``spsw_camera_view``):
      the camera looks at the volume from a side, "anterior", "posterior",
      "left", "right" (superior up), "superior", "inferior" (anterior up) by
      the volume's RAS+ orientation (``Volume.axes``, or ``axes`` given
      here), or "+x", "-x", "+y", "-y" (+z up), "+z", "-z" (+y up) for any
      volume.  ``fit=True`` (the default of named views) frames the visible
      part of the volume under the default transfer function
      (:meth:`TransferFunction.for_volume`); ``fit=tf`` frames what a
      given :class:`TransferFunction` shows, ``fit=False`` the whole domain.
      A camera resolved against dims only (``struct((x, y, z), size)``, a
      server without a volume in situ) frames the domain with ``fit=True``.
    * ``Camera.from_struct(spsw_camera_t)`` takes a complete C camera (its own
      width/height are then replaced by the render size).

    ``orbit`` and ``look_at`` take ``fit`` too (default False, so that they
    mean what the CLI's options mean without ``--fit``).
    """

    def __init__(self, kind, **params):
        self.kind = kind
        self.params = params

    @classmethod
    def view(cls, name, axes=None, distance=None, fov=None, zoom=1.0, fit=True):
        if not isinstance(name, str):
            raise TypeError("view name must be a str, got %r" % (name,))
        if core.spsw_view_is_anatomical(name.encode()) < 0:
            raise ValueError("unknown view %r; the views are %s" % (name, ", ".join(view_names())))
        if axes is not None:
            axes = _axes(axes)
        distance, fov = _distance_fov(distance, fov)
        return cls("view", name=name, axes=axes, distance=distance, fov=fov, zoom=_zoom(zoom),
                   fit=_fit(fit))

    @classmethod
    def orbit(cls, azimuth=30.0, elevation=20.0, distance=None, fov=None, up="z", zoom=1.0,
              fit=False):
        if up not in _UP_AXES and up != "superior":
            raise ValueError("up must be one of %s or superior, got %r"
                             % (", ".join(sorted(_UP_AXES)), up))
        azimuth = _number(azimuth, "azimuth")
        elevation = _number(elevation, "elevation")
        distance, fov = _distance_fov(distance, fov)
        kw = {"fit": _fit(fit)} if fit is not False else {}
        return cls("orbit", azimuth=azimuth, elevation=elevation, distance=distance, fov=fov,
                   up=up, zoom=_zoom(zoom), **kw)

    @classmethod
    def look_at(cls, eye, center=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0), fov=None, height=None,
                zoom=1.0, fit=False):
        eye = _float_n(eye, 3, "eye")
        center = _float_n(center, 3, "center")
        up = _float_n(up, 3, "up")
        fov = 0.0 if fov is None else _number(fov, "fov")
        if fov < 0 or fov >= 170:
            raise ValueError("fov must be in (0, 170) degrees, or None for parallel; got %r" % fov)
        if height is not None:
            height = _number(height, "height")
            if height <= 0:
                raise ValueError("height must be > 0, got %r" % height)
        kw = {"fit": _fit(fit)} if fit is not False else {}
        return cls("lookat", eye=eye, center=center, up=up, fov=fov, height=height,
                   zoom=_zoom(zoom), **kw)

    @classmethod
    def from_struct(cls, cam):
        if not isinstance(cam, _lib.CameraStruct):
            raise TypeError("from_struct needs a spsw.CameraStruct, got %s" % type(cam).__name__)
        c = _lib.CameraStruct()
        ctypes.pointer(c)[0] = cam
        return cls("struct", struct=c)

    def struct(self, volume, size, spacing=None):
        """The ``spsw_camera_t`` for a volume (or a dims triple (x, y, z),
        with `spacing`) and an image size (width, height)."""
        w, h = _size(size)
        domain, vspacing = _domain_spacing(volume)
        spacing = vspacing if spacing is None else _float_n(spacing, 3, "spacing", True)
        cam = _lib.CameraStruct()
        p = self.params
        if self.kind == "orbit" and p["up"] == "superior":
            core.spsw_camera_orbit_superior(byref(cam), _c_axes(_volume_axes(volume, "Camera.orbit("
                                                                              "up='superior')")),
                                            _arr3(c_int, domain), _arr3(c_double, spacing),
                                            p["azimuth"], p["elevation"], p["distance"], p["fov"],
                                            w, h)
        elif self.kind == "orbit":
            core.spsw_camera_orbit_axis(byref(cam), _arr3(c_int, domain),
                                        _arr3(c_double, spacing), _UP_AXES[p["up"]],
                                        p["azimuth"], p["elevation"], p["distance"], p["fov"],
                                        w, h)
        elif self.kind == "lookat":
            height = p["height"]
            if p["fov"] <= 0 and height is None:
                ref = _lib.CameraStruct()
                core.spsw_camera_orbit(byref(ref), _arr3(c_int, domain),
                                       _arr3(c_double, spacing), 0.0, 0.0, 0.0, 0.0, w, h)
                height = ref.ortho_height
            core.spsw_camera_lookat(byref(cam), _arr3(c_double, p["eye"]),
                                    _arr3(c_double, p["center"]), _arr3(c_double, p["up"]),
                                    p["fov"], height or 0.0, w, h)
        elif self.kind == "view":
            axes = p["axes"]
            anatomical = core.spsw_view_is_anatomical(p["name"].encode()) == 1
            if anatomical and axes is None:
                axes = _volume_axes(volume, "Camera.view(%r)" % p["name"],
                                    "pass Camera.view(name, axes=...); +x, -x, +y, -y, +z, -z "
                                    "need none")
            ax = _c_axes(axes) if anatomical else None
            core.spsw_camera_view(byref(cam), p["name"].encode(), ax, _arr3(c_int, domain),
                                  _arr3(c_double, spacing), p["distance"], p["fov"], w, h)
        else:
            ctypes.pointer(cam)[0] = p["struct"]
            cam.width, cam.height = w, h
        if p.get("fit"):
            _fit_camera(cam, volume, domain, spacing, p["fit"])
        if p.get("zoom", 1.0) != 1.0:
            core.spsw_camera_zoom(byref(cam), p["zoom"])
        return cam

    def __repr__(self):
        return "spsw.Camera.%s(%s)" % (
            "look_at" if self.kind == "lookat" else self.kind,
            ", ".join("%s=%r" % kv for kv in self.params.items()))


def _volume_axes(volume, what, alternative="or use up='x' ... '-z'"):
    axes = getattr(volume, "axes", None)
    if axes is None:
        raise ValueError("%s needs the volume's anatomical (RAS+) orientation, and this volume "
                         "has none: read it with spsw.Volume.from_nifti or spsw.read_volume of a "
                         "NIfTI file, give spsw.Volume(..., axes=...), or %s" % (what, alternative))
    return axes


def _c_axes(axes):
    return (c_double * 3 * 3)(*[(c_double * 3)(*r) for r in axes])


def view_names():
    """The names :meth:`Camera.view` knows (``spsw_view_names``)."""
    names, p = [], core.spsw_view_names()
    while p[len(names)]:
        names.append(p[len(names)].decode())
    return names


def _fit(fit):
    if fit is True or fit is False or isinstance(fit, TransferFunction):
        return fit
    raise TypeError("fit must be True, False or a spsw.TransferFunction, got %r" % (fit,))


def _fit_camera(cam, volume, domain, spacing, fit):
    """Frame the visible box of `volume` (``spsw_volume_visible_box`` under
    the default transfer function, or the one given as `fit`)."""
    if not isinstance(volume, Volume):
        if fit is True:
            return      # the default, resolved against dims only (an in-situ server): the domain
        raise ValueError("fit needs a spsw.Volume to find its visible part, not %r" % (volume,))
    tf = TransferFunction.for_volume(volume) if fit is True else fit
    box = _lib.BoxStruct()
    try:
        rc = core.spsw_volume_visible_box(volume._handle(), tf._handle(), byref(box))
    finally:
        if fit is True:
            tf.close()
    if rc == -3:  # SPSW_ERANGE: nothing visible
        warnings.warn("fit: the transfer function makes no voxel visible; framing the whole "
                      "volume", stacklevel=4)
    elif rc < 0:
        raise _lib.Error(rc, "", "spsw_volume_visible_box")
    core.spsw_camera_fit_box(byref(cam), _arr3(c_int, domain), _arr3(c_double, spacing),
                             byref(box), 0.05)


def _zoom(z):
    z = _number(z, "zoom")
    if z <= 0:
        raise ValueError("zoom must be > 0, got %r" % z)
    return z


def _camera(camera):
    if camera is None:
        return Camera.orbit()
    if isinstance(camera, _lib.CameraStruct):
        return Camera.from_struct(camera)
    if not isinstance(camera, Camera):
        raise TypeError("camera must be a spsw.Camera (Camera.orbit / Camera.look_at), got %s"
                        % type(camera).__name__)
    return camera


class Factor:
    """The shear-warp factorisation of a view for a whole domain
    (``spsw_factor_t``): ``Factor(volume, camera=None, size=(512, 512))``.

    ``volume`` may also be a dims triple (x, y, z) (spacing 1).  Attributes
    mirror the C struct: ``axis`` (principal axis), ``base_size`` (global
    base-plane width, height), ``warp_matrix`` (3x3, base plane -> screen),
    ``struct`` (the C struct itself).
    """

    def __init__(self, volume, camera=None, size=(512, 512), supersample=1):
        cam = _camera(camera).struct(volume, size)
        domain, spacing = _domain_spacing(volume)
        self.struct = _lib.FactorStruct()
        core.spsw_factor_compute_supersampled(byref(self.struct), byref(cam), _arr3(c_int, domain),
                                              _arr3(c_double, spacing), _supersample(supersample))
        self.size = (cam.width, cam.height)

    def __getattr__(self, name):
        if name == "struct":
            raise AttributeError(name)
        v = getattr(self.struct, name)
        if isinstance(v, ctypes.Array):
            return tuple(v)
        return v

    @property
    def base_size(self):
        return self.struct.width, self.struct.height

    @property
    def warp_matrix(self):
        return np.array(self.struct.warp[:], dtype=np.float64).reshape(3, 3)

    @property
    def perspective(self):
        return self.struct.camera.projection == _lib.SPSW_PERSPECTIVE

    def slice(self, k):
        """(scale, tu, tv) of slice k on the base plane."""
        k = _posint(k, "k", 0)
        if k >= self.struct.domain[self.struct.axis]:
            raise ValueError("slice %d outside 0..%d"
                             % (k, self.struct.domain[self.struct.axis] - 1))
        s, u, v = c_double(), c_double(), c_double()
        core.spsw_factor_slice(byref(self.struct), k, byref(s), byref(u), byref(v))
        return s.value, u.value, v.value

    def footprint(self, box):
        """Base-plane rect (x, y, w, h) a box's samples can touch."""
        r = _lib.Rect()
        core.spsw_box_footprint(byref(self.struct), byref(_box_struct(box)), byref(r))
        return (r.x, r.y, r.w, r.h)

    def raycast_footprint(self, box):
        """Screen rect (x, y, w, h) a box projects to."""
        r = _lib.Rect()
        core.spsw_raycast_footprint(byref(self.struct), byref(_box_struct(box)), byref(r))
        return (r.x, r.y, r.w, r.h)

    def __repr__(self):
        return "<spsw.Factor axis=%d base=%dx%d %s>" % (
            self.struct.axis, self.struct.width, self.struct.height,
            "perspective" if self.perspective else "parallel")


def _factor(f):
    if not isinstance(f, Factor):
        raise TypeError("expected a spsw.Factor (spsw.Factor(volume, camera, size)), got %s"
                        % type(f).__name__)
    return f
