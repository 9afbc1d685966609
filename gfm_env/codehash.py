"""What a result depends on, from the code itself: the closure of its entry points, and its hash.

A result (a step's files, an oracle's cache, a training run) is shaped by the functions that
compute it and by everything they reach. :func:`closure` finds that set statically, from the
source text of the project's packages (:data:`PACKAGES`), without importing anything:

- **Entry points** are functions, methods, classes or lambdas (or their names,
  ``"module:Qualname"``). A method of a class is followed on its own: it reaches the
  methods it calls on ``self`` (and the class's ``__init__``, ``__post_init__`` and class
  body), not every other method of its class, so a study's report step does not depend
  on how its simulation steps are written, nor the other way round.
- **Names.** A function reaches every project function, class or module-level name it
  uses, through the module's imports (re-exports followed to their source) and attribute
  chains (``provenance.code_hash``); a class is reached whole (its methods can be called
  on any instance). Imports inside functions count like module-level ones.
- **Import-time code.** A module that is reached, or imported by reached code, runs its
  module-level statements (constants, registries, ``register_envs()``), so they are
  reached too, with what they use, and so are its parent packages'.
- **Strings.** ``"package.module:Name"`` (a Gymnasium entry point, a tuner's factory) and
  the dotted name of a project module count as references.
- **Data files.** A string naming a data file of a project package (``"bus.csv"``), a
  data folder (``"hyperparams"``) or a data package (``"gfm_env.data"``) reaches those
  files; documentation beside them (``*.md``, ``*.txt``, licences) does not.

Python sources are hashed as syntax trees without docstrings, so a docstring, a comment
or the layout changes nothing, while a changed number stales every result whose closure
holds it. The analysis errs towards including: a name it cannot resolve inside a project
module (an attribute set at run time) takes the whole module.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: The project's packages: what is followed (everything else is a dependency's, out of scope).
PACKAGES = ("gfm_env", "agents")
#: Files beside the data that document it and shape no number.
DOC_SUFFIXES = (".md", ".txt", ".rst")
_ENTRY_STRING = re.compile(r"^([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*):([A-Za-z_]\w*)(?:\.[A-Za-z_]\w*)*$")
#: An entry point: a function, method, class or lambda, or ``"module:Qualname"``.
Entry = Callable[..., Any] | type | str


def entry_name(entry: Entry) -> str:
    """``"module:qualname"`` of an entry point (``@line`` added for a lambda or a nested function).

    Raises:
        TypeError: ``entry`` is neither a function, a method, a class nor such a string.
    """
    if isinstance(entry, str):
        if ":" not in entry:
            raise TypeError(f"an entry point given by name is 'module:Qualname', got {entry!r}")
        return entry
    target = getattr(entry, "__func__", entry)  # a bound method's function
    target = getattr(target, "func", target)  # functools.partial
    module, qualname = getattr(target, "__module__", None), getattr(target, "__qualname__", None)
    if not module or not qualname:
        raise TypeError(f"an entry point must be a function, method or class, got {type(entry).__name__}")
    if "<" in qualname:  # a lambda or a function defined inside another: found by its line
        return f"{module}:{qualname}@{target.__code__.co_firstlineno}"
    return f"{module}:{qualname}"


def _strip_docstrings(tree: ast.AST) -> None:
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list):
            kept = [s for s in body if not (isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant)
                                            and isinstance(s.value.value, str))]
            node.body = kept or [ast.Pass()]


def _dump(node: ast.AST | Sequence[ast.AST]) -> str:
    if isinstance(node, ast.AST):
        return ast.dump(node, annotate_fields=False, include_attributes=False)
    return "\n".join(_dump(n) for n in node)


@dataclass
class Module:
    """One project module's top level: its definitions, its other statements and its imports."""

    name: str
    rel: str
    package: str
    tree: ast.Module
    defs: dict[str, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef] = field(default_factory=dict)
    init: list[ast.stmt] = field(default_factory=list)
    assigned: set[str] = field(default_factory=set)
    #: name bound by a top-level import -> (module, attribute or None for the module itself)
    bindings: dict[str, tuple[str, str | None]] = field(default_factory=dict)


