"""What every results file in `eval/results/` says about where its figures come from, and how it is written.

Not a benchmark: the benchmark scripts import it (eval/ is on the path when they run as `eval/NAME.py`, and
when render_report imports them). A results file is a JSON object with

- `benchmark`: its name (the file is `eval/results/<benchmark>.json`, the script `eval/bench_<benchmark>.py`
  or `eval/<benchmark>.py`);
- `git`: HEAD's commit and the files the working tree changed when it ran (`git_info`);
- `date` (UTC), `machine` (CPU cores, torch threads, torch version, device) and `command` (as typed);
- the figures, under keys of the script's choosing, which its `markdown(doc)` renders for docs/benchmarks.md.
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

import torch
import yaml

from nfslam.results import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]


def git_info() -> dict:
    """HEAD's commit and the files the working tree changes (the benchmark ran on those)."""

    def git(*cmd: str) -> str:
        return subprocess.run(["git", *cmd], cwd=ROOT, capture_output=True, text=True, check=False).stdout.rstrip()

    return {"commit": git("rev-parse", "HEAD"), "changed_files": git("status", "--porcelain").splitlines()}


def write_json(path: Path, doc: dict) -> None:
    """Write `doc` atomically (`results.atomic_write_text`): a reader never sees half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(doc, indent=1) + "\n")


def nfslam_cmd(*args: str | Path) -> list[str]:
    """The CLI as a user calls it, through this interpreter's environment."""
    return [str(Path(sys.executable).with_name("nfslam")), *map(str, args)]


def command() -> str:
    """The command line that ran this process, as a user would type it again."""
    return " ".join([Path(sys.executable).name, *(shlex.quote(a) for a in sys.argv)])


def header(benchmark: str, device: str = "cpu") -> dict:
    """The provenance keys of a results file, for a run starting now in this process."""
    return {
        "benchmark": benchmark,
        "git": git_info(),
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "machine": {
            "cpu_cores": os.cpu_count(),
            "threads": torch.get_num_threads(),
            "torch": torch.__version__,
            "device": device,
        },
        "command": command(),
    }


def dataset(root: Path) -> dict:
    """A sequence root as a results file names it: its folder name and, for a simulated one, how
    `nfslam simulate` made it (preset, seed, frames), so that a reader can make it again."""
    out: dict = {"root": Path(root).name}
    manifest = Path(root) / "simulation.yaml"
    if manifest.is_file():
        config = (yaml.safe_load(manifest.read_text()) or {}).get("config", {})
        out["simulated"] = {k: config.get(k) for k in ("preset", "seed", "frames", "trajectory")}
    return out


def dataset_text(data: dict) -> str:
    """'`town` (nfslam simulate --preset town, seed 0, 564 frames)' or '`kitti00_tiny`'."""
    sim = data.get("simulated")
    if not sim:
        return f"`{data.get('root', '?')}`"
    parts = [f"nfslam simulate --preset {sim.get('preset')}", f"seed {sim.get('seed')}"]
    if sim.get("frames") is not None:
        parts.append(f"{sim['frames']} frames")
    if sim.get("trajectory"):
        parts.append(f"trajectory {Path(sim['trajectory']).name}")
    return f"`{data.get('root', '?')}` ({', '.join(parts)})"


# -- in docs/benchmarks.md -----------------------------------------------------------------------------------


def commit_of(doc: dict) -> str:
    return (doc.get("git") or {}).get("commit") or doc.get("commit") or "?"


def machine_of(doc: dict) -> str:
    """'CPU only, 2 cores, 1 thread, torch 2.13.0+cpu' from either results-file layout."""
    m = doc.get("machine") or {}
    cores = m.get("cpu_cores", m.get("cores"))
    device = str(m.get("device", "cpu"))
    parts = ["CPU only" if device == "cpu" else device]
    if cores is not None:
        parts.append(f"{cores} cores" if device == "cpu" else f"{cores} CPU cores")
    if m.get("threads") is not None:
        parts.append(f"{m['threads']} thread" + ("s" if m["threads"] != 1 else ""))
    if m.get("torch"):
        parts.append(f"torch {m['torch']}")
    return ", ".join(parts)


def provenance_lines(doc: dict, name: str | None = None) -> list[str]:
    """Markdown list items: the results file (`name`, or the one `doc` came from), command, commit, machine."""
    name = name or doc.get("out") or f"{doc.get('benchmark', '?')}.json"
    return [
        f"- results file: `eval/results/{name}`",
        f"- command: `{doc.get('command', '')}`",
        f"- commit: `{commit_of(doc)}`, {doc.get('date', '?')}",
        f"- machine: {machine_of(doc)}",
    ]


def section(title: str, about: str, doc: dict, details: list[str], body: list[str]) -> str:
    """A script's `markdown(doc)`: its title, what it measures, where the figures come from (the provenance
    items, then `details`: more list items), then `body` (captions and tables)."""
    return "\n".join([f"# {title}", "", about, "", *provenance_lines(doc), *details, "", *body, ""])


def markdown_table(columns: list[str] | tuple[str, ...], rows: list[list[str]], left: int = 1) -> list[str]:
    """A Markdown table: the first `left` columns left-aligned, the others right-aligned."""
    align = ("---" if i < left else "---:" for i in range(len(columns)))
    lines = ["| " + " | ".join(columns) + " |", "|" + "|".join(align) + "|"]
    lines += ["| " + " | ".join(str(c).replace("|", "\\|") for c in row) + " |" for row in rows]
    return lines
