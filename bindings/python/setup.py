"""Build step of the spsw wheel: compile libspsw (and libspsw-gl /
libspsw-net where OSMesa / libzmq are found by pkg-config) with the
project's own Makefile and bundle them next to the package.

    pip install ./bindings/python        # compiles the C libraries, nothing built beforehand
    pip wheel ./bindings/python -w dist  # spsw-0.1.0-py3-none-linux_x86_64.whl
    pip install -e ./bindings/python     # in-tree: no copy; the loader uses build/lib (run make)

The wheel is tagged py3-none-<platform>: it carries native libraries but no
CPython extension (the binding is ctypes), so one wheel serves every
Python 3 on that platform.  Environment: MAKE, CC, CFLAGS are passed on;
SPSW_WHEEL_JOBS (default 2) sets make -j.
"""

import os
import shutil
import subprocess

from setuptools import Distribution, setup
from setuptools.command.build_py import build_py

try:                                        # setuptools >= 70.1
    from setuptools.command.bdist_wheel import bdist_wheel
except ImportError:                         # older setuptools: the wheel package
    from wheel.bdist_wheel import bdist_wheel

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, os.pardir, os.pardir))
LAYERS = [("spsw", None), ("spsw-gl", "osmesa"), ("spsw-net", "libzmq")]


def _version_major():
    with open(os.path.join(ROOT, "include", "spsw.h")) as f:
        for line in f:
            if line.startswith("#define SPSW_VERSION_MAJOR "):
                return int(line.split()[2])
    raise RuntimeError("SPSW_VERSION_MAJOR not found in include/spsw.h")


def _have(pkg):
    if pkg is None:
        return True
    try:
        return subprocess.run([os.environ.get("PKG_CONFIG", "pkg-config"), "--exists", pkg],
                              capture_output=True).returncode == 0
    except OSError:
        return False


class BuildPyWithLibraries(build_py):
    """build_py, then make the shared libraries and copy them into the package."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return                          # pip install -e: the loader finds build/lib
        if not os.path.isfile(os.path.join(ROOT, "Makefile")) or \
                not os.path.isfile(os.path.join(ROOT, "include", "spsw.h")):
            raise RuntimeError("spsw: the wheel is built from the spsw source tree "
                               "(pip install ./bindings/python from the repository); %s is not "
                               "inside it" % HERE)
        build = os.path.abspath(os.path.join(self.get_finalized_command("build").build_temp,
                                             "spsw-c"))
        major = _version_major()
        make = os.environ.get("MAKE", "make")
        jobs = os.environ.get("SPSW_WHEEL_JOBS", "2")
        # $ORIGIN: the layers find the bundled core beside them (\$$ gets through make and sh)
        base = [make, "-C", ROOT, "-j" + jobs, "--no-print-directory", "BUILD=" + build,
                "LDFLAGS=" + os.environ.get("LDFLAGS", "") + " -Wl,-rpath,\\$$ORIGIN"]
        dest = os.path.join(self.build_lib, "spsw")
        os.makedirs(dest, exist_ok=True)
        for stem, dep in LAYERS:
            if not _have(dep):
                print("spsw: %s not found by pkg-config: lib%s not bundled" % (dep, stem))
                continue
            target = os.path.join(build, "lib", "lib%s.so" % stem)
            print("spsw: building lib%s (%s)" % (stem, " ".join(base + [target])))
            subprocess.run(base + [target], check=True)
            soname = "lib%s.so.%d" % (stem, major)
            real = os.path.realpath(os.path.join(build, "lib", soname))
            shutil.copyfile(real, os.path.join(dest, soname))   # the file itself, no symlink
            os.chmod(os.path.join(dest, soname), 0o755)


class NativeDistribution(Distribution):
    """Native libraries inside: install into platlib, not purelib."""

    def has_ext_modules(self):
        return True


class PlatformWheel(bdist_wheel):
    """Native libraries inside, no CPython ABI: py3-none-<platform>."""

    def get_tag(self):
        _, _, plat = super().get_tag()
        return "py3", "none", plat


setup(distclass=NativeDistribution,
      cmdclass={"build_py": BuildPyWithLibraries, "bdist_wheel": PlatformWheel})
