"""The ``>>>`` examples in the docstrings run, module by module (``python -m pytest`` runs
them; an example marked ``# doctest: +SKIP`` says in its docstring why it is not run)."""

import doctest
import importlib
import pkgutil

import pytest

PACKAGES = ("tourplan", "formulations", "tourplan_launcher")
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def modules() -> list[str]:
    """Every module of the packages, but the ``__main__`` ones (importing them runs them)."""
    names = []
    for pkg_name in PACKAGES:
        pkg = importlib.import_module(pkg_name)
        names.append(pkg_name)
        for info in pkgutil.walk_packages(pkg.__path__, pkg_name + "."):
            if info.name.rpartition(".")[2] != "__main__":
                names.append(info.name)
    return sorted(names)


MODULES = modules()


def _doctests(name: str) -> list[doctest.DocTest]:
    module = importlib.import_module(name)
    # only the module's own objects (not the ones it imports from elsewhere)
    return [t for t in doctest.DocTestFinder(exclude_empty=True).find(module) if t.examples]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # an example that writes files writes them here
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    report = []
    for test in _doctests(name):
        runner.run(test, out=report.append)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, "".join(report)


def test_the_examples_are_found():
    """Guard against a finder that silently finds nothing (then every test above passes)."""
    counts = {name: sum(len(t.examples) for t in _doctests(name)) for name in MODULES}
    assert sum(counts.values()) >= 10, counts
    for name in ("tourplan", "tourplan.instance", "tourplan.deadline", "tourplan.results"):
        assert counts[name] > 0, name
