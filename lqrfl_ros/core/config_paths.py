"""
Locate the package's ``config`` directory, and read YAML files, the package's and the user's.

Every YAML document the project reads goes through :func:`parse_yaml`, and every YAML file
through :func:`read_yaml_file`; both are bounded, so a file a user names (a params file, a
campaign, a scenario file) cannot exhaust the memory or hang the command: only regular
files of at most :data:`MAX_YAML_BYTES` are read, and a document whose aliases expand it to
more than :data:`MAX_YAML_NODES` nodes is refused before it is built.
"""

import os
from pathlib import Path
import stat
import sys

import yaml

PACKAGE = 'lqrfl_ros'
# libyaml's parser where PyYAML was built with it (doc/performance.md: start-up).
_FAST_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
# The largest YAML file read (bytes): the package's largest, config/params.yaml, is 9 KB.
MAX_YAML_BYTES = 1 << 20
# The most nodes a document may have with every alias expanded: what a reader of the
# document walks through (an alias bomb of a few hundred bytes expands to 10**9 nodes).
MAX_YAML_NODES = 100_000


class YamlFileError(ValueError):
    """A YAML file that cannot be read or is not valid YAML; the message names the file."""


class YamlExpansionError(yaml.YAMLError):
    """A document whose aliases expand it beyond :data:`MAX_YAML_NODES` nodes, or into itself."""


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


def _expanded_nodes(root):
    """
    Return the number of nodes of the node graph ``root`` with every alias expanded.

    An alias is the node it names, shared: the graph is walked once per node (iteratively,
    so no nesting depth overflows the stack), each node's expanded size the sum of its
    children's. Raise :class:`YamlExpansionError` past :data:`MAX_YAML_NODES`, or for an
    alias inside the node it names (a document that would expand for ever).
    """
    sizes, pending = {}, [(root, False)]
    while pending:
        node, children_done = pending.pop()
        if children_done:
            size = 1 + sum(sizes[id(child)] for child in _children(node))
            if size > MAX_YAML_NODES:
                raise YamlExpansionError(
                    f'it has more than {MAX_YAML_NODES} nodes with its aliases (*name) expanded: '
                    'split it, or use fewer aliases')
            sizes[id(node)] = size
            continue
        if id(node) in sizes:
            if sizes[id(node)] is None:
                raise YamlExpansionError('an alias (*name) refers to a node that contains '
                                         'it, which would expand for ever')
            continue
        sizes[id(node)] = None
        pending.append((node, True))
        pending.extend((child, False) for child in _children(node))
    return sizes[id(root)]


def _children(node):
    if isinstance(node, yaml.SequenceNode):
        return node.value
    if isinstance(node, yaml.MappingNode):
        return [item for pair in node.value for item in pair]
    return ()


def _bounded_load(text, loader_class):
    """Return the document of ``text``, refused before it is built if it expands too far."""
    loader = loader_class(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _expanded_nodes(node)
        return loader.construct_document(node)
    finally:
        loader.dispose()


def parse_yaml(text):
    """
    Return the document of the YAML string ``text``, as ``yaml.safe_load`` does.

    :raises yaml.YAMLError: if ``text`` is not valid YAML. The error is the pure-Python
        parser's, whose message quotes the offending line with a caret under the fault;
        libyaml's names only the line and column.
    :raises YamlExpansionError: if its aliases expand it beyond :data:`MAX_YAML_NODES`.
        Collections nested more than 1000 deep are refused as libyaml refuses them.
    """
    try:
        return _bounded_load(text, _FAST_LOADER)
    except YamlExpansionError:
        raise
    except yaml.YAMLError as exc:
        # libyaml refuses collections nested deeper than 1000 levels; the pure-Python
        # parser has no such bound, and takes time quadratic in the depth to get there.
        if getattr(exc, 'problem', None) != 'exceeded maximum nesting depth':
            _bounded_load(text, yaml.SafeLoader)
        raise


def read_text_file(path, max_bytes=MAX_YAML_BYTES):
    """
    Return the text of the regular file ``path`` of at most ``max_bytes`` bytes (UTF-8).

    A FIFO, a device (``/dev/zero``), a directory or a larger file is refused at once,
    without reading it: opening does not wait for a FIFO's writer, and no more than
    ``max_bytes + 1`` bytes are ever read.

    :raises YamlFileError: naming the file and what is wrong with it.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        raise YamlFileError(f'{path}: cannot read: {exc.strerror}') from exc
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise YamlFileError(f'{path}: not a regular file ({_file_kind(info.st_mode)}): '
                                'give the path of a YAML file')
        if info.st_size > max_bytes:
            raise _too_large(path, max_bytes)
        # Read to the bound whatever the size says: a file may grow, and /proc's say 0.
        chunks, size = [], 0
        while size <= max_bytes and (chunk := os.read(fd, max_bytes + 1 - size)):
            chunks.append(chunk)
            size += len(chunk)
    finally:
        os.close(fd)
    data = b''.join(chunks)
    if len(data) > max_bytes:
        raise _too_large(path, max_bytes)
    try:
        return data.decode('utf-8')
    except UnicodeDecodeError as exc:
        raise YamlFileError(f'{path}: not UTF-8 text: {exc}') from exc


def _too_large(path, max_bytes):
    return YamlFileError(f'{path}: larger than {max_bytes} bytes, the most a YAML file read '
                         'here may have')


def _file_kind(mode):
    kinds = ((stat.S_ISFIFO, 'a FIFO'), (stat.S_ISCHR, 'a character device'),
             (stat.S_ISBLK, 'a block device'), (stat.S_ISDIR, 'a directory'),
             (stat.S_ISSOCK, 'a socket'))
    return next((kind for test, kind in kinds if test(mode)), 'not a file')


def read_yaml_file(path):
    """
    Return the document of the YAML file ``path``, read and parsed within the bounds.

    :raises YamlFileError: if it cannot be read, is not a regular file, is larger than
        :data:`MAX_YAML_BYTES`, is not valid YAML or expands too far; the message names
        the file.
    """
    text = read_text_file(path)
    try:
        return parse_yaml(text)
    except yaml.YAMLError as exc:
        raise YamlFileError(f'{path}: not valid YAML: {exc}') from exc


def load_config(path, build, error):
    """
    Return ``build(data, base_dir=..., source=...)`` of the YAML file ``path``.

    ``build`` turns the parsed mapping into a validated object; invalid YAML and every
    ValueError or TypeError it raises come out as ``error`` (a ValueError subclass) with
    the file named, so the user knows where to look.
    """
    path = Path(path)
    try:
        data = read_yaml_file(path)
    except YamlFileError as exc:
        raise error(str(exc)) from exc
    try:
        return build(data, base_dir=path.parent, source=str(path))
    except (TypeError, ValueError) as exc:
        raise error(f'{path}: {exc}') from exc
