"""What a GPU would make of the kernels, checked without one.

    python scripts/gpu_resources.py [--json PATH] [--check] [--targets gfx90a,gfx1030]

Method. Debian's clang 15 (`clang-15`) compiles kernels/render.cl as
OpenCL C 1.2 for each target: AMD `gfx90a` (CDNA 2, wave64) and `gfx1030`
(RDNA 2, wave32) with `-target amdgcn-amd-amdhsa -mcpu=... -nogpulib -O3
-S`. NVIDIA is not reported: PTX has virtual registers only (ptxas
allocates them), and clang 15's front end crashes compiling our OpenCL C
for `-target nvptx64-nvidia-cuda` (tried, December 2026). The build options are those the
host gives a GPU (features.py): PR_LANES = 8 for packets (what
packet_lanes gives a GPU), 1 for rays, on its binary tree (path `rays`)
and on its quantised 8-wide one (`rays-wide8`, render.ray_bvh), fp32,
for three feature sets: the
showcase's, a mesh scene's (mesh_torus.toml: the BVH, smooth normals) and
the generic build (every feature, textures too). There is no device
library: the few OpenCL builtins the kernels call come from
scripts/gpu_builtins.h as inline functions over clang builtins that the
backends lower to instructions, so nothing becomes an external call that
would hide registers (each assembly is checked for calls).

From AMD's assembly metadata, per kernel: `vgprs`, `sgprs`, `scratch_bytes`
(the private segment: arrays the compiler could not keep in registers,
and spills), `spills` (VGPRs and SGPRs spilled) and `occupancy` (waves per
SIMD, clang's own figure). Rows go to a table and, with --json, to a list of objects
with `kernel`, `path`, `target`, `features`, `vgprs`, `sgprs`,
`scratch_bytes`, `spills`, `occupancy`.

--check fails (exit 1) when the rays path on gfx90a needs more than 128
VGPRs, spills, or holds anything in scratch (its traversal keeps a trail
of bits instead of a stack for that: kernels/bvh_ray.cl), in the builds
scenes get (the showcase's and the mesh scene's); `rays-wide8`, whose
8-wide walk needs a stack (scratch), is reported, not checked; the
generic build, which no scene gets, is reported beside them to show what
specialisation saves.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from pycl_render.kernel.features import Features, features_for  # noqa: E402
from pycl_render.scene.load import load_scene  # noqa: E402

KERNELS = ("pr_trace_primary", "pr_shade", "pr_trace_rays", "pr_occluded_rays")
AMD_TARGETS = ("gfx90a", "gfx1030")
GPU_PACKET_LANES = 8          # packet_lanes on a GPU (native vector width below 16)
RAYS_VGPR_BUDGET = 128        # 4 waves per SIMD on gfx90a
CLANG = "clang-15"


def feature_sets() -> dict[str, Features]:
    showcase = features_for(load_scene(REPO / "scenes" / "showcase.toml"))
    mesh = features_for(load_scene(REPO / "scenes" / "mesh_torus.toml"))
    return {"showcase": showcase, "mesh": mesh, "generic": Features(textures=True)}


# The builds compared: the packets, and the rays path on each of its trees.
PATHS = {"packets": ("packets", None), "rays": ("rays", "binary"), "rays-wide8": ("rays", "wide8")}


def build_options(features: Features, path: str) -> list[str]:
    kernels, ray_bvh = PATHS[path]
    resolved = features.for_device(kernels, GPU_PACKET_LANES, ray_bvh)
    return ["-x", "cl", "-cl-std=CL1.2", "-O3", "-S", "-nogpulib",
            "-include", str(REPO / "scripts" / "gpu_builtins.h"), f"-I{REPO / 'kernels'}",
            "-DPR_SOURCE_HASH=0x0", *resolved.build_options()]


def compile_to(target: str, options: list[str], out: Path) -> str:
    triple = ["-target", "amdgcn-amd-amdhsa", f"-mcpu={target}"]
    proc = subprocess.run([CLANG, *triple, *options, str(REPO / "kernels" / "render.cl"),
                           "-o", str(out)], capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{CLANG} failed for {target}:\n{proc.stderr[-3000:]}")
    return out.read_text()


def amd_rows(assembly: str) -> dict[str, dict]:
    """Per kernel, the metadata clang writes (the YAML note at the end)."""
    # A call is s_swappc_b64 into a function of its own; s_setpc_b64 alone
    # is also a long branch inside a large kernel (the tile walk's).
    functions = set(re.findall(r"^(\w+):\s*; @\1", assembly, re.M))
    kernels = set(re.findall(r"\.symbol:\s+(\w+)\.kd", assembly))
    if re.search(r"\bs_swappc_b64\b", assembly) or functions - kernels:
        raise SystemExit("a call is left in the assembly: a builtin is missing from "
                         "scripts/gpu_builtins.h (it would hide registers)")
    occupancy = dict(zip(re.findall(r"^(\w+):\s*; @\1", assembly, re.M),
                         map(int, re.findall(r"; Occupancy: (\d+)", assembly)), strict=False))
    rows = {}
    for block in re.split(r"\n\s+- \.agpr_count:|\n\s+- \.args:", assembly)[1:]:
        name = re.search(r"\.name:\s+(\w+)", block)
        if not name or name.group(1) not in KERNELS:
            continue

        field = {key: int(value) for key, value in re.findall(r"\.(\w+):\s+(\d+)\s*$", block,
                                                               re.M)}
        rows[name.group(1)] = {
            "vgprs": field["vgpr_count"], "sgprs": field["sgpr_count"],
            "scratch_bytes": field["private_segment_fixed_size"],
            "spills": field["vgpr_spill_count"] + field["sgpr_spill_count"],
            "occupancy": occupancy.get(name.group(1))}
    return rows


def measure(targets: list[str]) -> list[dict]:
    out = []
    with tempfile.TemporaryDirectory() as folder:
        for features_name, features in feature_sets().items():
            for path in PATHS:
                options = build_options(features, path)
                for target in targets:
                    file = Path(folder) / f"{features_name}-{path}-{target}.s"
                    rows = amd_rows(compile_to(target, options, file))
                    out.extend({"kernel": kernel, "path": path, "target": target,
                                "features": features_name, **rows[kernel]}
                               for kernel in KERNELS if kernel in rows)
    return out


def table(rows: list[dict]) -> str:
    lines = [f"{'kernel':<18} {'path':<10} {'target':<8} {'features':<9} {'vgprs':>6} "
             f"{'sgprs':>6} {'scratch':>8} {'spills':>7} {'occupancy':>9}"]
    for r in rows:
        lines.append(f"{r['kernel']:<18} {r['path']:<10} {r['target']:<8} {r['features']:<9} "
                     f"{r['vgprs']:>6} {r['sgprs']:>6} {r['scratch_bytes']:>8} {r['spills']:>7} "
                     f"{r['occupancy'] if r['occupancy'] is not None else '-':>9}")
    return "\n".join(lines)


def regressions(rows: list[dict]) -> list[str]:
    """Why the rays path on gfx90a is past its budget, one line per row."""
    bad = []
    for r in rows:
        if r["path"] != "rays" or r["target"] != "gfx90a" or r["features"] == "generic":
            continue
        where = f"{r['kernel']} ({r['features']})"
        if r["vgprs"] > RAYS_VGPR_BUDGET:
            bad.append(f"{where}: {r['vgprs']} VGPRs, more than {RAYS_VGPR_BUDGET}")
        if r["spills"]:
            bad.append(f"{where}: {r['spills']} registers spilled")
        if r["scratch_bytes"]:
            bad.append(f"{where}: {r['scratch_bytes']} bytes of scratch")
    return bad


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", metavar="PATH", help="write the rows as JSON")
    parser.add_argument("--check", action="store_true",
                        help="exit 1 when the rays path on gfx90a is past its budget")
    parser.add_argument("--targets", default=",".join(AMD_TARGETS))
    args = parser.parse_args()
    if shutil.which(CLANG) is None:
        print(f"{CLANG} not found: apt-get install clang-15", file=sys.stderr)
        return 2
    rows = measure([t.strip() for t in args.targets.split(",") if t.strip()])
    print(table(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")
    if args.check:
        bad = regressions(rows)
        for line in bad:
            print(f"over budget: {line}", file=sys.stderr)
        return 1 if bad else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
