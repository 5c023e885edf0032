"""A non-editable install (what `pip install .` or a wheel puts on a machine) works without the checkout:
it holds every module and preset, and `nfslam run -c kitti` runs from another folder."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
import yaml

from nfslam.results import to_plain
from nfslam.runconfig import config_dict, load_run_config

CHECKOUT = Path(__file__).resolve().parents[1]
# What the build reads; copied so that building leaves no build/ or *.egg-info in the checkout.
SOURCES = ("pyproject.toml", "README.md", "src", "configs")
# Far fewer iterations than the kitti preset's 30, so three frames take seconds, not a minute.
ITERS = 3


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The project built from a copy of its sources and installed into a bare folder (no dependencies: the
    test's interpreter has them), offline."""
    work = tmp_path_factory.mktemp("install")
    source = work / "source"
    source.mkdir()
    for name in SOURCES:
        src = CHECKOUT / name
        if src.is_dir():
            shutil.copytree(src, source / name, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        else:
            shutil.copy(src, source / name)
    target = work / "site"
    pip = [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation", "--no-index"]
    done = subprocess.run([*pip, "--target", str(target), str(source)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return target


def _isolated(target: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    """`python -S ARGS` seeing only the installed copy and the dependencies: without `site`, no .pth file
    runs, so the checkout's editable install (src/ and configs/ of this repository) is out of reach."""
    deps = dict.fromkeys([sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]])
    env = {**os.environ, "COLUMNS": "200", "PYTHONPATH": os.pathsep.join([str(target), *deps])}
    return subprocess.run([sys.executable, "-S", *args], capture_output=True, text=True, cwd=cwd, env=env, timeout=300)


def _files(folder: Path, pattern: str) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob(pattern) if "__pycache__" not in p.parts}


def test_the_install_holds_every_module_and_preset(installed: Path) -> None:
    package = installed / "nfslam"
    assert _files(package, "*.py") == _files(CHECKOUT / "src" / "nfslam", "*.py") | {"configs/__init__.py"}
    assert _files(package / "configs", "*.yaml") == _files(CHECKOUT / "configs", "*.yaml")
    assert _files(package / "semantics", "*.yaml") == _files(CHECKOUT / "src" / "nfslam" / "semantics", "*.yaml")


def test_installed_nfslam_runs_a_preset_from_another_folder(installed: Path, kitti_tiny: Path, tmp_path: Path) -> None:
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    probe = "import nfslam, nfslam.runconfig as r; print(nfslam.__file__); print(r.resolve_config_path('kitti'))"
    where = _isolated(installed, "-c", probe, cwd=elsewhere)
    assert where.returncode == 0, where.stderr
    module, preset = map(Path, where.stdout.split())
    assert module.is_relative_to(installed) and preset == installed / "nfslam" / "configs" / "kitti.yaml"

    args = ["run", "-c", "kitti", "--frames", "0:3", "--iters", str(ITERS), "--root", str(kitti_tiny)]
    result = _isolated(installed, "-m", "nfslam", *args, cwd=elsewhere)
    assert result.returncode == 0, result.stderr
    info = yaml.safe_load((elsewhere / "results" / "kitti-00-nfslam" / "run.yaml").read_text())
    assert info["status"] == "complete" and info["frames_done"] == 3
    # the kitti preset, read from the installed copy, is what the run used
    assert info["config"] == to_plain(config_dict(load_run_config("kitti", {"mapping": {"iters": ITERS}})))
