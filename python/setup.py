"""Bundles the built libcitra.so into the wheel (see pyproject.toml for the rest).

`pip install ./python` copies $CITRA_LIB, or else the checkout's
target/release/libcitra.so (`make lib`), into the installed package, where
citra finds it first. Editable installs (`pip install -e ./python`) bundle
nothing: they find the checkout's build at run time, so a rebuilt library is
picked up without reinstalling. Without a built library the package installs
without one and needs CITRA_LIB at run time.
"""
import os
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.dist import Distribution

REPO = Path(__file__).resolve().parent.parent


def built_library():
    path = Path(os.environ.get("CITRA_LIB") or REPO / "target" / "release" / "libcitra.so")
    return path if path.is_file() else None


class BuildPyWithLibrary(build_py):
    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return
        lib = built_library()
        if lib is None:
            self.announce("libcitra.so not built (make lib): installing without it; set CITRA_LIB at run time", 3)
            return
        self.copy_file(str(lib), os.path.join(self.build_lib, "citra", "libcitra.so"), preserve_mode=True)


class DistributionWithLibrary(Distribution):
    """A wheel holding libcitra.so is specific to the platform, not pure Python."""

    def has_ext_modules(self):
        return built_library() is not None


setup(cmdclass={"build_py": BuildPyWithLibrary}, distclass=DistributionWithLibrary)
