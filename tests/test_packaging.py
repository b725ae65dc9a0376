"""A plain (non-editable) install carries every subpackage and the URDF files."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_wheel_holds_every_module_and_the_urdfs(tmp_path):
    # build from a clean copy: a stale build/ folder would hide a package missing from pyproject
    source = tmp_path / "src"
    anywhere = shutil.ignore_patterns("build", "*.egg-info", ".venv", "venv", ".git", "__pycache__")

    def ignore(folder: str, names: list[str]) -> set[str]:
        at_root = {"notebooks", "exercises"} & set(names) if Path(folder) == ROOT else set()
        return set(anywhere(folder, names)) | at_root  # lesson_lib/grading/exercises/ is a package: kept

    shutil.copytree(ROOT, source, ignore=ignore)
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(source), "--no-deps", "-q", "-w", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    wheel = next(tmp_path.glob("lesson_lib-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    sources = {p.relative_to(ROOT).as_posix() for p in (ROOT / "lesson_lib").rglob("*.py")}
    missing = sorted(s for s in sources if s not in names)
    assert not missing, f"the wheel lacks {missing}"
    for urdf in ("prr_arm.urdf", "prr_arm_catcher.urdf", "ball.urdf"):
        assert f"lesson_lib/urdf/{urdf}" in names
