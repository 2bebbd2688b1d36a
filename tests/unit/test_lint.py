# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Lint as a test, as the ros2/examples packages do: flake8, pep257 and copyright."""

from pathlib import Path
import re

ROOT = Path(__file__).resolve().parents[2]
SOURCES = [str(ROOT / name) for name in ('dot_assign_ros', 'tests', 'benchmarks', 'setup.py')]

# ament's own ignore list, plus what numpydoc docstrings (STYLE.md) do differently: the
# summary on the first line (D213), a descriptive summary ('The ...', D401), a summary
# that starts with a code name (D403), sections without a trailing blank line (D413) or
# argument lists (D417).
PEP257_IGNORE = ['D100', 'D101', 'D102', 'D103', 'D104', 'D105', 'D106', 'D107', 'D203',
                 'D212', 'D404', 'D213', 'D401', 'D403', 'D413', 'D417']

SPDX = re.compile(r'^# SPDX-License-Identifier: (\S+)$', re.MULTILINE)
COPYRIGHT = re.compile(r'^# Copyright \d{4}(-\d{4})? .+$', re.MULTILINE)


def test_flake8():
    from ament_flake8.main import main_with_errors
    rc, errors = main_with_errors(argv=['--config', str(ROOT / 'setup.cfg')] + SOURCES)
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)


def test_pep257():
    from ament_pep257.main import main
    assert main(argv=['--ignore', *PEP257_IGNORE, *SOURCES]) == 0, \
        'Found code style errors / warnings'


def _python_files():
    for source in SOURCES:
        path = Path(source)
        yield from [path] if path.is_file() else sorted(path.rglob('*.py'))


def test_copyright():
    """Every Python file opens with a copyright line and the package's SPDX license.

    ament_copyright is not among the wheels on PyPI (only ament_flake8 and ament_pep257
    are), so this checks what it checks for SPDX headers.
    """
    from xml.etree import ElementTree
    license_id = ElementTree.parse(ROOT / 'package.xml').getroot().findtext('license')
    bad = []
    for path in _python_files():
        head = '\n'.join(path.read_text().splitlines()[:3])
        found = SPDX.search(head)
        if not COPYRIGHT.search(head) or found is None or found.group(1) != license_id:
            bad.append(str(path.relative_to(ROOT)))
    assert bad == [], f'no copyright / SPDX-License-Identifier: {license_id} header: {bad}'


def test_package_xml_declares_exactly_the_imported_interface_packages():
    """package.xml's exec_depend on ROS interface packages are the ones the package imports.

    Interface packages: ``*_msgs``, ``*_interfaces``; none missing, none unused.
    """
    from xml.etree import ElementTree
    manifest = ElementTree.parse(ROOT / 'package.xml').getroot()
    declared = {e.text for e in manifest.iter('exec_depend')
                if e.text.endswith(('_msgs', '_interfaces'))}
    imported = set()
    pattern = re.compile(r'^\s*(?:from|import) (\w+_(?:msgs|interfaces))\b', re.MULTILINE)
    for path in (ROOT / 'dot_assign_ros').rglob('*.py'):
        imported.update(pattern.findall(path.read_text()))
    assert declared == imported, (sorted(declared - imported), sorted(imported - declared))
