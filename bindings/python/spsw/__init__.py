"""spsw: parallel volume rendering by the spatially partitioned shear-warp
method -- the Python binding (ctypes over libspsw, numpy in and out).

Quick start::

    import numpy as np, spsw
    vol = spsw.read_volume("brainsmall.den")          # or spsw.Volume(array)
    img = spsw.render(vol, spsw.Camera.orbit(30, 20), size=(256, 256), parts=4)
    img.save("head.png")                              # img is an (h, w, 4) uint8 array

Axis order follows the C API: dims, domain, offset, spacing and box corners
are (x, y, z); numpy volume arrays are shaped (nz, ny, nx).  See
docs/PYTHON.md for the step-by-step pipeline (partition, BSP order,
per-box base planes, over compositing, warp).
"""

from ._lib import Error, LayerUnavailable, Shading
from ._lib import CameraStruct, FactorStruct
from ._lib import CORE_PATH as library_path
from ._core import (Volume, read_volume, synthetic, TransferFunction, default_tf_range,
                    shading_default, Camera, Factor, Box, Partition, partition, bsp_order,
                    box_ghost, Plane, composite_over, composite_tree, Image, encode_png,
                    write_png, Renderer, render, warp, plane_to_image, version)

__version__ = "0.1.0"

__all__ = [
    "Error", "LayerUnavailable", "Shading", "CameraStruct", "FactorStruct", "Volume",
    "read_volume", "synthetic", "TransferFunction", "default_tf_range", "shading_default",
    "Camera", "Factor", "Box", "Partition", "partition", "bsp_order", "box_ghost", "Plane",
    "composite_over", "composite_tree", "Image", "encode_png", "write_png", "Renderer", "render",
    "warp", "plane_to_image", "version", "library_path", "GLWarp", "Server", "Node",
    "InSitu",
]


def __getattr__(name):
    # The optional layers load their libraries on first use only.
    if name == "GLWarp":
        from ._gl import GLWarp
        return GLWarp
    if name in ("Server", "Node", "InSitu"):
        from . import _net
        return getattr(_net, name)
    raise AttributeError("module 'spsw' has no attribute %r" % name)
