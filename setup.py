# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Packaging for dot_assign_ros (ament_python; also installable with plain pip).

Executables are console scripts. pip and colcon both write them to ``<prefix>/bin``;
``ros2 run`` and launch_ros look in ``<prefix>/lib/dot_assign_ros`` instead, so every console
script also gets a launcher there (``scripts/<name>``, a symlink to
``scripts/ros2run_launcher``) that execs ``<prefix>/bin/<name>``. See .ci/PACKAGING-NOTES.md
for why this replaces the usual ``setup.cfg`` ``install_scripts`` setting.
"""

from glob import glob
import os
from xml.etree import ElementTree

from setuptools import find_packages
from setuptools import setup

HERE = os.path.dirname(os.path.realpath(__file__))
MANIFEST = ElementTree.parse(os.path.join(HERE, 'package.xml')).getroot()
package_name = MANIFEST.findtext('name')
maintainer = MANIFEST.find('maintainer')

console_scripts = {
    'dot-assign': 'dot_assign_ros.cli:main',
    'sim_node': 'dot_assign_ros.sim_node:main',
    'assignment_node': 'dot_assign_ros.nodes.assignment_node:main',
    'controller_node': 'dot_assign_ros.nodes.controller_node:main',
    'controllers': 'dot_assign_ros.nodes.controller_node:main_many',
    'recorder': 'dot_assign_ros.nodes.recorder_node:main',
    'markers_node': 'dot_assign_ros.nodes.markers_node:main',
}

launchers = [os.path.join('scripts', name) for name in console_scripts]
missing = [path for path in launchers if not os.path.isfile(os.path.join(HERE, path))]
if missing:
    raise SystemExit(
        f'missing ros2 run launcher(s) {missing}: create each with '
        '`ln -s ros2run_launcher scripts/<name>`')

data_files = [
    ('share/ament_index/resource_index/packages', [f'resource/{package_name}']),
    (f'share/{package_name}', ['package.xml']),
    (f'lib/{package_name}', launchers),
]
# Example scenarios and fleet files (README: Task your own robots), in share/<pkg>/.
for folder in ('scenarios', 'fleets'):
    files = sorted(glob(f'{package_name}/{folder}/*.yaml', root_dir=HERE))
    if files:
        data_files.append((f'share/{package_name}/{folder}', files))

setup(
    name=package_name,
    version=MANIFEST.findtext('version'),
    description=' '.join(MANIFEST.findtext('description').split()),
    maintainer=maintainer.text,
    maintainer_email=maintainer.get('email'),
    license=MANIFEST.findtext('license'),
    packages=find_packages(exclude=['tests', 'tests.*']),
    data_files=data_files,
    python_requires='>=3.10',
    install_requires=[
        'numpy',
        'scipy',
        'control',
        'pot',
        'pyyaml',
        'rosbags',
        'matplotlib',
        'tqdm',
        'threadpoolctl',
        'mcap',
        'mcap-ros2-support',
        'distributed',
        'numba',
        'daqp',
    ],
    extras_require={'test': ['pytest', 'hypothesis']},
    zip_safe=False,
    entry_points={
        'console_scripts': [f'{name} = {target}' for name, target in console_scripts.items()],
    },
)
