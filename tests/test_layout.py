"""The architecture as the layout shows it (docs/design.md): who may import whom, what installs."""

import ast
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("files", "models", "sim", "optim", "cli")


def imports(path: Path) -> set[str]:
    """Absolute names of the calsim modules and third-party packages a file imports."""
    tree = ast.parse(path.read_text())
    package = "calsim." + ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                out.add(".".join(base + ([node.module] if node.module else [])))
            else:
                out.add(node.module)
    return out


def sources(folder: str, *, exclude: str | None = None) -> list[Path]:
    files = sorted((ROOT / folder).rglob("*.py"))
    return [f for f in files if exclude is None or exclude not in f.relative_to(ROOT).parts]


def lines(files) -> int:
    return sum(len(f.read_text().splitlines()) for f in files)


def test_the_command_line_holds_under_a_third_of_the_source():
    total = lines(f for p in PACKAGES for f in sources(p))
    assert lines(sources("cli")) < total / 3


def test_dependency_direction():
    for path in sources("files"):  # file I/O is the bottom layer: no calsim package below it
        assert not any(m.startswith("calsim.") and not m.startswith("calsim.files") for m in imports(path)), path
    for path in sources("files") + sources("models") + sources("sim") + sources("optim"):
        assert not any(m.startswith("calsim.cli") for m in imports(path)), path
        assert "rerun" not in {m.split(".")[0] for m in imports(path)}, path  # only cli records
    for path in sources("models"):
        assert not any(m.startswith(("calsim.sim", "calsim.optim")) for m in imports(path)), path
    for path in sources("sim"):
        assert not any(m.startswith("calsim.optim") for m in imports(path)), path
    for path in sources("optim", exclude="studies"):  # an identifier sees a robot and a dataset only
        assert not any(m.startswith("calsim.sim") for m in imports(path)), path


def test_every_package_folder_is_installed():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = {config["package-dir"][name]: name for name in config["packages"]}
    folders = {str(p.parent.relative_to(ROOT)) for p in ROOT.glob("*/**/__init__.py") if p.parts[len(ROOT.parts)] in PACKAGES}
    assert folders == set(listed)


def test_the_forkserver_preloads_modules_that_exist():
    import importlib

    from calsim.optim.studies import execution

    source = Path(execution.__file__).read_text()
    preload = ast.literal_eval(source.split("set_forkserver_preload(")[1].split(")")[0].replace(", __name__", ""))
    for name in preload:
        if name != "__main__":
            assert importlib.import_module(name).__name__ == name
