"""The installed package carries every module: pyproject lists packages by hand (the schema folder
is mapped in from the top level), so a new subpackage left off the list would vanish from a
non-editable install while every test of an editable checkout still passed."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_every_subpackage_is_listed_in_pyproject():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    listed = set(config["tool"]["setuptools"]["packages"])
    on_disk = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for init in (ROOT / "usd_autorig").rglob("__init__.py")
        if "__pycache__" not in init.parts
    }
    assert on_disk <= listed, f"missing from [tool.setuptools] packages: {sorted(on_disk - listed)}"


def test_the_schema_files_ship_with_the_package():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    folder = ROOT / config["tool"]["setuptools"]["package-dir"]["usd_autorig.schemas"]
    shipped = config["tool"]["setuptools"]["package-data"]["usd_autorig.schemas"]
    assert {"plugInfo.json", "generatedSchema.usda", "schema.usda"} <= set(shipped)
    assert all((folder / name).is_file() for name in shipped)
