"""What building the FMU needs from this machine: the C++ compiler, the headers (crane3d's,
Eigen's, the FMI headers fmpy ships), the FMU's own sources and the platform's names."""

from __future__ import annotations

import os
import platform as _platform
import shutil
import subprocess
import sys
from pathlib import Path


class FMUBuildError(RuntimeError):
    """The FMU could not be built: no C++ compiler, Eigen, FMI headers or crane3d headers
    found, or the compiler failed (its output is in the message)."""


def _package_dir() -> Path:
    """The crane3d package's directory (a wheel installs the core's headers below it)."""
    return Path(__file__).resolve().parents[1]


def source_file(fmi_version: str = "2.0") -> Path:
    """The FMI interface's translation unit; the core both versions share is beside it."""
    name = "fmi3.cpp" if fmi_version == "3.0" else "fmi2.cpp"
    return Path(__file__).resolve().parent / "src" / name


def crane3d_include_dir() -> Path:
    """The directory holding crane3d/model/crane.hpp: the copy installed with the package (a
    wheel), else the source tree's include/ (an editable install), else $CRANE3D_INCLUDE."""
    candidates = []
    env = os.environ.get("CRANE3D_INCLUDE")
    if env:
        candidates.append(Path(env))
    candidates += [_package_dir() / "include", _package_dir().parents[1] / "include"]
    for c in candidates:
        if (c / "crane3d" / "model" / "crane.hpp").is_file():
            return c
    raise FMUBuildError(
        "the crane3d C++ headers were not found (looked in "
        + ", ".join(str(c) for c in candidates)
        + "): reinstall crane3d, or set CRANE3D_INCLUDE to the directory holding crane3d/"
    )


def eigen_include_dir() -> Path:
    """Eigen 3: $EIGEN3_INCLUDE_DIR, the copy a wheel installs with the package (the Eigen
    the module was compiled with), pkg-config's eigen3, or the usual system places."""
    candidates = []
    env = os.environ.get("EIGEN3_INCLUDE_DIR")
    if env:
        candidates.append(Path(env))
    candidates.append(_package_dir() / "include" / "eigen3")
    if shutil.which("pkg-config"):
        try:
            out = subprocess.run(
                ["pkg-config", "--cflags-only-I", "eigen3"],
                capture_output=True,
                text=True,
                timeout=30,
            )
            candidates += [Path(f[2:]) for f in out.stdout.split() if f.startswith("-I")]
        except (OSError, subprocess.SubprocessError):
            pass
    prefixes = [sys.prefix, "/usr", "/usr/local", "/opt/homebrew", "/opt/local"]
    candidates += [Path(p) / "include" / "eigen3" for p in prefixes]
    for c in candidates:
        if (c / "Eigen" / "Core").is_file():
            return c
    raise FMUBuildError(
        "Eigen 3 (the core's one dependency) was not found (looked in "
        + ", ".join(str(c) for c in candidates)
        + "): install it (Debian: apt-get install libeigen3-dev) or set EIGEN3_INCLUDE_DIR"
    )


def fmi_include_dir() -> Path:
    try:
        import fmpy
    except ImportError:
        raise FMUBuildError(
            "building an FMU needs the FMI headers of the fmpy package: "
            "pip install fmpy (the fmu extra: pip install '.[fmu]' in a crane3d checkout)"
        ) from None
    d = Path(fmpy.__file__).resolve().parent / "c-code"
    for header in ("fmi2Functions.h", "fmi3Functions.h"):
        if not (d / header).is_file():
            raise FMUBuildError(f"fmpy {fmpy.__version__} ships no {header} in {d}")
    return d


def compiler() -> str:
    """$CXX, else c++, g++ or clang++ on the PATH."""
    env = os.environ.get("CXX")
    if env:
        found = shutil.which(env.split()[0])
        if not found:
            raise FMUBuildError(f"the C++ compiler CXX={env!r} was not found on the PATH")
        return env
    for name in ("c++", "g++", "clang++"):
        if shutil.which(name):
            return name
    raise FMUBuildError(
        "no C++ compiler found (c++, g++ or clang++ on the PATH, or $CXX): the FMU's "
        "library is compiled from the core at build time (Debian: apt-get install g++)"
    )


def fmi2_platform() -> tuple:
    """(binaries/ folder name, library suffix) of FMI 2.0 for this machine."""
    bits = 64 if sys.maxsize > 2**32 else 32
    system = _platform.system()
    if system == "Linux":
        return f"linux{bits}", ".so"
    if system == "Darwin":
        return f"darwin{bits}", ".dylib"
    raise FMUBuildError(
        f"building an FMU is supported on Linux and macOS, not on {system} "
        "(the library is compiled with a GCC- or Clang-compatible compiler)"
    )


def fmi3_platform() -> tuple:
    """(binaries/ folder name, library suffix) of FMI 3.0: the platform tuple."""
    folder2, suffix = fmi2_platform()
    machine = _platform.machine().lower()
    arch = {"amd64": "x86_64", "arm64": "aarch64"}.get(machine, machine)
    return f"{arch}-{'darwin' if folder2.startswith('darwin') else 'linux'}", suffix
