"""Locate the package's ``config`` directory in a source tree or an installed package."""

from pathlib import Path

import yaml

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


def load_config(path, build, error):
    """
    Return ``build(data, base_dir=..., source=...)`` of the YAML file ``path``.

    ``build`` turns the parsed mapping into a validated object; invalid YAML and every
    ValueError or TypeError it raises come out as ``error`` (a ValueError subclass) with
    the file named, so the user knows where to look.
    """
    path = Path(path)
    try:
        with open(path) as stream:
            data = yaml.safe_load(stream)
    except yaml.YAMLError as exc:
        raise error(f'{path}: not valid YAML: {exc}') from exc
    try:
        return build(data, base_dir=path.parent, source=str(path))
    except (TypeError, ValueError) as exc:
        raise error(f'{path}: {exc}') from exc