class Project:
    """The project's sources under ``root``, parsed once (docstrings dropped)."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self.files: dict[str, Path] = {}
        for pkg in PACKAGES:
            for path in sorted((self.root / pkg).rglob("*.py")):
                if "__pycache__" in path.parts:
                    continue
                parts = path.relative_to(self.root).with_suffix("").parts
                name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
                self.files[name] = path
        self.data: list[Path] = sorted(
            p for pkg in PACKAGES if (self.root / pkg).is_dir() for p in (self.root / pkg).rglob("*")
            if p.is_file() and p.suffix not in (".py", ".pyc", *DOC_SUFFIXES) and "__pycache__" not in p.parts
            and not p.name.upper().startswith(("LICENSE", "COPYING")) and not p.name.endswith((".nbi", ".nbc")))
        self._modules: dict[str, Module] = {}

    def is_module(self, name: str) -> bool:
        return name in self.files

    def module(self, name: str) -> Module:
        if name not in self._modules:
            path = self.files[name]
            tree = ast.parse(path.read_text(), filename=str(path))
            _strip_docstrings(tree)
            is_package = path.name == "__init__.py"
            m = Module(name, path.relative_to(self.root).as_posix(), name if is_package else name.rpartition(".")[0],
                       tree)
            for stmt in tree.body:
                if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                    m.defs[stmt.name] = stmt
                    continue
                m.init.append(stmt)
                if isinstance(stmt, (ast.Import, ast.ImportFrom)):
                    for bound, target in self.import_targets(stmt, m.package):
                        m.bindings[bound] = target
                else:
                    for node in ast.walk(stmt):
                        if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
                            m.assigned.add(node.id)
            self._modules[name] = m
        return self._modules[name]

    @staticmethod
    def import_targets(stmt: ast.Import | ast.ImportFrom, package: str) -> list[tuple[str, tuple[str, str | None]]]:
        """The names an import binds: ``(bound name, (module, attribute or None))``."""
        out: list[tuple[str, tuple[str, str | None]]] = []
        if isinstance(stmt, ast.Import):
            for alias in stmt.names:
                if alias.asname:
                    out.append((alias.asname, (alias.name, None)))
                else:  # "import a.b" binds "a"
                    root = alias.name.split(".")[0]
                    out.append((root, (root, None)))
            return out
        base = stmt.module or ""
        if stmt.level:
            parts = package.split(".")
            parts = parts[:len(parts) - (stmt.level - 1)]
            base = ".".join(parts + ([stmt.module] if stmt.module else []))
        for alias in stmt.names:
            if alias.name != "*":
                out.append((alias.asname or alias.name, (base, alias.name)))
        return out


# -- the closure --------------------------------------------------------------------------------------
#: What the closure holds: ("def", module, name) a whole top-level function or class;
#: ("method", module, class, name) one method; ("class", module, class) a class's body
#: without its methods; ("init", module) a module's import-time statements; ("lambda",
#: module, line) the lambdas and nested functions starting on a line.
Node = tuple


class _Walker:
    def __init__(self, project: Project):
        self.p = project
        self.nodes: set[Node] = set()
        self.data: set[Path] = set()
        self._todo: list[Node] = []

    # -- adding -------------------------------------------------------------------------------
    def add(self, node: Node) -> None:
        if node not in self.nodes:
            self.nodes.add(node)
            self._todo.append(node)

    def touch(self, module: str) -> None:
        """A module is imported: its import-time code runs, and its parent packages'."""
        parts = module.split(".")
        for i in range(1, len(parts) + 1):
            name = ".".join(parts[:i])
            if self.p.is_module(name):
                self.add(("init", name))

    def whole(self, module: str) -> None:
        self.touch(module)
        for name in self.p.module(module).defs:
            self.add(("def", module, name))

    def run(self) -> None:
        while self._todo:
            self._expand(self._todo.pop())

    # -- resolving ----------------------------------------------------------------------------
    def resolve(self, module: str, chain: list[str]) -> None:
        """A use of ``chain`` (``a.b.c``) in the top-level scope of ``module``."""
        m = self.p.module(module)
        head = chain[0]
        if head in m.defs:
            self.add(("def", module, head))
        elif head in m.assigned:
            self.add(("init", module))
        elif head in m.bindings:
            target, attr = m.bindings[head]
            self.inside(target, ([attr] if attr else []) + chain[1:])

    def inside(self, module: str, chain: list[str]) -> None:
        """A use of ``module.chain`` from outside ``module``."""
        if not self.p.is_module(module):
            return  # not the project's
        self.touch(module)
        if not chain:
            self.whole(module)
            return
        sub = f"{module}.{chain[0]}"
        if self.p.is_module(sub):
            self.inside(sub, chain[1:])
            return
        m = self.p.module(module)
        head = chain[0]
        if head in m.defs:
            self.add(("def", module, head))
        elif head in m.assigned:
            self.add(("init", module))
        elif head in m.bindings:  # a re-export
            target, attr = m.bindings[head]
            self.inside(target, ([attr] if attr else []) + chain[1:])
        else:
            self.whole(module)  # set at run time, or unknown: everything it could be

    def string(self, text: str) -> None:
        match = _ENTRY_STRING.match(text)
        if match and self.p.is_module(match.group(1)):
            self.inside(match.group(1), [match.group(2)])
            return
        if text in PACKAGES:
            self.touch(text)  # a package by name (``resources.files("agents")``): its import, not all it exports
        elif self.p.is_module(text):
            self.whole(text)
        folder = self.p.root / Path(*text.split(".")) if text.split(".")[0] in PACKAGES else None
        for path in self.p.data:
            rel = path.relative_to(self.p.root)
            if path.name == text or rel.as_posix() == text or text in rel.parent.parts[1:] \
                    or (folder is not None and folder in path.parents):
                self.data.add(path)

    # -- expanding ------------------------------------------------------------------------------
    def _expand(self, node: Node) -> None:
        kind, module = node[0], node[1]
        m = self.p.module(module)
        self.touch(module)
        if kind == "init":  # its imports only run the imported modules; a name is reached where it is used
            for stmt in m.init:
                if isinstance(stmt, (ast.Import, ast.ImportFrom)):
                    for _, (target, attr) in self.p.import_targets(stmt, m.package):
                        self.touch(f"{target}.{attr}" if attr and self.p.is_module(f"{target}.{attr}") else target)
                    if isinstance(stmt, ast.Import):
                        for alias in stmt.names:
                            self.touch(alias.name)
                else:
                    self.uses(module, [stmt])
            return
        if kind == "def":
            self.uses(module, [m.defs[node[2]]])
            return
        cls = m.defs.get(node[2]) if kind in ("method", "class") else None
        if kind == "class":
            assert isinstance(cls, ast.ClassDef)
            self.uses(module, [*cls.bases, *cls.keywords, *cls.decorator_list,
                               *(s for s in cls.body if not isinstance(s, (ast.FunctionDef, ast.AsyncFunctionDef)))])
            for init in ("__init__", "__post_init__", "__new__"):
                if self._method(cls, init) is not None:
                    self.add(("method", module, cls.name, init))
            return
        if kind == "method":
            assert isinstance(cls, ast.ClassDef)
            self.add(("class", module, cls.name))
            method = self._method(cls, node[3])
            if method is None:  # not its own: a base class's (reached whole by the class body)
                return
            self.uses(module, [method], cls)
            return
        if kind == "lambda":
            found = [n for n in ast.walk(m.tree) if isinstance(n, (ast.Lambda, ast.FunctionDef, ast.AsyncFunctionDef))
                     and n.lineno == node[2]]
            if not found:
                raise ValueError(f"no function starts on line {node[2]} of {m.rel}")
            owner = next((c for c in m.tree.body if isinstance(c, ast.ClassDef)
                          and c.lineno <= node[2] <= (c.end_lineno or c.lineno)), None)
            if owner is not None:
                self.add(("class", module, owner.name))
            self.uses(module, found, owner)
            return
        raise AssertionError(kind)

    @staticmethod
    def _method(cls: ast.ClassDef, name: str) -> ast.FunctionDef | ast.AsyncFunctionDef | None:
        return next((s for s in cls.body if isinstance(s, (ast.FunctionDef, ast.AsyncFunctionDef)) and s.name == name),
                    None)

    def uses(self, module: str, nodes: Iterable[ast.AST], cls: ast.ClassDef | None = None) -> None:
        """Everything ``nodes`` (code of ``module``) use; ``self.x`` as a method of ``cls``."""
        m = self.p.module(module)
        for top in nodes:
            for n in ast.walk(top):
                if isinstance(n, ast.Name) and not isinstance(n.ctx, ast.Store):
                    self.resolve(module, [n.id])
                elif isinstance(n, ast.Attribute):
                    chain = _chain(n)
                    if chain is None:
                        continue
                    if cls is not None and chain[0] in ("self", "cls") and len(chain) > 1:
                        if self._method(cls, chain[1]) is not None:
                            self.add(("method", module, cls.name, chain[1]))
                    elif len(chain) > 1:
                        self.resolve(module, chain)
                elif isinstance(n, ast.Constant) and isinstance(n.value, str):
                    self.string(n.value)
                elif isinstance(n, ast.Import):  # inside a function: the module, whole
                    for alias in n.names:
                        if self.p.is_module(alias.name):
                            self.whole(alias.name)
                elif isinstance(n, ast.ImportFrom):
                    for _, (target, attr) in self.p.import_targets(n, m.package):
                        self.inside(target, [attr] if attr else [])


