"""The seed maps: the docstring of each seed package lists the seed's equations,
propositions, notes, tables and figures with the fully qualified symbol that
implements each, in backticks. Every such name must import, so the map cannot rot
when code moves, and no map may be empty."""

from __future__ import annotations

import importlib
import re

import pytest

#: The packages whose docstring maps a seed (add reachkit.control.hierarchical when its
#: map is written).
SEED_PACKAGES = ("reachkit.control.primitives", "reachkit.control.multiref")

DOTTED_NAME = re.compile(r"`([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)+)`")


def mapped_symbols(package: str) -> list[str]:
    """The backticked dotted names of `package`'s docstring, in order, without repeats."""
    docstring = importlib.import_module(package).__doc__ or ""
    return list(dict.fromkeys(DOTTED_NAME.findall(docstring)))


def resolve(dotted: str):
    """The object a fully qualified name denotes: the longest importable module prefix,
    then attributes. Raises ModuleNotFoundError or AttributeError."""
    parts = dotted.split(".")
    for split in range(len(parts), 0, -1):
        module_name = ".".join(parts[:split])
        try:
            target = importlib.import_module(module_name)
        except ModuleNotFoundError as error:
            if error.name is not None and not module_name.startswith(error.name):
                raise  # a module that exists failed to import one of its own imports
            continue
        for attribute in parts[split:]:
            target = getattr(target, attribute)
        return target
    raise ModuleNotFoundError(f"no module of {dotted!r} imports")


def _failure(name: str) -> str | None:
    try:
        resolve(name)
    except (ImportError, AttributeError) as error:
        return f"{name}: {type(error).__name__}: {error}"
    return None


def test_resolve_finds_modules_classes_and_methods_and_refuses_others():
    assert resolve("reachkit.control.primitives.primitive_set").__name__.endswith("primitive_set")
    assert resolve("reachkit.plants.chain.Chain.mass_matrix").__name__ == "mass_matrix"
    with pytest.raises(AttributeError):
        resolve("reachkit.plants.chain.Chain.no_such_method")
    with pytest.raises(ModuleNotFoundError):
        resolve("no_such_package.module")


@pytest.mark.parametrize("package", SEED_PACKAGES)
def test_the_seed_map_is_not_empty_and_fully_qualified(package):
    names = mapped_symbols(package)
    assert names, f"the docstring of {package} maps no symbol of its seed"
    unqualified = [name for name in names if not name.startswith("reachkit.")]
    assert not unqualified, f"{package}: names not fully qualified: {unqualified}"


@pytest.mark.parametrize("package", SEED_PACKAGES)
def test_every_symbol_of_the_seed_map_imports(package):
    failures = [f for f in map(_failure, mapped_symbols(package)) if f is not None]
    assert not failures, f"{package}'s seed map names symbols that do not import:\n" + "\n".join(
        failures
    )
