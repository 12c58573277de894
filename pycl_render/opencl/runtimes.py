"""OpenCL runtimes installed by pip that the ICD loader does not find by itself.

Intel's CPU runtime (PyPI `intel-opencl-rt`, the `intel` extra) installs
`<prefix>/etc/OpenCL/vendors/intel-cpu.icd`, whose library path is a conda
placeholder (`/opt/anaconda1anaconda2anaconda3/lib/libintelocl.so`), in a
folder no loader reads anyway. We register the library itself through
OCL_ICD_FILENAMES, which ocl-icd (the loader in pyopencl's wheel, and
Debian's) and Khronos' loader read *in addition* to their vendors folder
(/etc/OpenCL/vendors, or the user's OCL_ICD_VENDORS): nothing the system or
the user registered is hidden, and the wheel's PoCL stays.

The loader reads the variable when the process first asks for platforms,
so `register()` runs before that (devices.all_devices calls it); child
processes (the device probe, Dask workers) inherit it.
"""

from __future__ import annotations

import importlib.metadata
import os
from pathlib import Path

FILENAMES_ENV = "OCL_ICD_FILENAMES"
VENDORS_ENV = "OCL_ICD_VENDORS"
# Set to 1 to leave the loader's configuration alone (a user who registers
# Intel's runtime their own way, or wants only the system's vendors).
OPT_OUT_ENV = "PYCL_RENDER_NO_PIP_RUNTIMES"

_registered = False  # os.environ done (the loader reads it at the first platform query)

# (PyPI distribution, the ICD library it ships)
PIP_RUNTIMES = (("intel-opencl-rt", "libintelocl.so"),)


def installed_library(distribution: str, library: str) -> Path | None:
    """The absolute path of `library` among the files pip installed for
    `distribution`, or None when it is not installed (or not there)."""
    try:
        files = importlib.metadata.distribution(distribution).files or []
    except importlib.metadata.PackageNotFoundError:
        return None
    for entry in files:
        if entry.name == library:
            path = Path(os.path.normpath(entry.locate()))  # the name as shipped, not resolved
            if path.is_file():
                return path
    return None


def _vendor_libraries(env) -> list[str]:
    """The library names the loader's vendors folder already registers."""
    folder = env.get(VENDORS_ENV) or "/etc/OpenCL/vendors"
    try:
        icds = [p for p in Path(folder).iterdir() if p.suffix == ".icd"]
    except OSError:  # no folder, or OCL_ICD_VENDORS names a single .icd file
        icds = [Path(folder)] if folder.endswith(".icd") else []
    names = []
    for icd in icds:
        try:
            names.append(Path(icd.read_text().strip()).name)
        except (OSError, UnicodeDecodeError):
            continue
    return names


def register(environ: os._Environ | dict | None = None) -> list[Path]:
    """Add every pip-installed runtime's library to OCL_ICD_FILENAMES in
    `environ` (default os.environ), unless the loader already has it (in
    that variable, or through a vendors file naming a library of that name)
    or PYCL_RENDER_NO_PIP_RUNTIMES=1. Returns the libraries added."""
    global _registered
    if environ is None and _registered:  # the loader reads the variable once anyway
        return []
    env = os.environ if environ is None else environ
    _registered = _registered or environ is None
    if env.get(OPT_OUT_ENV, "").strip() not in ("", "0"):
        return []
    present = [p for p in env.get(FILENAMES_ENV, "").split(":") if p]
    known = {Path(p).name for p in present} | set(_vendor_libraries(env))
    added = []
    for distribution, library in PIP_RUNTIMES:
        path = installed_library(distribution, library)
        if path is None or library in known or path.name in known:
            continue
        added.append(path)
    if added:
        env[FILENAMES_ENV] = ":".join([*present, *map(str, added)])
    return added


def runtime_version(distribution: str = "intel-opencl-rt") -> str | None:
    """The pip package's version, where it is installed."""
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return None
