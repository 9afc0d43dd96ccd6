"""A colcon build of the package gives what `ros2 run eha <exe>` looks up."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
COLCON = Path(sys.executable).with_name("colcon")
EXES = ("plant_node", "controller_node", "load_node", "bag_recorder", "bag_player", "eha")


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    ws = tmp_path_factory.mktemp("ws")
    src = ws / "src" / "eha"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".venv", ".git", "build", "install", "log", "__pycache__", "*.egg-info", "bags"))
    env = {**os.environ, "AMENT_PREFIX_PATH": sys.prefix}
    listed = subprocess.run([str(COLCON), "list"], cwd=ws, env=env, capture_output=True, text=True,
                            check=True)
    assert "(ros.ament_python)" in listed.stdout, listed.stdout  # a ROS package, not plain Python
    subprocess.run([str(COLCON), "build"], cwd=ws, env=env, capture_output=True, text=True,
                   check=True)
    return ws / "install" / "eha"


def test_ros_run_would_find_the_executables(workspace):
    for exe in EXES:
        path = workspace / "lib" / "eha" / exe
        assert path.is_file() and os.access(path, os.X_OK), path
    assert (workspace / "share" / "ament_index" / "resource_index" / "packages" / "eha").is_file()
    assert (workspace / "share" / "eha" / "package.xml").is_file()
    assert (workspace / "share" / "eha" / "config" / "eha.yaml").is_file()


def test_installed_node_runs_from_the_workspace(workspace):
    """The workspace's plant_node starts with the installed config and refuses a bad value."""
    site = next((workspace / "lib").glob("python3*/site-packages"))
    env = {**os.environ, "AMENT_PREFIX_PATH": f"{workspace}{os.pathsep}{sys.prefix}",
           "PYTHONPATH": str(site)}
    r = subprocess.run([str(workspace / "lib" / "eha" / "plant_node"), "--ros-args", "-p", "rate:=-1.0"],
                       env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "rate=-1.0: must be > 0 Hz" in r.stderr
