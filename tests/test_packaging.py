"""Packaging metadata: one version, and dependency bounds that .ci/run-min proves."""

from __future__ import annotations

import ast
import re
import subprocess
import sys

try:
    import tomllib
except ImportError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

import granclog

from tests.conftest import REPO, cli_env


def _pyproject() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))


def _name(req: str) -> str:
    """The normalized project name of a requirement string (``dask[distributed]>=1`` -> dask)."""
    return re.sub(r"[-_.]+", "-", re.match(r"\s*([A-Za-z0-9_.-]+)", req)[1]).lower()


def _lower_bound(req: str) -> str:
    m = re.search(r">=\s*([0-9][^,;\s]*)", req)
    assert m, f"{req!r} has no lower bound"
    return m[1]


def _pins() -> dict[str, str]:
    pins = {}
    for line in (REPO / ".ci" / "constraints-min.txt").read_text(encoding="utf-8").splitlines():
        m = re.match(r"\s*([A-Za-z0-9_.-]+)==(\S+)", line)
        if m:
            pins[_name(m[1])] = m[2]
    return pins


def test_version_has_one_source():
    project = _pyproject()["project"]
    assert "version" not in project, "pyproject.toml must not state a version of its own"
    assert "version" in project["dynamic"]
    dyn = _pyproject()["tool"]["setuptools"]["dynamic"]["version"]
    assert dyn == {"attr": "granclog.__version__"}
    # a plain string literal, so that setuptools reads it without importing granclog
    tree = ast.parse((REPO / "granclog" / "__init__.py").read_text(encoding="utf-8"))
    values = [n.value for n in tree.body if isinstance(n, ast.Assign)
              and any(isinstance(t, ast.Name) and t.id == "__version__" for t in n.targets)]
    assert len(values) == 1 and isinstance(values[0], ast.Constant)
    assert values[0].value == granclog.__version__


def test_citation_version_matches():
    text = (REPO / "CITATION.cff").read_text(encoding="utf-8")
    versions = re.findall(r"^version:\s*['\"]?([^'\"\s]+)['\"]?\s*$", text, flags=re.M)
    assert versions == [granclog.__version__]


def test_import_stays_light():
    """``import granclog`` (and so reading its version) imports no numba, numpy or h5py."""
    code = ("import sys, granclog; granclog.__version__; "
            "print(sorted(m for m in ('numba', 'numpy', 'h5py', 'scipy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], env=cli_env(), capture_output=True,
                         text=True, timeout=60, check=True).stdout
    assert out.strip() == "[]"


def test_min_constraints_match_the_bounds():
    """Every dependency (and test extra, and the build's setuptools) has a lower bound,
    and .ci/constraints-min.txt pins exactly that bound."""
    data = _pyproject()
    reqs = list(data["project"]["dependencies"]) + list(data["project"]["optional-dependencies"]["test"])
    reqs += [r for r in data["build-system"]["requires"] if _name(r) == "setuptools"]
    pins = _pins()
    for req in reqs:
        names = [_name(req)]
        if names[0] == "dask" and "distributed" in req.split(";")[0]:
            names.append("distributed")  # dask[distributed] pins distributed to dask's version
        for name in names:
            assert name in pins, f"{name} is not pinned in .ci/constraints-min.txt"
            bound = _lower_bound(req)
            pin = pins[name]
            # a bound may leave trailing zeros off (scipy>=1.15 pins 1.15.0)
            assert pin.split(".")[:len(bound.split("."))] == bound.split(".") and \
                all(p == "0" for p in pin.split(".")[len(bound.split(".")):]), (req, pin)
