"""anklerehab: biomechanics-first trajectory optimisation for ankle rehabilitation robots.

The science lives in the top-level packages ``geometry``, ``biomech``, ``optimize`` and
``robot_interface``; this package holds the command line and shared plumbing.
"""
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("anklerehab")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+source"
