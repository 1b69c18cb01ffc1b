"""The code a stage runs: the modules of src/lvdiffusor that its script may import.

Stage `code` writes each script's closure with the files' hashes to data/code/<script>.json, and
every stage of dvc.yaml depends on its script's record instead of listing the files one by one
(lvdiffusor.jobs.code says why). The walk reads the source, it imports nothing: every `import` and
`from ... import` of the package anywhere in a file counts (those inside functions too), a
package's __init__ runs before its modules, `from package import name` follows the package's
PEP 562 exports (`_EXPORTS` in its __init__), and a backend factory's package (lvdiffusor.vlm,
.detect, .llm) reaches the modules that its config group's `_target_`s name (conf/<group>/*.yaml),
since the factory may build any of them.

A module's package data (a file beside it that is not Python, such as detect/pixel_prototypes.json,
which the pixel detector reads) is part of the code it runs: `stage_files` lists each data file
whose name a module of the closure writes as a string literal (`Path(__file__).with_name(...)`).
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import yaml

from lvdiffusor.errors import LvdError

PACKAGE = "lvdiffusor"
# The backend factories and their config groups (lvdiffusor.config.instantiate builds the `_target_`).
FACTORIES = {"lvdiffusor.vlm": "vlm", "lvdiffusor.detect": "detector", "lvdiffusor.llm": "llm"}


def module_file(src: Path, name: str) -> Path | None:
    """Returns the file of module `name` under `src` (a package's __init__.py), None if none."""
    base = Path(src) / Path(*name.split("."))
    if (base / "__init__.py").exists():
        return base / "__init__.py"
    if base.with_suffix(".py").exists():
        return base.with_suffix(".py")
    return None


@functools.cache
def lazy_exports(src: Path, package: str) -> dict[str, str]:
    """Returns a package's PEP 562 exports (`_EXPORTS` in its __init__: name -> module of the
    package), which `from package import name` imports on first use; {} for other modules."""
    f = module_file(src, package)
    if f is None or f.name != "__init__.py":
        return {}
    for node in ast.parse(f.read_text(encoding="utf-8")).body:
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) else []
        if any(isinstance(t, ast.Name) and t.id == "_EXPORTS" for t in targets):
            return ast.literal_eval(node.value)
    return {}


def imports(src: Path, path: Path) -> set[str]:
    """Returns the package's modules that file `path` imports (names of modules, not of attributes)."""
    names: set[str] = set()
    try:
        tree = ast.parse(Path(path).read_text(encoding="utf-8"), filename=str(path))
    except OSError as err:
        raise LvdError(f"{path}: cannot read it ({err.strerror or err})") from None
    except (SyntaxError, ValueError) as err:  # ValueError: a null byte; UnicodeDecodeError is one
        where = f" (line {err.lineno})" if getattr(err, "lineno", None) else ""
        raise LvdError(f"{path}: not valid Python{where}: {getattr(err, 'msg', None) or err}") from None
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names if a.name.split(".")[0] == PACKAGE}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0 and node.module.split(".")[0] == PACKAGE:
            names.add(node.module)
            names |= {f"{node.module}.{a.name}" for a in node.names if module_file(src, f"{node.module}.{a.name}")}
            lazy = lazy_exports(src, node.module)
            names |= {f"{node.module}.{lazy[a.name]}" for a in node.names if a.name in lazy}
    return names


@functools.cache
def group_targets(root: Path, src: Path, group: str) -> tuple[str, ...]:
    """Returns the modules of the `_target_`s of conf/<group>/*.yaml."""
    out = []
    for f in sorted((Path(root) / "conf" / group).glob("*.yaml")):
        target = (yaml.safe_load(f.read_text(encoding="utf-8")) or {}).get("_target_")
        if target:
            parts = target.split(".")
            out.append(next(".".join(parts[:k]) for k in range(len(parts), 0, -1) if module_file(src, ".".join(parts[:k]))))
    return tuple(out)


def _file_imports(root: Path, src: Path, path: Path) -> set[str]:
    """imports(path), and for a backend factory's package the modules of its group's targets."""
    names = imports(src, path)
    for package, group in FACTORIES.items():
        if path == module_file(src, package):
            names |= set(group_targets(root, src, group))
    return names


def import_closure(script: Path, root: Path) -> set[Path]:
    """Returns the files of root/src/lvdiffusor that running `script` may execute."""
    root = Path(root).resolve()
    src = root / "src"
    seen: set[Path] = set()
    todo = [Path(script).resolve()]
    while todo:
        for name in _file_imports(root, src, todo.pop()):
            parts = name.split(".")
            for k in range(1, len(parts) + 1):  # a package's __init__ runs before its modules
                f = module_file(src, ".".join(parts[:k]))
                if f is not None and f not in seen:
                    seen.add(f)
                    todo.append(f)
    return seen


@functools.cache
def package_data(path: Path) -> tuple[Path, ...]:
    """Returns the files beside module `path` that are not Python and whose names it writes as a
    string literal: the package data it reads (a prototypes file beside the detector)."""
    path = Path(path)
    beside = {f.name: f for f in path.parent.iterdir()
              if f.is_file() and f.suffix not in (".py", ".pyc") and not f.name.startswith(".")}
    if not beside:
        return ()
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    named = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)}
    return tuple(sorted(beside[name] for name in named & beside.keys()))


def stage_files(script: Path, root: Path) -> list[str]:
    """Returns the script, its import closure and the package data of the closure's modules
    (package_data), as sorted paths relative to `root`."""
    root = Path(root).resolve()
    script = Path(script) if Path(script).is_absolute() else root / script
    modules = import_closure(script, root)
    data = {d for f in modules for d in package_data(f)}
    return sorted(str(f.relative_to(root)) for f in {script.resolve(), *modules, *data})
