"""Locate the package's ``config`` directory in a source tree or an installed package."""

from pathlib import Path

PACKAGE = 'lqrfl_ros'


def config_dir():
    """
    Return the directory holding the package's YAML configuration.

    In the source tree (and an editable install) that is ``<repo>/config``; in an
    installed package it is ``<share>/lqrfl_ros/config`` from the ament index.
    """
    source_tree = Path(__file__).resolve().parents[2] / 'config'
    if source_tree.is_dir():
        return source_tree
    # Imported here so the ROS-free core works without ament on the path.
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory(PACKAGE)) / 'config'


def config_path(name):
    """Return the path of the configuration file ``name`` (e.g. ``'fuzzy.yaml'``)."""
    return config_dir() / name
