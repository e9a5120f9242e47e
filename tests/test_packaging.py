"""Packaging: one source of truth for dependencies, the two-command README, CI."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def _names(reqs):
    return {re.split(r"[<>=!~\[ ;]", r.strip(), maxsplit=1)[0].lower() for r in reqs}


def test_environment_yml_matches_pyproject():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    wanted = _names(project["dependencies"])
    for extra in ("notebook", "test", "docs"):
        wanted |= _names(project["optional-dependencies"][extra])
    env = yaml.safe_load((ROOT / "environment.yml").read_text())
    assert env["channels"] == ["conda-forge"]
    deps = env["dependencies"]
    conda = {d for d in deps if isinstance(d, str)}
    pip = [d for d in deps if isinstance(d, dict)][0]["pip"]
    assert pip == ["-e .[notebook,test,docs]"]
    names = _names(conda) - {"python", "pip"}
    assert names == wanted, f"environment.yml {sorted(names ^ wanted)} differ from pyproject"
    assert any(d.startswith("python>=3.11") for d in conda)


def test_numpy_not_pinned_above_what_python_3_11_gets():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["requires-python"] == ">=3.11"
    numpy = [d for d in project["dependencies"] if d.startswith("numpy")][0]
    assert not re.search(r">=\s*2\.[5-9]", numpy)


def test_readme_quick_start_is_two_commands():
    text = (ROOT / "README.md").read_text()
    section = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    block = re.findall(r"```\n(.*?)```", section, flags=re.S)[0]
    commands = [line for line in block.splitlines() if line.strip()]
    assert commands == ["./adcpkit.sh demo", "./adcpkit.sh test"]


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text()
    lines = [ln for ln in ci.splitlines() if ln.strip() and not ln.startswith("#")]
    assert any("./adcpkit.sh test" in ln for ln in lines)
    assert (ROOT / ".ci" / "run").stat().st_mode & 0o111


def test_layout():
    for name in ("notebooks", "adcpkit", "tests", "data/sample", "environment.yml", "README.md",
                 "pyproject.toml", "docs/data-model.md", "adcpkit.sh"):
        assert (ROOT / name).exists(), name


def test_every_package_is_in_the_wheel():
    """pyproject lists packages explicitly (the sample and notebook folders are mapped in); every
    folder of adcpkit/ with an ``__init__.py`` must be among them, or the wheel lacks it."""
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "adcpkit").rglob("__init__.py")}
    assert found - listed == set(), f"missing from [tool.setuptools] packages: {sorted(found - listed)}"
