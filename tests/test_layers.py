"""The import contract covers the whole method: a new package cannot slip past it."""

import tomllib
from pathlib import Path

import tether

WORLDS_AND_WIRING = {"sim", "robot", "cli", "cli_robot", "__init__", "py"}  # py.typed


def test_every_method_module_is_under_the_contract():
    root = Path(tether.__file__).parent
    pyproject = tomllib.loads((root.parents[1] / "pyproject.toml").read_text())
    contract = pyproject["tool"]["importlinter"]["contracts"][0]
    listed = {m.removeprefix("tether.") for m in contract["source_modules"]}
    present = {p.stem for p in root.iterdir() if (p.suffix == ".py" or (p / "__init__.py").exists())}
    missing = sorted(present - WORLDS_AND_WIRING - listed)
    assert not missing, f"add {missing} to the import contract in pyproject.toml"
    worlds = {f"tether.{w}" for w in ("sim", "robot") if (root / w / "__init__.py").exists()}
    assert set(contract["forbidden_modules"]) == worlds
