"""The repository stands on its own: a clone needs nothing outside it, and the README is short."""

from pathlib import Path
import subprocess

REPO = Path(__file__).resolve().parents[1]
README_MAX_LINES = 200
# Names of what a public clone does not have: the private reading notes, the directory
# beside the checkout, a task tracker.
OUTSIDE = ('NOTES.md', '../shared', 'shared/paper', 'the issue', 'issue #', 'issues show')


def tracked_text_files():
    """Return the paths of every tracked file that is text."""
    names = subprocess.run(['git', 'ls-files'], cwd=REPO, capture_output=True, text=True,
                           check=True).stdout.split()
    files = []
    for name in names:
        path = REPO / name
        try:
            files.append((name, path.read_text()))
        except (UnicodeDecodeError, FileNotFoundError):
            continue
    return files


def test_nothing_names_files_outside_the_repository_or_a_tracker():
    found = [(name, word) for name, text in tracked_text_files() for word in OUTSIDE
             if word.lower() in text.lower() and name != 'test/test_repository.py']
    assert found == []


def test_readme_is_short_and_its_links_exist():
    text = (REPO / 'README.md').read_text()
    assert len(text.splitlines()) <= README_MAX_LINES
    for part in text.split('](')[1:]:
        target = part.split(')')[0].split('#')[0]
        if target and not target.startswith('http'):
            assert (REPO / target).exists(), target
