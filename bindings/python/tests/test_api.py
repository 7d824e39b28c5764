"""The public API of ``import spsw`` does not lose names.

PUBLIC is the list of public names that ``spsw`` exported on main before the
package was split into modules by concern (captured from ``dir(spsw)`` and
``spsw.__all__``); a name may be added to spsw, but none of these may go.
The check runs in a fresh interpreter so that submodules other tests import
do not show up in ``dir(spsw)``."""

import json
import subprocess
import sys

from conftest import package_env

#: The names ``dir(spsw)`` showed (without a leading underscore).
PUBLIC = [
    "Box", "Camera", "CameraStruct", "Error", "Factor", "FactorStruct", "Image",
    "LayerUnavailable", "Partition", "Plane", "Renderer", "Shading", "TransferFunction", "Volume",
    "box_ghost", "bsp_order", "composite_over", "composite_tree", "default_tf_range",
    "encode_png", "library_path", "partition", "plane_to_image", "read_volume", "render",
    "shading_default", "synthetic", "version", "warp", "write_png",
]

#: ``spsw.__all__``: PUBLIC plus the optional layers' classes, which load on
#: first use (module __getattr__) and so are not in dir(spsw).
ALL = sorted(PUBLIC + ["GLWarp", "InSitu", "Node", "Server"])

PROBE = r"""
import json, spsw
print(json.dumps({"dir": sorted(n for n in dir(spsw) if not n.startswith("_")),
                  "all": sorted(spsw.__all__)}))
"""


def _probe():
    r = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                       env=package_env(), timeout=60)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_no_public_name_removed():
    got = _probe()
    missing = sorted(set(PUBLIC) - set(got["dir"]))
    assert not missing, "spsw no longer exports %s" % missing
    missing = sorted(set(ALL) - set(got["all"]))
    assert not missing, "spsw.__all__ lost %s" % missing


def test_every_exported_name_resolves():
    import spsw
    for name in spsw.__all__:
        assert getattr(spsw, name) is not None, name
    # what dir() shows is what __all__ promises, plus nothing undeclared
    extra = sorted(set(_probe()["dir"]) - set(spsw.__all__))
    assert not extra, "public in dir(spsw) but not in __all__: %s" % extra


def test_layer_classes_are_the_modules_own():
    import spsw
    from spsw import _gl, _net
    assert spsw.GLWarp is _gl.GLWarp
    assert (spsw.Server, spsw.Node, spsw.InSitu) == (_net.Server, _net.Node, _net.InSitu)
