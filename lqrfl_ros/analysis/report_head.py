"""The head every ``report.md`` starts with: title, description, input file, re-run command."""


def report_head(title, description, kind, source, command=None):
    """
    Return the first lines of a report: ``# title``, the description, then two bullets.

    ``kind`` names the input file (``'Experiment'``: "Experiment file: `source`"); the
    re-run bullet is left out without a ``command``.
    """
    lines = [f'# {title}', '']
    if description:
        lines += [description, '']
    lines.append(f'- {kind} file: `{source}`')
    if command:
        lines.append(f'- Re-run: `{command}`')
    return lines