def _chain(node: ast.Attribute) -> list[str] | None:
    """``a.b.c`` as ``["a", "b", "c"]``; None when the base is not a plain name."""
    parts: list[str] = []
    cur: ast.AST = node
    while isinstance(cur, ast.Attribute):
        parts.append(cur.attr)
        cur = cur.value
    if not isinstance(cur, ast.Name):
        return None
    return [cur.id, *reversed(parts)]


@dataclass(frozen=True)
class Closure:
    """What a set of entry points reaches (:func:`closure`).

    Attributes:
        entries: The entry points, by name.
        parts: Per source file (relative to the root), the hash of what of it is reached.
        hash: The hash of everything reached.
    """

    entries: tuple[str, ...]
    parts: dict[str, str]
    hash: str

    @property
    def files(self) -> tuple[str, ...]:
        return tuple(sorted(self.parts))


@functools.cache
def _project(root: Path, stamp: tuple) -> Project:
    return Project(root)


def _tree_state(root: Path) -> tuple:
    """What makes a parsed tree stale: every source and data file's size and modification time."""
    out = []
    for pkg in PACKAGES:
        base = root / pkg
        if base.is_dir():
            for p in sorted(base.rglob("*")):
                if p.is_file() and "__pycache__" not in p.parts:
                    s = p.stat()
                    out.append((str(p), s.st_size, s.st_mtime_ns))
    return tuple(out)


