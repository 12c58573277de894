"""Compile every program variant the host can produce, with warnings as errors.

    python scripts/check_variants.py [--clang PATH] [--pocl SPEC] [--sample N] [--jobs N]

The 3,336,960 reachable choices of features.VARIANT_FLAGS (1,668,480 of the
packets path, 834,240 of the rays path on each of its two trees; the
passes and the maps beyond the diffuse one, each all or none, and the
texture transform, vertex colours, alpha cutouts and the second texture
coordinates multiplied them), each compiled as
the renderer builds it (Features.build_options, OpenCL C 1.2) plus -Werror.
By default through clang's OpenCL front end with -fsyntax-only (the front
end PoCL runs; warnings are all a front end's; 698 s on 2 cores
with clang 15), or, with --pocl, as full builds on that PoCL device (about
0.5 s each, one at a time: use --sample). tests/opencl/test_variants.py builds a
strength-3 covering array of the same choices on PoCL in CI. Exit status 1
when a variant fails, with its flags and the compiler's first lines.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import os
import random
import shutil
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pycl_render.kernel.features import VARIANT_FLAGS, variant_features, variant_rows  # noqa: E402
from pycl_render.opencl.program import kernel_dir, source_hash  # noqa: E402


def clang_options(row) -> list[str]:
    f = variant_features(row)
    return ["-x", "cl", "-cl-std=CL1.2", "-Xclang", "-finclude-default-header",
            "-target", "spir64", "-fsyntax-only", "-Werror", f"-I{kernel_dir()}",
            f"-DPR_SOURCE_HASH=0x{source_hash()}", *f.build_options()]


def check_clang(clang: str, row) -> str | None:
    proc = subprocess.run([clang, *clang_options(row), str(kernel_dir() / "render.cl")],
                          capture_output=True, text=True)
    return None if proc.returncode == 0 and not proc.stderr.strip() else proc.stderr


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--clang", help="clang with OpenCL support (default: clang, clang-15..19)")
    parser.add_argument("--pocl", metavar="SPEC", help="build on this OpenCL device instead")
    parser.add_argument("--sample", type=int, metavar="N", help="a random N of the variants")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    rows = variant_rows()  # (N, flags): every reachable choice
    if args.sample:
        rows = rows[random.Random(1).sample(range(len(rows)), min(args.sample, len(rows)))]
    rows = [tuple(bool(v) for v in row) for row in rows]
    start = time.perf_counter()
    failures = []
    if args.pocl:
        from pycl_render.opencl.program import build_program
        from pycl_render.opencl.renderer import Renderer

        context = Renderer(args.pocl).context
        for n, row in enumerate(rows, 1):
            try:
                build_program(context, "render.cl",
                              variant_features(row).build_options() + ["-Werror"])
            except Exception as exc:  # noqa: BLE001 - a failed build is the finding
                failures.append((row, str(exc)))
            print(f"\r{n}/{len(rows)}", end="", file=sys.stderr, flush=True)
    else:
        names = ([args.clang] if args.clang else
                 ["clang", *(f"clang-{v}" for v in range(19, 13, -1))])
        clang = next((shutil.which(n) for n in names if shutil.which(n)), None)
        if clang is None:
            print("no clang found: give --clang PATH, or --pocl SPEC", file=sys.stderr)
            return 2
        with concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
            for n, (row, error) in enumerate(zip(rows, pool.map(lambda r: check_clang(clang, r),
                                                               rows), strict=True), 1):
                if error:
                    failures.append((row, error))
                if n % 200 == 0 or n == len(rows):
                    print(f"\r{n}/{len(rows)}", end="", file=sys.stderr, flush=True)
        version = subprocess.run([clang, "--version"], capture_output=True, text=True).stdout
        print(f"\n{clang}: {version.splitlines()[0]}")
    seconds = time.perf_counter() - start
    print(f"{len(rows)} variants, {len(failures)} failed, {seconds:.0f} s")
    for row, error in failures[:5]:
        flags = [name for name, on in zip(VARIANT_FLAGS, row, strict=True) if on]
        print(f"FAILED with {' '.join(flags) or 'no flags'}:\n  " +
              "\n  ".join(error.strip().splitlines()[:6]))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
