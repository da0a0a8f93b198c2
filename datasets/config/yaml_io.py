"""Strict YAML reading (one document, no key twice, aliases bounded) and the canonical dump."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from .. import validate
from ..errors import ConfigError, RoverslamError
from .base import _REPR

if TYPE_CHECKING:
    from .scenario import Scenario


MAX_YAML_BYTES = validate.MAX_YAML_BYTES
MAX_YAML_VALUES = 100_000  # a scenario holds a few hundred; a 128-beam table about 500
MAX_YAML_DEPTH = 32  # a scenario nests 4 deep


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader refusing a key given twice in one mapping (merge keys ``<<``
    excepted: what they bring in may be overridden, as YAML defines)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.get(key)
            except TypeError:
                continue  # unhashable: the base class reports it
            if first is not None:
                raise _DuplicateKey(key, key_node.start_mark.line + 1, first)
            seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)


class _DuplicateKey(Exception):
    def __init__(self, key: object, line: int, first: int) -> None:
        super().__init__(key, line, first)
        self.key, self.line, self.first = key, line, first


def _expanded_size(root: yaml.Node, source: str, error: type[RoverslamError]) -> None:
    """Refuse a document whose aliases expand to more than ``MAX_YAML_VALUES`` values, nest
    deeper than ``MAX_YAML_DEPTH``, or refer to themselves (counted on the node graph, whose
    aliases are shared nodes, so a billion-laughs document costs its own size to check)."""
    size: dict[int, int] = {}
    open_: set[int] = set()

    def walk(node: yaml.Node, depth: int) -> int:
        key = id(node)
        if key in size:
            return size[key]
        line = node.start_mark.line + 1
        if depth > MAX_YAML_DEPTH:
            raise error(f"{source}: line {line}: nested deeper than {MAX_YAML_DEPTH} levels")
        if key in open_:
            raise error(f"{source}: line {line}: an alias refers to its own anchor")
        open_.add(key)
        total = 1
        if isinstance(node, yaml.SequenceNode):
            total += sum(walk(child, depth + 1) for child in node.value)
        elif isinstance(node, yaml.MappingNode):
            total += sum(walk(k, depth + 1) + walk(v, depth + 1) for k, v in node.value)
        open_.discard(key)
        if total > MAX_YAML_VALUES:
            raise error(
                f"{source}: line {line}: expands to more than {MAX_YAML_VALUES:,} values "
                "(aliases repeating anchors: refused)"
            )
        size[key] = total
        return total

    walk(root, 1)


def load_yaml(text: str, source: str, error: type[RoverslamError] = ConfigError) -> Any:
    """One YAML document, strictly (the module's rules); ``error`` naming ``source`` and, where
    known, the line: not YAML, empty, a key twice, aliases expanding past the limits."""
    loader = None
    try:
        loader = _StrictLoader(text)  # its reader refuses control characters here
        node = loader.get_single_node()
        if node is None:
            raise error(f"{source}: empty (no scenario in it; write {{}} for the paper's scenario)")
        _expanded_size(node, source, error)
        return loader.construct_document(node)
    except _DuplicateKey as dup:
        raise error(
            f"{source}: line {dup.line}: duplicate key {_REPR.repr(dup.key)} (first on line "
            f"{dup.first})"
        ) from None
    except yaml.YAMLError as err:
        raise error(f"{source}: not valid YAML: {str(err)[:300]}") from None
    except RecursionError:
        raise error(f"{source}: nested too deeply") from None
    finally:
        if loader is not None:
            loader.dispose()


def read_yaml_file(path: Path, error: type[RoverslamError] = ConfigError) -> Any:
    """``load_yaml`` of the file ``path`` (regular, UTF-8, at most ``MAX_YAML_BYTES``)."""
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        raise error(f"{path}: cannot read: No such file or directory")
    return load_yaml(validate.read_text_file(path, MAX_YAML_BYTES, error), str(path), error)


def _plain(obj: object) -> object:
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


def dump_yaml(scenario: Scenario) -> str:
    """Canonical YAML of a scenario (sorted keys off: fields in declaration order)."""
    return yaml.safe_dump(_plain(scenario.model_dump(mode="python")), sort_keys=False)
