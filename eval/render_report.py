"""The benchmark report and the README's headline figures, rendered from the results files.

    python eval/render_report.py            # rewrite docs/benchmarks.md and the README's headline table
    python eval/render_report.py --check    # exit 1 (naming the file) if either differs from what it would write

Reads every `eval/results/*.json` (each benchmark script writes one: its command, commit, date, machine and
figures) and writes `docs/benchmarks.md`: one section per results file, with its provenance and its tables
(the benchmark script's own `markdown(doc)` where it has one) and the plots the script left under
`eval/figures/`; then a list of the benchmark scripts that write no results file yet, with what each
measures and how it is called. In `README.md` it replaces what lies between `<!-- figures:begin -->` and
`<!-- figures:end -->` with one table of the current figures, each with the command behind it. A missing
results file leaves its rows and section out. The output depends on the files only (no clock, no absolute
paths), so `--check` can compare it with what is committed.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import inspect
import json
import shlex
import sys
from collections.abc import Callable
from pathlib import Path

EVAL = Path(__file__).resolve().parent
ROOT = EVAL.parent
RESULTS = EVAL / "results"
README = ROOT / "README.md"
REPORT = ROOT / "docs" / "benchmarks.md"
BEGIN, END = "<!-- figures:begin -->", "<!-- figures:end -->"
PLOTS = {
    "sequences": (("sequences_memory.png", "map memory against distance"), ("sequences_time.png", "time per frame"))
}
METHOD_NAMES = {"nfslam": "nfslam", "kiss-icp": "KISS-ICP", "icp": "ICP"}

NOT_BENCHMARKS = {"render_report.py", "provenance.py"}  # eval/*.py that write no results file by design

if str(EVAL) not in sys.path:  # the benchmark scripts, for their markdown() renderers
    sys.path.insert(0, str(EVAL))

from provenance import machine_of, provenance_lines  # noqa: E402  (eval/ is on the path now)

# -- provenance ---------------------------------------------------------------------------------------------


SUBSET_OPTIONS = ("--cells", "--mesh-cells", "--mesh-seeds")  # what an `--update` run chose for its cells


def benchmark_command(doc: dict) -> str:
    """The command that reproduces the whole results file: a file grown with `--update` runs (some cells
    at a time, some meshes over several mapping seeds, which each mesh row says) is reproduced by the
    same command without `--update` and the options that chose those cells and seeds."""
    words = shlex.split(doc.get("command", ""))
    if "--update" not in words:
        return doc.get("command", "")
    out: list[str] = []
    skip = False
    for w in words:
        if skip:
            skip = False
        elif w in SUBSET_OPTIONS:
            skip = True
        elif w != "--update" and not w.startswith(tuple(f"{o}=" for o in SUBSET_OPTIONS)):
            out.append(w)
    return shlex.join(out)


# -- sections of docs/benchmarks.md -------------------------------------------------------------------------


def script_markdown(benchmark: str) -> Callable[[dict], str] | None:
    """`markdown(doc)` of eval/bench_<benchmark>.py (or eval/<benchmark>.py), if it has one."""
    module = next((m for m in (f"bench_{benchmark}", benchmark) if (EVAL / f"{m}.py").is_file()), None)
    if module is None or f"{module}.py" in NOT_BENCHMARKS:
        return None
    return getattr(importlib.import_module(module), "markdown", None)


def adapted(text: str, name: str, doc: dict) -> list[str]:
    """A script's own report as a section of this one: headings one level down, its 'rendered by' line
    replaced by the results file's name, its own image links left out (linked below where they exist)."""
    lines = []
    for line in text.rstrip().splitlines():
        if line.startswith("Rendered from "):
            lines.append(f"Results file: `eval/results/{name}`.")
        elif line.startswith("!["):
            continue
        else:
            lines.append("#" + line if line.startswith("#") else line)
    while lines and not lines[-1].strip():
        lines.pop()
    return lines


