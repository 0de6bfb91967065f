"""``colcon build`` of the git-tracked tree gives the layout ``ros2 run`` relies on.

The package is copied (``git ls-files``, working-tree content) into a temporary workspace
and built there with the colcon from PyPI, once as a plain install and once with
``--symlink-install``. Checked: every executable of ``CONSOLE_SCRIPTS`` in setup.py is in
``install/adaptive_joint_ctrl/lib/adaptive_joint_ctrl/``; ``install/setup.bash`` puts the
prefix on ``AMENT_PREFIX_PATH``; ``ament_index_python`` then finds the share directory,
which holds the scenario files; an installed executable runs.
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from plant_sim.model import compiled_step_available

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "adaptive_joint_ctrl"
BUILD_TIMEOUT_S = 180
RUN_TIMEOUT_S = 60


def console_scripts() -> list[str]:
    """Executable names from the CONSOLE_SCRIPTS list of setup.py (parsed, not imported)."""
    tree = ast.parse((REPO / "setup.py").read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "CONSOLE_SCRIPTS" for t in node.targets):
            entries = ast.literal_eval(node.value)
            return [entry.split("=")[0].strip() for entry in entries]
    raise AssertionError("setup.py has no CONSOLE_SCRIPTS list")


def tracked_files() -> list[str]:
    result = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True,
                            check=True, timeout=RUN_TIMEOUT_S)
    return [name for name in result.stdout.decode().split("\0") if name]


def colcon_executable() -> str:
    beside_python = Path(sys.executable).parent / "colcon"
    found = str(beside_python) if beside_python.exists() else shutil.which("colcon")
    assert found, "colcon is not installed (it is pinned in requirements.txt)"
    return found


def clean_env() -> dict[str, str]:
    """The caller's environment without any ROS or colcon workspace already sourced."""
    env = dict(os.environ)
    for key in ("AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH", "PYTHONPATH", "CMAKE_PREFIX_PATH"):
        env.pop(key, None)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    return env


def build_workspace(root: Path, *extra_args: str) -> Path:
    """Copy the tracked files to ``root/src`` and colcon-build them; return the install."""
    source = root / "src" / PACKAGE
    for name in tracked_files():
        target = source / name
        target.parent.mkdir(parents=True, exist_ok=True)
        if (REPO / name).is_file():  # a tracked file may be deleted in the working tree
            shutil.copy2(REPO / name, target)
    command = [colcon_executable(), "--log-base", str(root / "log"), "build",
               "--base-paths", str(root / "src"), "--build-base", str(root / "build"),
               "--install-base", str(root / "install"), *extra_args]
    result = subprocess.run(command, cwd=root, env=clean_env(), capture_output=True,
                            text=True, timeout=BUILD_TIMEOUT_S)
    assert result.returncode == 0, f"colcon build failed:\n{result.stdout}\n{result.stderr}"
    return root / "install"


def sourced(install: Path, script: str, cwd: Path) -> subprocess.CompletedProcess:
    """Run ``script`` in bash after ``source install/setup.bash``."""
    return subprocess.run(
        ["bash", "-c", f"source {install / 'setup.bash'} && {script}"], cwd=cwd,
        env=clean_env(), capture_output=True, text=True, timeout=RUN_TIMEOUT_S)


@pytest.fixture(scope="module")
def install(tmp_path_factory) -> Path:
    return build_workspace(tmp_path_factory.mktemp("colcon_ws"))


def test_setup_py_names_executables():
    names = console_scripts()
    assert names and len(names) == len(set(names))


def assert_executables_installed(install: Path) -> None:
    lib = install / PACKAGE / "lib" / PACKAGE
    for name in console_scripts():
        path = lib / name
        assert path.is_file(), f"{name} missing from {lib}: {sorted(os.listdir(lib))}"
        assert os.access(path, os.X_OK), f"{path} is not executable"


def test_executables_in_lib_package_dir(install):
    assert_executables_installed(install)


def test_setup_bash_puts_prefix_on_ament_prefix_path(install):
    result = sourced(install, "echo $AMENT_PREFIX_PATH", install.parent)
    assert result.returncode == 0, result.stderr
    assert str(install / PACKAGE) in result.stdout.strip().split(os.pathsep)


