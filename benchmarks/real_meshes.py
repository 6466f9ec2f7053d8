"""Every mesh of a folder run through `kbem added-mass` as a user would, as one table.

Each file is first run as published. If kbem refuses it and its message suggests
options (``--repair`` when every problem is repairable, ``--units X`` when the size
is implausible), the file is run again with exactly those options, once. Every run
is its own child process (so its peak memory, VmHWM of /proc/self/status, is its
own) and writes JSON to a temporary folder; nothing is written next to the meshes.

Columns: file; parts (closed parts solved as one body, after unions); panels; volume
(m^3); the diagonals of M (kg) and J (kg m^2) in seed order about the origin of the
file, rho = 1025 kg/m^3; sym, the group the tensor was projected on (--symmetry auto);
wall time of the run (s, start-up, loading and validation included); peak memory (MB);
what happened (ok, with what was joined or flipped, or refused with the first problem
kbem cannot repair).

    python benchmarks/real_meshes.py /work/shared/real-meshes   # the eleven published vehicles
    python benchmarks/real_meshes.py --quick                    # small generated defective meshes
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SUFFIXES = {".stl", ".obj", ".ply", ".off", ".glb", ".gltf", ".dae"}

_CHILD = r"""
import sys, warnings
from pipelines.cli import main
code = main(sys.argv[1:])
for line in open('/proc/self/status'):
    if line.startswith('VmHWM'):
        print('PEAK_KB', line.split()[1], file=sys.stderr)
sys.exit(code)
"""


def run_kbem(mesh: Path, options: list[str], out: Path, base=()) -> dict:
    """One `kbem added-mass` run in a child process: exit code, stderr, JSON (or None), time, peak MB.

    ``options``: those kbem suggested (shown in the table); ``base``: the options of every run."""
    cmd = [sys.executable, "-c", _CHILD, "added-mass", str(mesh), "--json", str(out), *base, *options]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=_env())
    elapsed = time.perf_counter() - t0
    peak = re.search(r"PEAK_KB (\d+)", done.stderr)
    data = json.loads(out.read_text()) if done.returncode == 0 and out.exists() else None
    return {"code": done.returncode, "stderr": done.stderr, "json": data, "time": elapsed,
            "peak_mb": int(peak.group(1)) / 1024 if peak else float("nan"), "options": options}


def _env():
    import os

    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def suggested_options(stderr: str) -> list[str]:
    """The options kbem's own messages suggest: --repair (all problems repairable), --units X."""
    options = []
    if "Run again with --repair" in stderr:
        options.append("--repair")
    units = re.search(r"pass --units (\w+)", stderr)
    if units:
        options += ["--units", units.group(1)]
    return options


def _reason(stderr: str) -> str:
    """The first line of kbem's error, and the first unrepairable problem, shortened."""
    lines = [line.strip() for line in stderr.splitlines() if line.strip() and not line.startswith("PEAK_KB")]
    errors = [line for line in lines if line.startswith("kbem: error:")]
    if not errors:
        return lines[-1][:90] if lines else "?"
    at = lines.index(errors[0])
    problems = [line for line in lines[at + 1:] if re.match(r"\d+\. ", line) and "[--repair" not in line]
    text = problems[0] if problems else errors[0].removeprefix("kbem: error: ")
    return re.sub(r"\s+", " ", text.split(":")[0] if problems else text)[:90]


def _what(first: dict, final: dict) -> str:
    if final["code"] != 0:
        return "refused: " + _reason(final["stderr"])
    notes = final["json"]["hull"]["warnings"]
    tags = []
    if final is not first:
        tags.append("with " + " ".join(final["options"]))
    for n in notes:
        joined = re.search(r"into one part '([^']*)'", n)
        if joined:
            tags.append(f"union of {joined.group(1).count('+') + 1} parts")
    if any("dropped part" in n for n in notes):
        tags.append("dropped inner part")
    if any("flipped" in n for n in notes):
        tags.append("flipped part")
    return "ok" + (" (" + ", ".join(tags) + ")" if tags else "")


