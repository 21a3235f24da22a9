"""Install script for the terrasim_ros ament_python package."""
from glob import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'terrasim_ros'


def _tree(directory):
    """Return data_files entries installing ``directory`` under share/<pkg>/."""
    entries = {}
    for path in glob(os.path.join(directory, '**', '*'), recursive=True):
        if os.path.isfile(path):
            target = os.path.join('share', PACKAGE, os.path.dirname(path))
            entries.setdefault(target, []).append(path)
    return sorted(entries.items())


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        *_tree('config'),
        *_tree('launch'),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'pyyaml', 'mcap', 'rosbags', 'pyarrow'],
    zip_safe=True,
    maintainer='terrasim_ros developers',
    maintainer_email='terrasim@example.com',
    description='Terramechanics-based rover simulator for ROS 2 Jazzy',
    license='Apache-2.0',
    extras_require={'test': ['pytest', 'hypothesis']},
    entry_points={
        'console_scripts': [
            'simulator = terrasim_ros.node:main',
            'terrasim = terrasim_ros.cli:main',
            'predictor = terrasim_ros.predictor_node:main',
            'delay_relay = terrasim_ros.delay_relay:main',
        ],
    },
)