def test_ament_index_finds_share_dir_with_scenarios(install, tmp_path):
    probe = ("from ament_index_python.packages import get_package_share_directory; "
             "import adaptive_joint_ctrl, plant_sim; "
             f"print(get_package_share_directory('{PACKAGE}')); "
             "print(adaptive_joint_ctrl.__file__); print(plant_sim.__file__)")
    result = sourced(install, f"{sys.executable} -c \"{probe}\"", tmp_path)
    assert result.returncode == 0, result.stderr
    share, ctrl_module, plant_module = result.stdout.strip().splitlines()
    assert Path(share) == install / PACKAGE / "share" / PACKAGE
    # Both Python packages come from the install, not from the source tree.
    for module in (ctrl_module, plant_module):
        assert Path(module).is_relative_to(install), module
    expected = {Path(n).name for n in tracked_files()
                if n.startswith("config/scenarios/") and n.endswith(".yaml")}
    installed = {p.name for p in (Path(share) / "config" / "scenarios").glob("*.yaml")}
    assert expected and installed == expected
    assert (Path(share) / "package.xml").is_file()


def test_installed_executable_runs(install, tmp_path):
    if not (REPO / "adaptive_joint_ctrl" / "tools" / "sim_cli.py").is_file():
        pytest.skip("adaptive_joint_ctrl/tools/sim_cli.py (adaptive-joint-sim) not written yet")
    exe = install / PACKAGE / "lib" / PACKAGE / "adaptive-joint-sim"
    result = sourced(install, f"{exe} --list", tmp_path)
    assert result.returncode == 0, result.stderr
    assert "sim4_all" in result.stdout and "sim1_p1" in result.stdout


def test_the_launch_file_is_installed(install):
    launch = install / PACKAGE / "share" / PACKAGE / "launch" / "arm.launch.py"
    assert launch.read_text(encoding="utf-8") == (REPO / "launch" / "arm.launch.py").read_text(
        encoding="utf-8")


def test_the_installed_bringup_runs_its_installed_siblings(install, tmp_path, domain_id):
    """``ros2 run adaptive_joint_ctrl adaptive-joint-run`` after ``colcon build``: the
    bring-up finds plant_sim and the others in lib/adaptive_joint_ctrl of the sourced
    install (AMENT_PREFIX_PATH), and the run completes."""
    lib = install / PACKAGE / "lib" / PACKAGE
    probe = ("from adaptive_joint_ctrl.bringup.supervision import executable; "
             "print(executable('plant_sim'))")
    found = sourced(install, f"{sys.executable} -c \"{probe}\"", tmp_path)
    assert found.returncode == 0, found.stderr
    assert Path(found.stdout.strip()) == lib / "plant_sim"
    out = tmp_path / "run"
    run = sourced(install, f"{lib / 'adaptive-joint-run'} sim1_p1 --duration 0.05 --no-bag "
                           f"--out {out} --timeout 60", tmp_path)
    assert run.returncode == 0, run.stdout + run.stderr
    assert (out / "metrics.json").is_file()


def test_symlink_install_builds(tmp_path):
    install = build_workspace(tmp_path, "--symlink-install")
    assert_executables_installed(install)
    result = sourced(install, f"{sys.executable} -c \"from ament_index_python.packages "
                              f"import get_package_share_directory as g; print(g('{PACKAGE}'))\"",
                     tmp_path)
    assert result.returncode == 0, result.stderr
    share = Path(result.stdout.strip())
    assert (share / "config" / "scenarios" / "sim4_all.yaml").is_file()


def compiled_step_of(install: Path, cwd: Path) -> str:
    """``plant_sim.model.compiled_step_available()`` and the module's path, as the
    install's environment sees them."""
    result = sourced(install, f"{sys.executable} -c \"import plant_sim.model as m; "
                              f"print(m.compiled_step_available(), m.__file__)\"", cwd)
    assert result.returncode == 0, result.stderr
    return result.stdout.strip()


@pytest.mark.skipif(not compiled_step_available(),
                    reason="this machine did not build plant_sim._puma_rk4 (no C compiler)")
@pytest.mark.parametrize("symlink", [False, True])
def test_colcon_builds_the_compiled_plant_step(install, tmp_path, symlink):
    """Where pip built the optional C step of the plant's RK4, colcon builds it too, in
    both layouts."""
    if symlink:
        install = build_workspace(tmp_path, "--symlink-install")
    available, module_file = compiled_step_of(install, tmp_path).split(" ")
    assert available == "True"
    assert str(install.parent) in module_file, module_file  # not this checkout's copy
