"""Locate the package's ``config`` directory, and read the YAML files found there."""

from pathlib import Path
import sys

import yaml

PACKAGE = 'lqrfl_ros'
# libyaml's parser where PyYAML was built with it (doc/performance.md: start-up).
_FAST_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


def config_dir():
    """
    Return the directory holding the package's YAML configuration.

    In the source tree (and an editable install) that is ``<repo>/config``; in an
    installed package it is ``<share>/lqrfl_ros/config``: from the ament index where
    ``AMENT_PREFIX_PATH`` names the install (a colcon workspace, sourced), else in the
    prefix of this interpreter (``pip install .`` into a virtual environment).
    """
    source_tree = Path(__file__).resolve().parents[2] / 'config'
    if source_tree.is_dir():
        return source_tree
    # Imported here so the ROS-free core works without ament on the path.
    from ament_index_python.packages import (get_package_share_directory,
                                             PackageNotFoundError)
    try:
        return Path(get_package_share_directory(PACKAGE)) / 'config'
    except (PackageNotFoundError, EnvironmentError):
        return Path(sys.prefix) / 'share' / PACKAGE / 'config'


def config_path(name):
    """Return the path of the configuration file ``name`` (e.g. ``'fuzzy.yaml'``)."""
    return config_dir() / name


def parse_yaml(text):
    """
    Return the document of the YAML string ``text``, as ``yaml.safe_load`` does.

    :raises yaml.YAMLError: if ``text`` is not valid YAML. The error is the pure-Python
        parser's, whose message quotes the offending line with a caret under the fault;
        libyaml's names only the line and column.
    """
    try:
        return yaml.load(text, Loader=_FAST_LOADER)
    except yaml.YAMLError:
        yaml.safe_load(text)
        raise


def load_config(path, build, error):
    """
    Return ``build(data, base_dir=..., source=...)`` of the YAML file ``path``.

    ``build`` turns the parsed mapping into a validated object; invalid YAML and every
    ValueError or TypeError it raises come out as ``error`` (a ValueError subclass) with
    the file named, so the user knows where to look.
    """
    path = Path(path)
    try:
        data = parse_yaml(path.read_text())
    except yaml.YAMLError as exc:
        raise error(f'{path}: not valid YAML: {exc}') from exc
    try:
        return build(data, base_dir=path.parent, source=str(path))
    except (TypeError, ValueError) as exc:
        raise error(f'{path}: {exc}') from exc
