"""The one writer of generated files (core/generated_files.py): whole or not at all."""

import stat

from lqrfl_ros.core.generated_files import NEW_FILE_MODE, write_generated_file
import pytest


def test_a_generated_file_is_written_whole_with_its_directories_and_mode(tmp_path):
    path = tmp_path / 'made' / 'params.yaml'
    assert write_generated_file(path, 'a: 1\n') == path
    assert path.read_text() == 'a: 1\n'
    assert stat.S_IMODE(path.stat().st_mode) == NEW_FILE_MODE
    path.chmod(0o600)
    write_generated_file(path, 'a: 2\n')
    assert path.read_text() == 'a: 2\n' and stat.S_IMODE(path.stat().st_mode) == 0o600


def test_a_failed_write_leaves_the_old_file_and_no_temporary_one(tmp_path):
    path = tmp_path / 'layout.json'
    write_generated_file(path, '{}\n')
    with pytest.raises(TypeError):
        write_generated_file(path, b'not text')
    assert path.read_text() == '{}\n'
    assert [entry.name for entry in tmp_path.iterdir()] == ['layout.json']
