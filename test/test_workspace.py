"""The workspace contract of interfaces.md: packages, metadata, pure cores, profiles."""

import ast
from pathlib import Path
import xml.etree.ElementTree as ET

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / 'src'
PACKAGES = sorted(p.name for p in SRC.iterdir() if (p / 'package.xml').is_file())
FORBIDDEN_IN_CORE = ('rclpy', 'can', 'rosidl_runtime_py', 'builtin_interfaces', 'time')


def test_the_six_packages_of_the_contract_exist() -> None:
    for name in ('wmds_mca', 'wmds_motion_control', 'wmds_drive_can', 'wmds_safety',
                 'wmds_sim', 'wmds_bringup'):
        assert name in PACKAGES


@pytest.mark.parametrize('package', PACKAGES)
def test_ament_python_layout(package: str) -> None:
    pkg = SRC / package
    root = ET.parse(pkg / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == package
    assert root.find('export/build_type').text == 'ament_python'
    assert (pkg / 'resource' / package).is_file()
    cfg = (pkg / 'setup.cfg').read_text()
    assert f'install_scripts=$base/lib/{package}' in cfg
    assert f'script_dir=$base/lib/{package}' in cfg


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split('.')[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split('.')[0])
    return names


CORE_FILES = sorted(SRC.glob('*/*/core/*.py'))


@pytest.mark.parametrize('path', CORE_FILES, ids=lambda p: str(p.relative_to(SRC)))
def test_core_modules_import_neither_ros_nor_can_nor_a_clock(path: Path) -> None:
    bad = _imports(path) & set(FORBIDDEN_IN_CORE)
    assert not bad, f'{path.relative_to(ROOT)} imports {sorted(bad)}: the core must stay pure'
    text = path.read_text()
    assert not any(x in text for x in ('_msgs', 'time.time(', 'monotonic(')), (
        f'{path.relative_to(ROOT)} mentions ROS messages or reads a clock')