def corpus(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in SUFFIXES)


def table(files: list[Path], base: tuple = ()) -> None:
    """Run every file as a user would (default options, ``base`` added), then with the options kbem suggests."""
    head = (f"{'file':28} {'parts':>5} {'panels':>6} {'volume':>9} {'M11':>9} {'M22':>9} {'M33':>9} "
            f"{'J11':>9} {'J22':>9} {'J33':>9} {'sym':>5} {'time':>6} {'MB':>5}  what")
    print(head)
    print("-" * len(head))
    solved = 0
    with tempfile.TemporaryDirectory() as tmp:
        for k, path in enumerate(files):
            first = run_kbem(path, [], Path(tmp) / f"{k}.json", base)
            final = first
            options = suggested_options(first["stderr"])
            if options and (first["code"] != 0 or "--units" in options):
                final = run_kbem(path, options, Path(tmp) / f"{k}b.json", base)
            what = _what(first, final)
            if final["code"] == 0:
                solved += 1
                d = final["json"]
                m = np.diag(np.array(d["matrix"]))
                parts = len(d["hull"].get("parts", [d["hull"]["name"]]))
                group = d.get("symmetry", "none").split(":")[0].split(" ")[0]
                print(f"{path.name[:28]:28} {parts:5d} {d['panels']:6d} {d['hull']['volume_m3']:9.4g} "
                      + " ".join(f"{x:9.4g}" for x in m[3:]) + " " + " ".join(f"{x:9.4g}" for x in m[:3])
                      + f" {group[:5]:>5} {final['time']:6.1f} {final['peak_mb']:5.0f}  {what}")
            else:
                print(f"{path.name[:28]:28} {'-':>5} {'-':>6} {'-':>9} " + " ".join(f"{'-':>9}" for _ in range(6))
                      + f" {'-':>5} {final['time']:6.1f} {final['peak_mb']:5.0f}  {what}")
    print(f"\n{solved} of {len(files)} files give a tensor (as published or with the options kbem suggested); "
          "rho = 1025 kg/m^3, about the file's origin, seed order, M in kg and J in kg m^2")


def quick_corpus(folder: Path) -> list[Path]:
    """Small meshes with the defects of the real corpus: parts, an inverted part, overlap, mm, a hole."""
    import trimesh

    a = trimesh.creation.icosphere(subdivisions=1, radius=0.3)
    a.apply_scale([1.5, 1.0, 0.8])  # an ellipsoid (D2h): a sphere's 120-element group costs seconds a solve
    b = a.copy()
    b.apply_translation([1.0, 0.0, 0.0])
    c = a.copy()
    c.apply_translation([0.4, 0.0, 0.0])
    inverted = b.copy()
    inverted.invert()
    files = {
        "ellipsoid.stl": a,
        "two_parts_one_inverted.glb": trimesh.Scene([a, inverted]),
        "overlapping.glb": trimesh.Scene([a, c]),
    }
    for name, mesh in files.items():
        mesh.export(folder / name)
    big = a.copy()
    big.apply_scale(1000.0)
    big.export(folder / "ellipsoid_in_mm.stl")
    holed = trimesh.Trimesh(a.vertices, a.faces[1:], process=False)
    holed.export(folder / "holed.ply")
    return corpus(folder)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", nargs="?", type=Path, help="folder of mesh files (e.g. /work/shared/real-meshes)")
    parser.add_argument("--quick", action="store_true", help="run on five small generated meshes instead")
    args = parser.parse_args()
    if args.quick:
        with tempfile.TemporaryDirectory() as tmp:
            table(quick_corpus(Path(tmp)), base=("--max-panels", "400"))  # a smoke run: small ladders
        return
    if args.folder is None or not args.folder.is_dir():
        parser.error("give a folder of mesh files, or --quick")
    table(corpus(args.folder))


if __name__ == "__main__":
    main()
