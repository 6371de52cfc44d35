"""The package metadata and the tested versions agree: pyproject.toml against constraints.txt."""

import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

from piars.extras import MissingExtraError, require

ROOT = Path(__file__).resolve().parents[1]


def _requirements() -> list[tuple[str, Requirement]]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    out = [("dependencies", Requirement(r)) for r in project["dependencies"]]
    for extra, reqs in project["optional-dependencies"].items():
        out += [(f"[{extra}]", Requirement(r)) for r in reqs]
    return out


def _pins() -> dict[str, Version]:
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, sep, version = line.partition("==")
        assert sep and version, f"constraints.txt: {line!r} is not an exact pin (name==version)"
        pins[canonicalize_name(name)] = Version(version)
    return pins


def test_every_dependency_is_pinned_and_every_pin_is_in_its_range():
    pins = _pins()
    requirements = _requirements()
    assert len(requirements) >= 15
    for where, req in requirements:
        name = canonicalize_name(req.name)
        assert name in pins, f"{where}: {req.name} has no pin in constraints.txt"
        assert req.specifier.contains(pins[name], prereleases=True), (
            f"{where}: {req} does not allow the tested {req.name}=={pins[name]}")
        assert req.specifier, f"{where}: {req.name} needs a tested lower bound"
    # the machines' torch is the CPU build: the pin must say so, or pip may fetch a CUDA one
    assert pins["torch"].local == "cpu"


def test_the_heavy_optional_parts_are_extras_not_core():
    core = {canonicalize_name(r.name) for where, r in _requirements() if where == "dependencies"}
    assert not {"ray", "onnx", "tensorboard"} & core
    assert "mujoco" in core and "torch" in core


def test_a_missing_extra_is_one_line_naming_what_to_install():
    with pytest.raises(MissingExtraError, match=r"^--feature needs the 'no_such_pkg_x' package, "
                                                r"which is not installed: pip install "
                                                r"'piars\[extra\]'$"):
        require("no_such_pkg_x", "extra", "--feature")


def test_license_file_is_the_apache_license():
    text = (ROOT / "LICENSE").read_text()
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert "END OF TERMS AND CONDITIONS" in text


def test_the_readme_install_reaches_the_index_that_serves_the_pinned_torch():
    # torch==X+cpu is on PyTorch's CPU wheel index only; a quickstart without it cannot install
    assert _pins()["torch"].local == "cpu"
    readme = (ROOT / "README.md").read_text()
    quickstart = readme[readme.index("## Quickstart"):]
    first_install = quickstart.index("pip install -c constraints.txt")
    index = quickstart.find("download.pytorch.org/whl/cpu")
    assert 0 <= index < first_install, "the quickstart installs torch's CPU build without its index"
