"""Packaging for lqrfl_ros (ament_python)."""

from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = 'lqrfl_ros'


def config_files():
    """Return the data_files entries of config/ and of every folder under it."""
    folders = sorted({path.parent for path in Path('config').rglob('*') if path.is_file()})
    return [(f'share/{PACKAGE}/{folder.as_posix()}',
             sorted(path.as_posix() for path in folder.iterdir() if path.is_file()))
            for folder in folders]


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ] + config_files(),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='lqrfl_ros developers',
    maintainer_email='dev@lqrfl-ros.invalid',
    description='Fuzzy-tuned LQR control of a 2-DOF planar arm on ROS 2 Jazzy.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'lqrfl = lqrfl_ros.cli.main:main',
            'plant_sim = lqrfl_ros.nodes.plant_sim:main',
            'ik_trajectory = lqrfl_ros.nodes.ik_trajectory:main',
            'lqr_controller = lqrfl_ros.nodes.lqr_controller:main',
            'fuzzy_supervisor = lqrfl_ros.nodes.fuzzy_supervisor:main',
            'arm_visualizer = lqrfl_ros.nodes.arm_visualizer:main',
        ],
    },
)