def closure(entries: Sequence[Entry], root: Path) -> Closure:
    """What ``entries`` reach in the sources under ``root`` (the module docstring), and its hash.

    Raises:
        ValueError: An entry point that is not in the project's sources.
    """
    names = tuple(sorted({entry_name(e) for e in entries}))
    root = Path(root).resolve()
    return _closure(names, root, _tree_state(root))


@functools.lru_cache(maxsize=512)
def _closure(names: tuple[str, ...], root: Path, state: tuple) -> Closure:
    project = _project(root, state)
    walker = _Walker(project)
    for name in names:
        module, _, qual = name.partition(":")
        qual, _, line = qual.partition("@")
        if not project.is_module(module):
            raise ValueError(f"entry point {name!r}: {module!r} is not a module of {PACKAGES} under {root}")
        m = project.module(module)
        head, *rest = qual.split(".")
        if line:
            walker.add(("lambda", module, int(line)))
        elif head not in m.defs:
            raise ValueError(f"entry point {name!r}: {module} defines no {head!r}")
        elif rest and isinstance(m.defs[head], ast.ClassDef):
            if _Walker._method(m.defs[head], rest[0]) is None:
                raise ValueError(f"entry point {name!r}: class {head} of {module} defines no method {rest[0]!r}")
            walker.add(("method", module, head, rest[0]))
        else:
            walker.add(("def", module, head))
    walker.run()
    pieces: dict[str, list[str]] = {}
    for node in sorted(walker.nodes, key=repr):
        m = project.module(node[1])
        pieces.setdefault(m.rel, []).append(repr(node[0:1] + node[2:]) + "\0" + _piece(project, node))
    for path in sorted(walker.data):
        pieces.setdefault(path.relative_to(root).as_posix(), []).append(hashlib.sha256(path.read_bytes()).hexdigest())
    parts = {rel: hashlib.sha256("\0\0".join(p).encode()).hexdigest()[:16] for rel, p in sorted(pieces.items())}
    total = hashlib.sha256("".join(f"{rel}\0{h}\0" for rel, h in parts.items()).encode()).hexdigest()[:16]
    return Closure(names, parts, total)


def _piece(project: Project, node: Node) -> str:
    m = project.module(node[1])
    kind = node[0]
    if kind == "init":
        return _dump(m.init)
    if kind == "def":
        return _dump(m.defs[node[2]])
    if kind == "lambda":
        return _dump([n for n in ast.walk(m.tree) if isinstance(n, (ast.Lambda, ast.FunctionDef, ast.AsyncFunctionDef))
                      and n.lineno == node[2]])
    cls = m.defs[node[2]]
    assert isinstance(cls, ast.ClassDef)
    if kind == "class":
        return _dump([*cls.bases, *cls.keywords, *cls.decorator_list,
                      *(s for s in cls.body if not isinstance(s, (ast.FunctionDef, ast.AsyncFunctionDef)))])
    method = _Walker._method(cls, node[3])
    return "" if method is None else _dump(method)


def changed_files(old: dict[str, str], new: dict[str, str]) -> list[str]:
    """The files whose reached code differs between two :attr:`Closure.parts` (added, removed or edited)."""
    return sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))


__all__ = ["PACKAGES", "Entry", "Closure", "closure", "entry_name", "changed_files"]
