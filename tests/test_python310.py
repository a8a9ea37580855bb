"""Python 3.10 (the oldest setup.cfg names) has no ``tomllib``: the package reads TOML
with the ``tomli`` backport there. The machine's dependencies (numpy, pyFFTW ...) may
exist for one Python only, so these tests check what can be checked without them: the
fallback itself, every module's syntax on a real 3.10 interpreter when one is found,
and the scene loader (standard library and tomli only) running on it."""
import glob
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]


def _python310():
    """A working 3.10 interpreter (pyenv shims exist for versions that are not active)."""
    candidates = sorted(glob.glob(os.path.expanduser("~/.pyenv/versions/3.10*/bin/python3.10")))
    candidates += [p for p in [shutil.which("python3.10")] if p]
    for exe in candidates:
        try:
            r = subprocess.run([exe, "-c", "import sys; print(sys.version_info[:2])"],
                               capture_output=True, text=True, timeout=30)
        except OSError:
            continue
        if r.returncode == 0 and r.stdout.strip() == "(3, 10)":
            return exe
    return None


def test_tomli_is_used_where_tomllib_is_missing(tmp_path):
    """A fresh interpreter in which ``import tomllib`` fails, as on 3.10: scenes and
    sweep files still load, through tomli."""
    pytest.importorskip("tomli")
    code = (
        "import sys; sys.modules['tomllib'] = None\n"
        "import spectralcells, spectralcells.sweep\n"
        "from spectralcells._toml import tomllib\n"
        "assert tomllib.__name__ == 'tomli', tomllib\n"
        "s = spectralcells.load('runs/quickstart.toml', ['model.alpha=0.2'])\n"
        "assert s.model.alpha == 0.2\n"
        "try:\n"
        "    spectralcells.loads('[time')\n"
        "except spectralcells.SceneError as e:\n"
        "    print('refused:', e)\n"
        "print('ok')\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "refused: scene is not valid TOML" in r.stdout and r.stdout.endswith("ok\n")


def test_setup_cfg_installs_tomli_below_311():
    text = (ROOT / "setup.cfg").read_text()
    assert 'tomli>=1.1; python_version<"3.11"' in text
    assert "python_requires = >=3.10" in text


@pytest.fixture(scope="module")
def py310(tmp_path_factory):
    exe = _python310()
    if exe is None:
        pytest.skip("no Python 3.10 interpreter on this machine")
    tomli = pytest.importorskip("tomli")
    site = tmp_path_factory.mktemp("py310site")
    # the pure-Python sources of tomli only (its compiled modules are for this Python)
    shutil.copytree(Path(tomli.__file__).parent, site / "tomli",
                    ignore=lambda d, names: [n for n in names if not n.endswith(".py")])
    return exe, site


def test_every_module_compiles_on_python310(py310):
    exe, _ = py310
    files = sorted(str(p) for p in [*ROOT.glob("spectralcells/*.py"), *ROOT.glob("tests/*.py"),
                                    *ROOT.glob("validation/*.py")])
    code = ("import sys\nfor f in sys.argv[1:]:\n"
            "    compile(open(f, encoding='utf-8').read(), f, 'exec')\nprint('compiled', len(sys.argv) - 1)")
    r = subprocess.run([exe, "-c", code, *files], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"compiled {len(files)}"


def test_scenes_load_on_python310(py310):
    exe, site = py310
    code = ("import sys, glob\nimport spectralcells\n"
            "from spectralcells._toml import tomllib\n"
            "assert sys.version_info[:2] == (3, 10) and tomllib.__name__ == 'tomli'\n"
            "for f in sorted(glob.glob('runs/*.toml')):\n"
            "    spectralcells.load(f)\n"
            "print('loaded')\n")
    env = dict(os.environ, PYTHONPATH=f"{ROOT}{os.pathsep}{site}")
    env.pop("PYTHONHOME", None)
    r = subprocess.run([exe, "-B", "-c", code], cwd=ROOT, capture_output=True,
                       text=True, env=env)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "loaded"
