"""`isoride derive`: derive every topology the configs use and write the generated tree.

Without arguments, every shipped config's topology (and its rigid-mount twin) is derived and
``generated/`` is made to hold exactly those kernels. ``--check`` writes nothing and fails
with a unified diff where the committed tree differs from a fresh derivation.
"""
from __future__ import annotations

import argparse
import difflib
import os
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from isoride.core.config import load_config, models_dir
from isoride.core.errors import IsorideError
from isoride.core.topology import Topology

from .codegen import kernel_spec
from .energies import energies
from .lagrange import matrices
from .render import render_index, render_topology

__all__ = ["derive_files", "topologies_for", "render_tree", "write_tree", "check_tree", "main"]


def derive_files(topology_name: str) -> dict:
    """Derive one topology and render its files: {file name: text}."""
    e = energies(Topology.from_name(topology_name))
    return render_topology(kernel_spec(e, matrices(e)))


def topologies_for(config_paths) -> list[str]:
    """Topologies of the configs, with the rigid-mount twin of each (for ``model.rigid()``)."""
    names = set()
    for path in config_paths:
        top = load_config(path).topology
        names |= {top.name, top.rigid_twin().name}
    return sorted(names)


def render_tree(names, jobs: int | None = None) -> dict:
    names = sorted(names)
    jobs = jobs or min(len(names), os.cpu_count() or 1)
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            parts = list(pool.map(derive_files, names))
    else:
        parts = [derive_files(n) for n in names]
    files = {}
    for part in parts:
        files.update(part)
    return files


def default_out_dir() -> Path:
    import isoride.generated

    return Path(isoride.generated.__file__).resolve().parent


def kernel_names_in(out_dir: Path) -> set:
    return {p.stem for p in out_dir.glob("*.py") if p.name != "__init__.py"}


def write_tree(files: dict, out_dir: Path, prune: bool) -> list[str]:
    """Write every file whole (temp file, then rename); with ``prune`` remove stale kernels."""
    out_dir.mkdir(parents=True, exist_ok=True)
    names = {Path(f).stem for f in files if f != "__init__.py"}
    if not prune:
        names |= kernel_names_in(out_dir)
    files = {**files, **render_index(names)}
    staged = []
    try:
        for fname, text in files.items():
            fd, tmp = tempfile.mkstemp(dir=out_dir, prefix=f".{fname}.", suffix=".tmp")
            with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
                fh.write(text)
            staged.append((tmp, out_dir / fname))
    except BaseException:
        for tmp, _ in staged:
            os.unlink(tmp)
        raise
    for tmp, dest in staged:
        os.replace(tmp, dest)
    removed = []
    if prune:
        for p in sorted(out_dir.iterdir()):
            if p.is_file() and p.name not in files and p.suffix in (".py", ".c", ".h", ".md"):
                p.unlink()
                removed.append(p.name)
    return removed


def check_tree(files: dict, out_dir: Path) -> str:
    """Unified diff between ``out_dir`` and a fresh derivation ('' when they agree)."""
    names = {Path(f).stem for f in files if f != "__init__.py"}
    files = {**files, **render_index(names)}
    present = {p.name for p in out_dir.iterdir() if p.suffix in (".py", ".c", ".h", ".md")}
    diff = []
    for fname in sorted(set(files) | present):
        old = (out_dir / fname).read_text(encoding="utf-8") if fname in present else ""
        new = files.get(fname, "")
        if old != new:
            diff += difflib.unified_diff(old.splitlines(True), new.splitlines(True),
                                         f"committed/{fname}", f"derived/{fname}")
    return "".join(diff)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="isoride derive", description=__doc__.splitlines()[0])
    ap.add_argument("configs", nargs="*", help="config files or shipped model names (default: every shipped config)")
    ap.add_argument("--out", type=Path, default=None, help="output folder (default: the isoride.generated package)")
    ap.add_argument("--check", action="store_true", help="write nothing; fail if the output folder differs")
    ap.add_argument("--jobs", type=int, default=None, help="parallel derivations (default: one per core)")
    args = ap.parse_args(argv)
    out_dir = args.out or default_out_dir()
    configs = args.configs or sorted(models_dir().glob("*.toml"))
    try:
        names = topologies_for(configs)
    except IsorideError as exc:
        print(f"isoride derive: error: {exc}", file=sys.stderr)
        return 2
    files = render_tree(names, args.jobs)
    if args.check:
        diff = check_tree(files, out_dir)
        if diff:
            sys.stdout.write(diff)
            print(f"isoride derive: {out_dir} differs from a fresh derivation: run `make derive`",
                  file=sys.stderr)
            return 1
        print(f"isoride derive: {out_dir} matches a fresh derivation of {', '.join(names)}")
        return 0
    removed = write_tree(files, out_dir, prune=not args.configs)
    print(f"isoride derive: wrote {len(files) + 1} files for {', '.join(names)} to {out_dir}"
          + (f"; removed {', '.join(removed)}" if removed else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
