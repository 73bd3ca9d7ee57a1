"""Full message definitions for MCAP ``ros2msg`` schemas, as rosbag2 writes them.

rosbag2 (``LocalMessageDefinitionSource`` of rosbag2_cpp) stores, for each type,
the text of its ``.msg`` file followed by the text of every type it depends on,
each introduced by a line of 80 ``=`` and a ``MSG: pkg/Name`` line; dependencies
are visited depth first, in sorted order, each one once. Decoders that know no
ROS installation (Foxglove, mcap_ros2) rebuild the types from that text alone.
The definitions are read from the files installed with the message packages:
``share/<pkg>/msg/<Name>.msg`` under each prefix of ``AMENT_PREFIX_PATH`` that
registers the package in its ament index. A type without a ``.msg`` file falls
back to its ``.idl`` files (encoding ``ros2idl``), as rosbag2 does.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
import os
from pathlib import Path
import re

__all__ = ['DELIMITER', 'DefinitionError', 'MessageDefinition', 'DefinitionSource',
           'ament_prefixes', 'split_type_name']

#: The separator line rosbag2 puts before each dependency.
DELIMITER = '=' * 80 + '\n'

# Field types of a .msg file: the first word of a line ("pkg/Name[] field").
_MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
# Dependencies of a .idl file: its #include lines.
_IDL_INCLUDE = re.compile(r'(?:^|\n)#include\s+(?:"|<)([a-zA-Z0-9_/]+)\.idl(?:"|>)')
_PRIMITIVES = frozenset({'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8',
                         'int16', 'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string',
                         'wstring'})
_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_2 = re.compile(rf'^({_NAME})/({_NAME})$')
_TYPE_3 = re.compile(rf'^({_NAME})/({_NAME})/({_NAME})$')
_MAX_DEPTH = 50


class DefinitionError(LookupError):
    """A message definition cannot be found or a type name is not understood."""


@dataclass(frozen=True, slots=True)
class MessageDefinition:
    """The schema of one type as stored in the bag.

    Attributes
    ----------
    type_name : str
        ``pkg/msg/Name`` (the schema name rosbag2 uses).
    encoding : str
        ``'ros2msg'`` or ``'ros2idl'``.
    text : str
        The concatenated definition.
    """

    type_name: str
    encoding: str
    text: str


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """Split ``pkg/Name`` or ``pkg/msg/Name`` into (package, namespace, name).

    Raises
    ------
    DefinitionError
        The name has neither form.

    Examples
    --------
    >>> split_type_name('pkg/msg/Point')
    ('pkg', 'msg', 'Point')
    >>> split_type_name('pkg/Point')
    ('pkg', 'msg', 'Point')
    """
    match = _TYPE_3.match(type_name)
    if match:
        return match.group(1), match.group(2), match.group(3)
    match = _TYPE_2.match(type_name)
    if match:
        return match.group(1), 'msg', match.group(2)
    raise DefinitionError(f'type name {type_name!r} is neither pkg/Name nor pkg/msg/Name')


def ament_prefixes(value: str | None = None) -> tuple[Path, ...]:
    """The prefixes of an ``AMENT_PREFIX_PATH`` value (``os.pathsep``-separated)."""
    text = value if value is not None else ''
    return tuple(Path(p) for p in text.split(os.pathsep) if p)


def _msg_dependencies(text: str, package: str) -> list[str]:
    deps: set[str] = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        name = match.group(1)
        if name in _PRIMITIVES:
            continue
        deps.add(name if '/' in name else f'{package}/{name}')
    return sorted(deps)


def _idl_dependencies(text: str) -> list[str]:
    return sorted({m.group(1) for m in _IDL_INCLUDE.finditer(text)})


class DefinitionSource:
    """Reads and concatenates message definitions; caches the files it has read.

    Parameters
    ----------
    prefixes : sequence of Path
        The ament prefixes to search, in order (the first that has the package wins).
    read_text : callable or None
        Reads a file (default: ``Path.read_text``); tests may pass their own.
    """

    def __init__(self, prefixes: Sequence[Path],
                 read_text: Callable[[Path], str] | None = None) -> None:
        self._prefixes = tuple(prefixes)
        self._read = read_text or (lambda path: path.read_text(encoding='utf-8'))
        self._files: dict[tuple[str, str], tuple[str, list[str]]] = {}
        self._full: dict[str, MessageDefinition] = {}

    def share_dir(self, package: str) -> Path:
        """The ``share/<package>`` folder of the first prefix that registers the package.

        Raises
        ------
        DefinitionError
            No prefix registers it.
        """
        for prefix in self._prefixes:
            marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / package
            if marker.is_file():
                return prefix / 'share' / package
        raise DefinitionError(f'package {package!r} is not in the ament index of '
                              f'{", ".join(map(str, self._prefixes)) or "(no prefix)"}')

    def _spec(self, type_name: str, fmt: str) -> tuple[str, list[str]]:
        key = (type_name, fmt)
        cached = self._files.get(key)
        if cached is not None:
            return cached
        package, namespace, name = split_type_name(type_name)
        path = self.share_dir(package) / namespace / f'{name}.{fmt}'
        if not path.is_file():
            raise DefinitionError(f'no definition {path} for {type_name}')
        text = self._read(path)
        deps = _msg_dependencies(text, package) if fmt == 'msg' else _idl_dependencies(text)
        self._files[key] = (text, deps)
        return text, deps

    def _concatenate(self, root: str, fmt: str) -> str:
        seen: set[str] = set()
        label = 'MSG: ' if fmt == 'msg' else 'IDL: '

        def append(type_name: str, depth: int) -> str:
            if depth <= 0:
                raise DefinitionError(f'definition of {root} nests deeper than {_MAX_DEPTH}')
            text, deps = self._spec(type_name, fmt)
            parts = [text]
            for dep in deps:
                if dep not in seen:
                    seen.add(dep)
                    parts.append('\n' + DELIMITER + label + dep + '\n')
                    parts.append(append(dep, depth - 1))
            return ''.join(parts)

        body = append(root, _MAX_DEPTH)
        if fmt == 'idl':
            body = DELIMITER + label + root + '\n' + body
        return body

    def definition(self, type_name: str) -> MessageDefinition:
        """The full definition of ``type_name`` (``pkg/msg/Name``).

        Raises
        ------
        DefinitionError
            Neither the ``.msg`` nor the ``.idl`` files of the type or of one of
            its dependencies are installed, or the name is not understood.
        """
        cached = self._full.get(type_name)
        if cached is not None:
            return cached
        split_type_name(type_name)
        try:
            result = MessageDefinition(type_name, 'ros2msg', self._concatenate(type_name, 'msg'))
        except DefinitionError as msg_error:
            try:
                result = MessageDefinition(type_name, 'ros2idl',
                                           self._concatenate(type_name, 'idl'))
            except DefinitionError:
                raise msg_error from None
        self._full[type_name] = result
        return result