def fps_section(doc: dict, name: str) -> list[str]:
    lines = [
        "## Whole-loop speed on KITTI 00 tiny",
        "",
        "SLAM (track + map) over the 25 real scans of KITTI 00 tiny (SemanticKITTI poses as reference), the "
        "variants alternating in one process so that they see the same machine state.",
        "",
        *provenance_lines(doc, name),
        "",
        "| variant | runs | fps (track + map), median | range | fps (wall, start-up included), median "
        "| ATE m | flagged |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for variant, r in doc.get("results", {}).items():
        runs = r.get("runs", [])
        fps = [x["fps"] for x in runs] or [r["fps_median"]]
        ate = sorted(x["ate_m"] for x in runs)
        lines.append(
            f"| {variant} | {len(runs)} | {r['fps_median']:.2f} | {min(fps):.2f}–{max(fps):.2f} | "
            f"{r['wall_fps_median']:.2f} | {ate[len(ate) // 2]:.4f} | {max((x['flagged'] for x in runs), default=0)} |"
        )
    return lines


def generic_section(doc: dict, name: str) -> list[str]:
    title = doc.get("benchmark", Path(name).stem)
    return [f"## {title}", "", *provenance_lines(doc, name), "", "(No renderer for this results file: read the JSON.)"]


def section(doc: dict, name: str, figures_dir: Path) -> list[str]:
    benchmark = doc.get("benchmark", Path(name).stem)
    renderer = None if benchmark == "fps" else script_markdown(benchmark)
    if benchmark == "fps":
        lines = fps_section(doc, name)
    elif renderer is not None:
        lines = adapted(renderer({**doc, "out": name}), name, doc)
    else:
        lines = generic_section(doc, name)
    plots = [(f, alt) for f, alt in PLOTS.get(benchmark, ()) if (figures_dir / f).is_file()]
    if plots:
        lines += ["", " ".join(f"![{alt}](../eval/figures/{f})" for f, alt in plots)]
    return lines


def script_usage(path: Path) -> tuple[str, list[str]]:
    """A benchmark script's docstring: its first line (what it measures) and its usage lines."""
    doc = ast.get_docstring(ast.parse(path.read_text())) or ""
    lines = inspect.cleandoc(doc).splitlines()
    first = " ".join(next(iter(inspect.cleandoc(doc).split("\n\n")), "").split())
    usage: list[str] = []
    for line in lines[1:]:
        text = line.strip()
        at = text.find(f"python eval/{path.name}")
        if at >= 0:
            usage.append(text[at:])
        elif usage and text.startswith("[") and line.startswith(" "):  # a wrapped usage line
            usage[-1] += " " + text
    return first, usage


def scripts_section(eval_dir: Path, benchmarks: set[str]) -> list[str]:
    scripts = [
        p
        for p in sorted(eval_dir.glob("*.py"))
        if p.name not in NOT_BENCHMARKS and p.stem.removeprefix("bench_") not in benchmarks
    ]
    if not scripts:
        return []
    lines = [
        "## Benchmarks without a results file",
        "",
        "No results file in `eval/results/` comes from these scripts, so none of their figures is quoted here. "
        "What each measures, and how it is run:",
    ]
    for p in scripts:
        what, usage = script_usage(p)
        lines += ["", f"### `eval/{p.name}`", "", what]
        if usage:
            lines += ["", "```", *usage, "```"]
    return lines


# -- the README's headline table ----------------------------------------------------------------------------


def fps_variants(doc: dict) -> tuple[str, dict, dict | None]:
    """(preset, its figures, the search-off variant's figures or None)."""
    results = doc.get("results", {})
    other = doc.get("baseline", {}).get("variant")
    main = next(k for k in results if not k.endswith(", search off") and k != other)
    return main, results[main], results.get(f"{main}, search off")


def median(values: list[float]) -> float:
    s = sorted(values)
    return s[len(s) // 2] if len(s) % 2 else 0.5 * (s[len(s) // 2 - 1] + s[len(s) // 2])


def rows_kitti_tiny(docs: dict[str, dict]) -> list[tuple[str, str, str, str]]:
    fps, motion = docs.get("fps"), docs.get("motion")
    kitti1 = next((c for c in (motion or {}).get("cells", []) if c["cell"] == "kitti1" and "skipped" not in c), None)
    if fps is None and kitti1 is None:
        return []
    figures, commands, machines = [], [], []
    if fps is not None:
        _, main, off = fps_variants(fps)
        figures.append(f"nfslam ATE {median([r['ate_m'] for r in main['runs']]):.3f} m")
    if kitti1 is not None:
        if fps is None:
            figures.append(f"nfslam ATE {kitti1['nfslam_ate_m']:.3f} m")
        figures.append(f"KISS-ICP ATE {kitti1['kiss_ate_m']:.3f} m")
    if fps is not None:
        speed = f"nfslam {main['fps_median']:.2f} fps (track + map, median of {len(main['runs'])} runs"
        speed += f"; {off['fps_median']:.2f} with the pose search off" if off else ""
        base = fps.get("baseline")
        speed += f"; {base['fps_ratio']:.2f}× the fps of {base['commit']} in the same runs)" if base else ")"
        figures.append(speed)
        commands.append(f"`{fps.get('command', '')}`")
        machines.append(machine_of(fps))
    else:
        figures.append(f"nfslam {kitti1['nfslam_fps']:.2f} fps (track + map)")
    if kitti1 is not None:
        kiss_command = shlex.split(benchmark_command(motion))[:2] + ["--cells", "kitti1"]
        commands.append(f"`{shlex.join(kiss_command)}`" + (" (KISS-ICP)" if fps is not None else ""))
        if fps is None:
            machines.append(machine_of(motion))
    preset = fps_variants(fps)[0] if fps is not None else motion.get("preset", "kitti")
    what = f"KITTI 00 tiny: 25 real scans, `{preset}` preset"
    return [(what, "; ".join(figures), "; ".join(machines) or machine_of(motion), ", ".join(commands))]


def rows_motion(docs: dict[str, dict]) -> list[tuple[str, str, str, str]]:
    doc = docs.get("motion")
    if doc is None:
        return []
    cells = [c for c in doc.get("cells", []) if "skipped" not in c]
    passed = [c["cell"] for c in cells if c["verdict"] == "PASS"]
    flagged = [c["cell"] for c in cells if c["verdict"] == "FLAGGED"]
    failed = [c["cell"] for c in cells if c["verdict"] == "FAIL"]
    result = f"{len(passed)} of {len(cells)} cells pass (ATE ≤ KISS-ICP's, no frame silently lost)"
    if flagged:
        result += f"; flagged: {', '.join(flagged)}"
    if failed:
        result += f"; fail: {', '.join(failed)}"
    skipped = len(doc.get("cells", [])) - len(cells)
    if skipped:
        result += f"; {skipped} skipped"
    meshes = [c["mesh"] for c in cells if "mesh" in c and "skipped" not in c["mesh"]]
    if meshes:
        c_l1 = [m["c_l1_ratio"] for m in meshes]
        f = [m["f_ratio"] for m in meshes]
        result += (
            f"; on {len(meshes)} of them the mesh from nfslam's poses scores C-L1 ×{min(c_l1):.2f}–{max(c_l1):.2f} "
            f"and F ×{min(f):.2f}–{max(f):.2f} of the mesh from ground-truth poses{seeds_note(meshes)}"
        )
    what = "motion robustness: yaw rate, speed, vibration, grade, skipped scans, gaps, motion distortion, a stop"
    return [(what, result, machine_of(doc), f"`{benchmark_command(doc)}`")]


def seeds_note(meshes: list[dict]) -> str:
    """What the mesh figures are over: ", means of N mapping seeds" where each of `meshes` is such a mean
    (`bench_sequences.mesh_pair`), a count of those that are where only some are, nothing for single draws
    (a 10 % bound read on one draw means less than on a mean, so the row says which it is)."""
    counts = [len(m["seeds"]) for m in meshes if "seeds" in m]
    if not counts:
        return ""
    seeds = f"{min(counts)}" if min(counts) == max(counts) else f"{min(counts)}–{max(counts)}"
    if len(counts) == len(meshes):
        return f", means of {seeds} mapping seeds"
    return f" ({len(counts)} of the {len(meshes)} means of {seeds} mapping seeds, the others one draw)"


def distance(metres: float) -> str:
    return f"{metres / 1000:.2f} km" if metres >= 1000 else f"{metres:.0f} m"


def folded(what: str, parts: list[str], machine: str, commands: list[str]) -> list[tuple[str, str, str, str]]:
    """One headline row for several sequences: their figures one after another, each command once."""
    if not parts:
        return []
    unique = list(dict.fromkeys(commands))
    return [(what, "<br>".join(parts), machine, ", ".join(f"`{c}`" for c in unique))]


def rows_sequences(docs: dict[str, dict]) -> list[tuple[str, str, str, str]]:
    """The full-length runs in one row and their mesh cuts in another, sequence by sequence. Each record is
    measured on its own (the file keeps the others'), so the row names the commands that reproduce them
    rather than the last command that wrote the file."""
    doc = docs.get("sequences")
    if doc is None:
        return []
    machine = machine_of(doc)
    records = doc.get("records", [])
    command = lambda r: f"python eval/bench_sequences.py --seqs {r['seq']}"  # noqa: E731
    runs = []
    for r in records:
        n = r["nfslam"]
        order = sorted(
            r["ate_m"], key=lambda m: (m != "nfslam", list(METHOD_NAMES).index(m) if m in METHOD_NAMES else 9)
        )
        ates = ", ".join(f"{METHOD_NAMES.get(m, m)} {r['ate_m'][m]:.3f} m" for m in order)
        result = f"{r['seq']} ({r['frames']} frames, {distance(n['distance_m'])}): ATE {ates}; "
        result += f"nfslam {n['fps']:.2f} fps, {n['flagged']} flagged"
        if n.get("peak_rss_mib") is not None:
            result += f", peak RSS {n['peak_rss_mib'] / 1024:.2f} GiB"
        result += f", map {n['map_mib_final']:.0f} MiB ({n['map_mib_per_100m']:.1f} MiB per 100 m)"
        runs.append(result)
    rows = folded(
        "simulated KITTI sequences along their real trajectories", runs, machine, [command(r) for r in records]
    )
    from bench_sequences import MESH_RECORDS  # a record's mesh pairs: on the cut, over the whole sequence

    pairs = [(r, r[key], key) for r in records for key in MESH_RECORDS if key in r]
    meshes = []
    for r, m, key in pairs:
        span = f"frames {m['frames']}" + (" (the whole sequence)" if key == "mesh_full" else "")
        meshes.append(
            f"{r['seq']} {span}: C-L1 {100 * m['own']['chamfer_l1']:.1f} vs "
            f"{100 * m['gt']['chamfer_l1']:.1f} cm (×{m['c_l1_ratio']:.2f}), F-score {m['own']['fscore']:.1f} vs "
            f"{m['gt']['fscore']:.1f} % (×{m['f_ratio']:.2f})" + seeds_note([m])
        )
    what = "simulated KITTI sequences: mesh from nfslam's poses vs from ground-truth poses"
    rows += folded(what, meshes, machine, [m.get("command", command(r)) for r, m, _ in pairs])
    return rows


def rows_loops(docs: dict[str, dict]) -> list[tuple[str, str, str, str]]:
    doc = docs.get("loops")
    if doc is None:
        return []
    records = doc.get("records", [])
    lines = []
    for r in records:
        parts = []
        for m, f in r["methods"].items():
            parts.append(
                f"{METHOD_NAMES.get(m, m)} {f['ate_odometry_m']:.3f} → {f['ate_closed_m']:.3f} m "
                f"({f['accepted']} loops, {f['false']} false)"
            )
        cost = r["methods"].get("nfslam") or next(iter(r["methods"].values()))
        share = 100.0 * cost["loop_ms_per_frame"] / max(cost["run_ms_per_frame"], 1e-9)
        lines.append(
            f"{r['seq']} ({r['frames']} frames): " + ", ".join(parts)
            + f"; loop closer {cost['loop_ms_per_frame']:.1f} ms per frame ({share:.1f} % of nfslam's frame time)"
        )  # fmt: skip
    what = "loop closure (`nfslam close-loops`) on simulated KITTI, ATE odometry → with loop closure"
    commands = [f"python eval/bench_loops.py --seqs {r['seq']}" for r in records]
    return folded(what, lines, machine_of(doc), commands)


def rows_mapping_table(docs: dict[str, dict]) -> list[tuple[str, str, str, str]]:
    doc = docs.get("mapping_table")
    if doc is None:
        return []
    from bench_mapping_table import table_title, tables_of  # the section's own titles, old files included

    rows = []
    for t in tables_of(doc):
        what = f"mapping table (`compare --mapping`, the paper's Table II) on {table_title(t)}"
        parts = [f"{r['method']} {r['cl1_cm']:.1f} cm / {r['fscore_percent']:.1f} %" for r in t["rows"] if r["cl1_cm"]]
        result = "C-L1 / F-score: " + ", ".join(parts)
        rows.append((what, result, machine_of(doc), f"`{t.get('command', doc.get('command', ''))}`"))
    return rows


def rows_revisit(docs: dict[str, dict]) -> list[tuple[str, str, str, str]]:
    doc = docs.get("revisit")
    if doc is None:
        return []
    before, after = doc["passes"]["first_pass"], doc["passes"]["after"]
    street = doc["street"]
    what = (
        f"the town's revisited street (frames {street['revisit'][0]}–{street['revisit'][1]} drive frames "
        f"{street['visited'][0]}–{street['visited'][1]} again), `{doc['preset']}` preset, mesh without alignment"
    )
    result = (
        f"before the revisit C-L1 {before['cl1_cm']:.2f} cm, F {before['fscore_percent']:.1f} %; after it (loop "
        f"closure, followed mesh) C-L1 {after['cl1_cm']:.2f} cm, F {after['fscore_percent']:.1f} %; ATE "
        f"{after['ate_m']:.3f} m (odometry {after['ate_odometry_m']:.3f} m)"
    )
    return [(what, result, machine_of(doc), f"`{doc.get('command', '')}`")]


def rows_profile(docs: dict[str, dict]) -> list[tuple[str, str, str, str]]:
    doc = docs.get("profile")
    if doc is None:
        return []
    from bench_profile import checkpoint_share, group_ms  # the profile table's own stage groups and share

    parts = []
    for name, fig in doc["sequences"].items():
        track, mapping = group_ms(fig, ("track_",)), group_ms(fig, ("map_",))
        checkpoints = ""
        if fig["checkpoints"]:
            checkpoints = (
                f"; {fig['checkpoints']} checkpoints, {checkpoint_share(fig):.1f} % of the time, "
                f"the last {fig['checkpoint_mib']:.0f} MiB"
            )
        shell = ""
        if "cli" in fig:
            shell = f"; `nfslam run` from the shell {fig['cli']['fps']:.2f} fps, {fig['cli']['wall_s']:.1f} s"
        parts.append(
            f"{name} ({fig['frames']} frames): {fig['frame_ms']:.0f} ms per frame, {fig['fps']:.2f} fps "
            f"({fig['wall_fps']:.2f} with the run's start-up{shell}; track {track:.0f} ms, map {mapping:.0f} ms"
            f"{checkpoints}; peak RSS {fig['peak_rss_mib']:.0f} MiB)"
        )
    gpu = " GPU (`--device cuda`): unmeasured." if doc.get("machine", {}).get("device") == "cpu" else ""
    what = f"whole-loop profile, `{doc['preset']}` preset (`nfslam run`'s loop, CPU)"
    return [(what, "; ".join(parts) + "." + gpu, machine_of(doc), f"`{doc.get('command', '')}`")]


def headline(docs: dict[str, dict]) -> list[str]:
    rows = rows_kitti_tiny(docs) + rows_profile(docs) + rows_motion(docs) + rows_sequences(docs)
    rows += rows_loops(docs) + rows_revisit(docs) + rows_mapping_table(docs)
    lines = ["| benchmark | figures | measured on | command |", "|---|---|---|---|"]
    lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in rows]
    if not rows:
        lines = ["No results files yet."]
    return lines


# -- the whole ----------------------------------------------------------------------------------------------


def load(results_dir: Path) -> dict[str, tuple[str, dict]]:
    """benchmark name -> (file name, document), for every results file, in file-name order."""
    out = {}
    for path in sorted(results_dir.glob("*.json")):
        doc = json.loads(path.read_text())
        out[doc.get("benchmark", path.stem)] = (path.name, doc)
    return out


def replace_between_markers(readme_text: str, block: list[str]) -> str:
    start, end = readme_text.find(BEGIN), readme_text.find(END)
    if start < 0 or end < start:
        raise ValueError(f"README has no {BEGIN} ... {END} block")
    return readme_text[: start + len(BEGIN)] + "\n" + "\n".join(block) + "\n" + readme_text[end:]


def render(results_dir: Path, readme_text: str, eval_dir: Path | None = None) -> tuple[str, str]:
    """(the README with its headline table re-rendered, the text of docs/benchmarks.md) for the results
    files in `results_dir`; plots are looked for in its sibling `figures/`, benchmark scripts in `eval_dir`
    (default: its parent)."""
    results_dir = Path(results_dir)
    eval_dir = results_dir.parent if eval_dir is None else Path(eval_dir)
    loaded = load(results_dir)
    docs = {name: doc for name, (_, doc) in loaded.items()}
    table = headline(docs)
    report = [
        "# Benchmarks",
        "",
        "Rendered by `python eval/render_report.py` from the results files in `eval/results/`; do not edit by "
        "hand (`python eval/render_report.py --check` says whether it is up to date). Each benchmark script "
        "writes its results file; each section below names the command, commit, date and machine behind it.",
        "",
        "## Headline figures",
        "",
        *table,
    ]
    for name, doc in loaded.values():
        report += ["", *section(doc, name, results_dir.parent / "figures")]
    scripts = scripts_section(eval_dir, set(loaded))
    if scripts:
        report += ["", *scripts]
    return replace_between_markers(readme_text, table), "\n".join(report).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="only compare; exit 1 if a file is out of date")
    args = parser.parse_args(argv)
    readme_text, report_text = render(RESULTS, README.read_text(), EVAL)
    targets = ((README, readme_text), (REPORT, report_text))
    if args.check:
        stale = [p for p, text in targets if not p.is_file() or p.read_text() != text]
        for p in stale:
            print(f"stale: {p.relative_to(ROOT)} (run python eval/render_report.py)")
        return 1 if stale else 0
    for p, text in targets:
        if not p.is_file() or p.read_text() != text:
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(text)
            print(f"wrote {p.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
