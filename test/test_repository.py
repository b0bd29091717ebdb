"""The repository stands on its own: a clone needs nothing outside it, and the README is short."""

from pathlib import Path
import re
import subprocess

REPO = Path(__file__).resolve().parents[1]
README_MAX_LINES = 200
# A relative path that climbs out of the file's directory ("../x", "../../y/z").
CLIMBING_PATH = re.compile(r'(?:\.\./)+[\w./-]*')
# A Markdown file named in the text.
MARKDOWN_NAME = re.compile(r'\b[\w-]+\.md\b')
# The Markdown files the commands write (not in the repository, but on the user's disk).
WRITTEN_MARKDOWN = {'report.md'}
# References to a task tracker, which a clone does not have.
TRACKER = re.compile(r'\bissues?\s+(?:#\d+|show\b)|\bthe issue\b', re.IGNORECASE)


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
    """Paths stay inside the clone, named Markdown files exist, no tracker is cited."""
    files = tracked_text_files()
    markdown = {Path(name).name for name, _ in files if name.endswith('.md')} | \
        WRITTEN_MARKDOWN
    found = []
    for name, text in files:
        if not name.startswith('test/'):
            # Tests may hand a hostile path to a node on purpose.
            for match in CLIMBING_PATH.finditer(text):
                target = ((REPO / name).parent / match.group(0)).resolve()
                if target != REPO and REPO not in target.parents:
                    found.append((name, match.group(0)))
        found += [(name, match.group(0)) for match in MARKDOWN_NAME.finditer(text)
                  if match.group(0) not in markdown]
        if name != 'test/test_repository.py':
            found += [(name, match.group(0)) for match in TRACKER.finditer(text)]
    assert found == []


def test_readme_is_short_and_its_links_exist():
    text = (REPO / 'README.md').read_text()
    assert len(text.splitlines()) <= README_MAX_LINES
    for part in text.split('](')[1:]:
        target = part.split(')')[0].split('#')[0]
        if target and not target.startswith('http'):
            assert (REPO / target).exists(), target
