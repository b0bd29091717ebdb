"""
The pass rule and the scores, as double_pendulum's robustness leaderboard counts them.

A level passes if more than half of its repetitions succeed (one repetition: if it
succeeds); a category's score is the share of its levels that pass (for the model
inaccuracy, of every parameter's levels together), and the overall score is the mean of
the categories' scores.
"""

import numpy as np


def level_passes(successes):
    """Return whether more than half of ``successes`` (one bool per repetition) are True."""
    successes = np.asarray(successes, dtype=bool)
    if successes.ndim != 1 or not successes.size:
        raise ValueError(f'give one success per repetition (a non-empty 1-D sequence), got '
                         f'shape {successes.shape}')
    return 2 * int(np.count_nonzero(successes)) > successes.size


def category_score(passed):
    """Return the share of levels passed, 0 to 1, of one bool per level."""
    passed = np.asarray(passed, dtype=bool)
    if passed.ndim != 1 or not passed.size:
        raise ValueError(f'give one bool per level (a non-empty 1-D sequence), got shape '
                         f'{passed.shape}')
    return float(np.count_nonzero(passed)) / passed.size


def overall_score(scores):
    """Return the mean of the category scores (``{category: score}``)."""
    if not scores:
        raise ValueError('give at least one category score')
    return float(np.mean(list(scores.values())))


def controller_scores(rows, categories):
    """
    Return ``{category: score, 'overall': mean}`` of one controller's level rows.

    ``rows`` are the rows of ``results.json`` (``category``, ``success``) of one
    controller; ``categories`` the category names in leaderboard order.
    """
    scores = {name: category_score([row['success'] for row in rows
                                    if row['category'] == name]) for name in categories}
    return {**scores, 'overall': overall_score(scores)}


def ranked(scores):
    """Return the controllers of ``scores`` best overall first, ties by name."""
    return sorted(scores, key=lambda name: (-scores[name]['overall'], name))


def leaderboard(categories, scores):
    """
    Return the lines of the leaderboard table (Markdown), best overall first.

    Equal overall scores share a rank, one past the number of better ones.
    """
    headers = ['rank', 'controller'] + list(categories) + ['overall']
    lines = ['| ' + ' | '.join(headers) + ' |', '|---' * len(headers) + '|']
    for name in ranked(scores):
        rank = 1 + sum(other['overall'] > scores[name]['overall'] for other in scores.values())
        lines.append('| ' + ' | '.join([str(rank), f'`{name}`'] + [
            f'{scores[name][key]:.3f}' for key in list(categories) + ['overall']]) + ' |')
    return lines
