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

The package is layered (bindings/python/README.md has the module map);
importing it opens libspsw only -- the optional layers' libraries
(libspsw-gl, libspsw-net) are opened when first used.
"""

from ._lib import Error, LayerUnavailable, Shading
from ._lib import CameraStruct, FactorStruct
from ._lib import CORE_PATH as library_path
from ._lib import version
from ._volume import Volume, read_volume, synthetic
from ._tf import (TransferFunction, colormaps, default_tf_range, percentiles, shading_default,
                  tf_presets)
from ._box import Box, box_ghost
from ._camera import Camera, Factor, view_names
from ._partition import Partition, partition, bsp_order
from ._image import (Plane, composite_over, composite_tree, finish_projection, Image, encode_png, write_png,
                     plane_to_image)
from ._gl import GLWarp
from ._warp import warp
from ._args import MODES
from ._render import Renderer, render
from ._net import Server, Node, InSitu

__version__ = "0.1.0"

__all__ = [
    "Error", "LayerUnavailable", "Shading", "CameraStruct", "FactorStruct", "Volume",
    "read_volume", "synthetic", "TransferFunction", "default_tf_range", "shading_default",
    "Camera", "Factor", "Box", "Partition", "partition", "bsp_order", "box_ghost", "Plane",
    "composite_over", "composite_tree", "finish_projection", "MODES", "Image", "encode_png", "write_png", "Renderer", "render",
    "warp", "plane_to_image", "version", "library_path", "GLWarp", "Server", "Node",
    "InSitu", "colormaps", "tf_presets", "view_names", "percentiles",
]

