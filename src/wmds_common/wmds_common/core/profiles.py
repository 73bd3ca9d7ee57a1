"""Configuration profiles: ROS 2 parameter files read without ROS.

A profile is one ROS 2 parameter file (``config/<name>.yaml``) with a ``/**``
section for the facts every node shares (geometry, CAN) and one section per
node. Nodes read it through ``--ros-args --params-file``; offline tools read it
here, with the same precedence rclpy applies: the node's own section over
``/**``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
import os
from pathlib import Path
from typing import Any

import yaml

__all__ = ['PROFILES', 'Profile', 'ProfileError', 'config_dir', 'resolve_profile', 'load_profile']

#: The profiles every installation ships (method.md §5).
PROFILES = ('prototype', 'full_scale_bc', 'full_scale_wc', 'mbs_study')


class ProfileError(ValueError):
    """A profile cannot be found or is not a ROS 2 parameter file."""


def config_dir() -> Path:
    """Return the folder of the shipped profiles.

    Order: ``$WMDS_CONFIG_DIR``; the workspace's ``config/`` (a source checkout
    or an editable install); ``share/wmds_bringup/config`` of an ament prefix.
    """
    env = os.environ.get('WMDS_CONFIG_DIR')
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    for parent in here.parents:
        candidate = parent / 'config' / 'prototype.yaml'
        if candidate.is_file():
            return candidate.parent
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        candidate = Path(prefix) / 'share' / 'wmds_bringup' / 'config'
        if (candidate / 'prototype.yaml').is_file():
            return candidate
    raise ProfileError('no config folder found: set WMDS_CONFIG_DIR or install wmds_bringup')


def resolve_profile(name_or_path: str | os.PathLike[str]) -> Path:
    """Turn a profile name (``prototype``) or a path (``my.yaml``) into a file path.

    Raises
    ------
    ProfileError
        The name is not a shipped profile and no such file exists.
    """
    text = os.fspath(name_or_path)
    path = Path(text)
    if path.suffix in ('.yaml', '.yml') or os.sep in text:
        if not path.is_file():
            raise ProfileError(f'profile file {text} does not exist')
        return path
    candidate = config_dir() / f'{text}.yaml'
    if not candidate.is_file():
        raise ProfileError(f'profile {text!r} not found in {config_dir()} '
                           f'(shipped: {", ".join(PROFILES)}; or give a .yaml path)')
    return candidate


@dataclass(frozen=True)
class Profile:
    """A loaded parameter file.

    Attributes
    ----------
    path : Path
        The file.
    sections : dict
        Node name (or ``/**``) to its ``ros__parameters`` mapping.
    """

    path: Path
    sections: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    @property
    def name(self) -> str:
        """Name of the profile, the file stem."""
        return self.path.stem

    def for_node(self, node: str) -> dict[str, Any]:
        """Parameters a node named ``node`` receives: ``/**`` then its own section."""
        values: dict[str, Any] = {}
        for key in ('/**', node, '/' + node):
            values.update(self.sections.get(key, {}))
        return values


def load_profile(name_or_path: str | os.PathLike[str]) -> Profile:
    """Read a profile.

    Raises
    ------
    ProfileError
        The file is missing or is not shaped like a ROS 2 parameter file.
    """
    path = resolve_profile(name_or_path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ProfileError(f'{path}: not valid YAML: {exc}') from exc
    if not isinstance(data, dict):
        raise ProfileError(f'{path}: a parameter file is a mapping of node names')
    sections: dict[str, dict[str, Any]] = {}
    for node, body in data.items():
        if not isinstance(body, dict) or 'ros__parameters' not in body:
            raise ProfileError(f'{path}: section {node!r} has no ros__parameters')
        params = body['ros__parameters'] or {}
        if not isinstance(params, dict):
            raise ProfileError(f'{path}: {node}.ros__parameters must be a mapping')
        sections[str(node)] = params
    return Profile(path=path, sections=sections)
