"""
The one writer of the files the project generates from its own declarations.

``lqrfl params --write`` (config/params.yaml, doc/parameters.md), ``lqrfl results`` (the
results blocks and the summaries' Markdown) and ``python -m lqrfl_ros.tools.foxglove_layout
--write`` (config/foxglove_layout.json) all write through :func:`write_generated_file`.
Each text says at its top where it comes from and that it is not edited by hand where its
format has comments (the params file's ``#`` lines, a Markdown line; JSON has none); a
test fails when one differs from what its generator gives.
"""

import os
from pathlib import Path
import shutil
import tempfile

# The mode of a generated file that did not exist before (one that did keeps its own).
NEW_FILE_MODE = 0o644


def write_generated_file(path, text):
    """
    Write ``text`` to ``path`` whole or not at all, and return the path.

    The text goes to a temporary file beside ``path``, which then replaces it: a reader
    (a node reading its params file, a test comparing) never sees half a file, and a
    failed write leaves the old file as it was. Missing directories are made.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, temporary = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=path.parent)
    try:
        with os.fdopen(fd, 'w') as stream:
            stream.write(text)
        if path.exists():
            shutil.copymode(path, temporary)
        else:
            os.chmod(temporary, NEW_FILE_MODE)
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise
    return path
