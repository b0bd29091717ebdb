"""
The headline results: what the README and doc/ show, distilled from the commands' outputs.

Each headline has a source (the JSON a command writes: ``lqrfl reproduce --json``,
``lqrfl robustness``, ``lqrfl tune``, ``lqrfl score``), a ``summary`` that keeps only what
the headline shows, and a ``render`` that writes the summary as Markdown. ``lqrfl results``
writes both into ``doc/results/`` (the summary as JSON, its rendering as Markdown beside
it, both named after the headline) and puts each Markdown block into the README
between ``<!-- results: NAME -->`` and ``<!-- /results -->``; a test renders every
committed summary again and compares it with the committed block and with the README, so
no number in them is typed by hand.

Claims name their conditions: a paired comparison is shown per scenario and per stratum
(``analysis/strata.py``), with the verdict at the Holm-corrected level :data:`ALPHA`.
"""

from dataclasses import dataclass
import json
import math
from pathlib import Path
import re
import textwrap

#: The family-wise significance level of the verdicts.
ALPHA = 0.05
#: Where the summaries and their Markdown live, under the source tree.
RESULTS_DIR = 'doc/results'
BEGIN = '<!-- results: {name} -->'
END = '<!-- /results -->'
_BLOCK = re.compile(r'<!-- results: (?P<name>[a-z0-9_]+) -->\n(?P<body>.*?)<!-- /results -->',
                    re.DOTALL)


class HeadlineError(ValueError):
    """A results file that lacks what a headline needs; the message says which."""


def _number(value, digits=3):
    """Return ``value`` with ``digits`` significant digits; 'n/a' for None or NaN."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return 'n/a'
    return f'{value:.{digits}g}'


def _paragraph(text):
    """Return ``text`` wrapped as the Markdown pages are."""
    return textwrap.fill(text, 90, break_on_hyphens=False)


def _need(data, key, source):
    if not isinstance(data, dict) or key not in data:
        raise HeadlineError(f'{source}: no {key!r}; write it with a current lqrfl command')
    return data[key]


def _verdict(pair, a, b):
    """Return which of ``a`` and ``b`` is better on ``pair`` at :data:`ALPHA`, or a tie."""
    p, diff = pair.get('p_holm'), pair.get('median_rel_diff_pct')
    if p is None or diff is None or not math.isfinite(p) or p >= ALPHA:
        return 'no difference'
    return f'{a} better' if diff < 0 else f'{b} better'


def _condition(pair):
    """Return the stratum of ``pair`` as a table row names it."""
    if pair.get('param') is None:
        return 'all arms'
    if pair.get('bin') is None:
        return f'{pair["param"]} = {pair["value"]:g}'
    lo, hi = pair['bin']
    return f'{pair["param"]} in [{lo:.3g}, {hi:.3g}]'


# ---------------------------------------------------------------------------- Table 4


def table4_summary(data, source='reproduce --json'):
    """Return the Table 4 summary of ``lqrfl reproduce --json`` output."""
    from lqrfl_ros.analysis.reproduction import LABELS, METRIC_KEYS
    return {label: {joint: {key: _need(_need(_need(data, label, source), joint, source),
                                       key, source) for key in METRIC_KEYS}
                    for joint in ('joint1', 'joint2')} for label in LABELS}


def table4_render(summary):
    """Return the Table 4 block: measured beside the paper, and the verdict in words."""
    from lqrfl_ros.analysis.reproduction import comparison_table, LABELS, PAPER_TABLE4
    lqr, lqrfl = (summary[label] for label in LABELS)
    faster = all(_lt(lqrfl[j]['ts'], lqr[j]['ts']) for j in ('joint1', 'joint2'))
    smaller = all(_lt(lqrfl[j]['overshoot_pct'], lqr[j]['overshoot_pct'])
                  for j in ('joint1', 'joint2'))
    rises = all(_lt(lqrfl[j]['tr'], lqr[j]['tr']) for j in ('joint1', 'joint2'))
    ratios = [paper[key] / lqr[joint][key]
              for joint, paper in PAPER_TABLE4[LABELS[0]].items()
              for key in ('td', 'tr', 'tp', 'ts') if lqr[joint][key]]
    words = _paragraph(
        f'On the nominal arm, {LABELS[1]} '
        f'{"settles" if faster else "does not settle"} faster than {LABELS[0]} on both '
        f'joints, with {"less" if smaller else "not less"} overshoot on both, and '
        f'{"rises" if rises else "does not rise"} faster. The paper\'s {LABELS[0]} times '
        f'(td, tr, tp, ts) are {min(ratios):.1f} to {max(ratios):.1f} times the measured '
        'ones.')
    return comparison_table(summary) + '\n\n' + words + '\n'


def _lt(a, b):
    return a is not None and b is not None and a < b


# ------------------------------------------------------------------------- robustness


def robustness_summary(data, source='robustness results.json'):
    """Return the robustness summary: per scenario and controller, and the paired strata."""
    campaign = _need(data, 'campaign', source)
    rows = [{'scenario': r['scenario'], 'controller': r['controller'],
             'itae_median': r['metrics']['itae']['median'],
             'itae_p95': r['metrics']['itae']['p95'], 'success_pct': r['success_pct']}
            for r in _need(data, 'results', source)]
    pairs = [{key: pair[key] for key in ('a', 'b', 'scenario', 'param', 'value', 'bin', 'n',
                                         'median_rel_diff_pct', 'ci95', 'p_holm')}
             for pair in data.get('pairs', []) if pair['metric'] == 'itae']
    return {'samples': campaign['samples'], 'seed': campaign['seed'],
            'uncertain': campaign.get('uncertain', {}), 'success': campaign.get('success'),
            'scenarios': campaign['scenarios'],
            'controllers': [c['label'] for c in campaign['controllers']],
            'rows': rows, 'pairs': pairs}


def robustness_render(summary):
    """Return the robustness block: ITAE per controller and scenario, the pairs in short."""
    scenarios = summary['scenarios']
    cells = {(r['scenario'], r['controller']): r for r in summary['rows']}
    success = summary.get('success')
    criterion = '' if not success else (
        f' (final error within {success["final_error_deg"]:g} deg, torque at the limit at '
        f'most {success["max_saturation_pct"]:g} % of the time, no divergence)')
    lines = [_paragraph(f'{summary["samples"]} sampled arms (seed {summary["seed"]}); ITAE '
                        '(rad s^2) median / p95 over the arms, and the share of arms that '
                        f'succeed{criterion}:'), '',
             '| controller | ' + ' | '.join(scenarios) + ' | success ' + ' / '.join(scenarios)
             + ' |', '|---|' + '---|' * (len(scenarios) + 1)]
    for label in summary['controllers']:
        row = [cells.get((s, label)) for s in scenarios]
        lines.append(f'| `{label}` | ' + ' | '.join(
            f'{_number(r["itae_median"])} / {_number(r["itae_p95"])}' if r else 'n/a'
            for r in row) + ' | ' + ' / '.join(
            _number(r['success_pct']) if r else 'n/a' for r in row) + ' % |')
    lines += pair_overview(summary['pairs'], scenarios, 'ITAE')
    return '\n'.join(lines) + '\n'


def robustness_by_condition(summary):
    """Return what the arms were drawn from, and the robustness pairs in full."""
    drawn = '; '.join(f'{name} {text}' for name, text in summary.get('uncertain', {}).items())
    lines = [_paragraph(f'The {summary["samples"]} arms are drawn: {drawn}.')] if drawn else []
    return '\n'.join(lines + pair_tables(summary['pairs'], summary['scenarios'], 'ITAE')) + \
        '\n'


def _pairs_by_name(pairs):
    by_pair = {}
    for pair in pairs:
        by_pair.setdefault((pair['a'], pair['b']), []).append(pair)
    return by_pair


def pair_overview(pairs, scenarios, metric):
    """
    Return one short table of every compared pair: a row per pair and scenario.

    Each row has the whole campaign's cell (as :func:`pair_tables` writes it) and the
    strata where each of the two is better (Holm-corrected); the other strata show no
    difference.
    """
    by_pair = _pairs_by_name(pairs)
    if not by_pair:
        return []
    lines = ['', _paragraph(
        f'A against B, {metric} per arm: (A - B) / B in % [95 % interval] on all arms, and '
        f'the strata where each is better (Holm-corrected, p < {ALPHA:g}; in the others '
        'they do not differ):'), '',
        '| A against B | scenario | all arms | A better | B better |', '|---|---|---|---|---|']
    for (a, b), items in by_pair.items():
        for scenario in scenarios:
            rows = [p for p in items if p['scenario'] == scenario]
            if not rows:
                continue
            whole = [p for p in rows if p.get('param') is None]
            better = {a: [], b: []}
            for pair in rows:
                verdict = _verdict(pair, a, b)
                if pair.get('param') is not None and verdict != 'no difference':
                    better[verdict[:-len(' better')]].append(_condition(pair))
            lines.append(f'| `{a}` against `{b}` | {scenario} | '
                         f'{_cell(whole[0], a, b) if whole else "n/a"} | '
                         f'{", ".join(better[a]) or "none"} | '
                         f'{", ".join(better[b]) or "none"} |')
    return lines


def _cell(pair, a, b):
    lo, hi = pair['ci95']
    return (f'{_signed(pair["median_rel_diff_pct"])} [{_signed(lo)}, {_signed(hi)}] '
            f'n={pair["n"]}, {_verdict(pair, a, b)}')


def pair_tables(pairs, scenarios, metric):
    """
    Return one table per compared pair: a row per condition, a column per scenario.

    A cell is the median over the arms of ``(A - B) / B`` in %, its 95 % bootstrap
    interval, and the verdict at the Holm-corrected level :data:`ALPHA`; a closing line
    counts the verdicts.
    """
    lines = []
    for (a, b), items in _pairs_by_name(pairs).items():
        conditions, cells, counts = [], {}, {}
        for pair in items:
            condition = _condition(pair)
            if condition not in conditions:
                conditions.append(condition)
            verdict = _verdict(pair, a, b)
            counts[verdict] = counts.get(verdict, 0) + 1
            cells[(condition, pair['scenario'])] = _cell(pair, a, b)
        present = [s for s in scenarios if any(p['scenario'] == s for p in items)]
        lines += ['', _paragraph(f'`{a}` against `{b}`, {metric} per arm, (A - B) / B in % '
                                 f'[95 % interval], Holm-corrected verdict at p < {ALPHA:g}:'),
                  '',
                  '| condition | ' + ' | '.join(present) + ' |',
                  '|---|' + '---|' * len(present)]
        for condition in conditions:
            lines.append(f'| {condition} | ' + ' | '.join(
                cells.get((condition, s), 'n/a') for s in present) + ' |')
        total = sum(counts.values())
        lines += ['', f'Of {total} comparisons (conditions x scenarios): ' + ', '.join(
            f'{counts[key]} {key}' for key in sorted(counts)) + '.']
    return lines


def _signed(value):
    if value is None or not math.isfinite(value):
        return 'n/a'
    return f'{value:+.2f}'


# ----------------------------------------------------------------------------- tuning


def tuning_summary(data, source='tune results.json'):
    """Return the tuning summary: the held-out costs, and the paired tests per stratum."""
    held_out = _need(data, 'held_out', source)
    scenarios, labels = [], []
    for key in held_out:
        scenario, label = key.split('|', 1)
        if scenario not in scenarios:
            scenarios.append(scenario)
        if label not in labels:
            labels.append(label)
    pairs = [{key: pair[key] for key in ('a', 'b', 'scenario', 'param', 'value', 'bin', 'n',
                                         'median_rel_diff_pct', 'ci95', 'p_holm')}
             for pair in data.get('pairs', []) if pair.get('metric', 'cost') == 'cost']
    return {'trials': _need(data, 'trials', source), 'seeds': _need(data, 'seeds', source),
            'cost': _need(data, 'cost', source), 'scenarios': scenarios, 'labels': labels,
            'cost_median': {key: value['median'] for key, value in held_out.items()},
            # The tuned controllers: one cost per optimizer seed.
            'tuned': sorted({key.split('|', 1)[1] for key, value in held_out.items()
                             if len(value.get('per_seed', ())) > 1}),
            'pairs': pairs}


def _tuning_setup(summary):
    cost = ' + '.join(f'{weight:g} x {key}' for key, weight in summary['cost'].items())
    return (f'{summary["trials"]} trials per seed, seeds '
            f'{", ".join(str(s) for s in summary["seeds"])}; cost {cost}, mean over the '
            'held-out arms (tuned: median over the seeds)')


def tuning_render(summary):
    """Return the tuning block in short: the tuned designs against each other, by scenario."""
    tuned = [pair for pair in summary['pairs'] if pair['a'] in summary['tuned']]
    lines = pair_overview(tuned, summary['scenarios'], 'cost')
    return '\n'.join([_paragraph(_tuning_setup(summary) + '.')] + lines) + '\n'


def tuning_by_condition(summary):
    """Return the tuning block in full: the held-out costs, then the pairs by condition."""
    labels, scenarios = summary['labels'], summary['scenarios']
    lines = [_paragraph(_tuning_setup(summary) + ':'), '',
             '| scenario | ' + ' | '.join(f'`{label}`' for label in labels) + ' |',
             '|---|' + '---|' * len(labels)]
    for scenario in scenarios:
        lines.append(f'| {scenario} | ' + ' | '.join(
            _number(summary['cost_median'].get(f'{scenario}|{label}')) for label in labels)
            + ' |')
    lines += pair_tables(summary['pairs'], scenarios, 'cost')
    return '\n'.join(lines) + '\n'


# ----------------------------------------------------------------------------- Pareto


def pareto_summary(data, source='pareto results.json'):
    """Return the Pareto summary: per scenario and stratum, each point's verdict."""
    rows = []
    for item in _need(data, 'pareto', source):
        for point in item['points']:
            rows.append({'scenario': item['scenario'], 'param': item['param'],
                         'value': item['value'], 'bin': item['bin'],
                         'label': point['label'], 'verdict': point['verdict'],
                         'itae': point['itae'], 'control_energy': point['control_energy'],
                         'hv_front_only': point['hv_front_only'],
                         'hv_point_only': point['hv_point_only'],
                         'beyond': point.get('beyond', []),
                         'front_size': len(item['front'])})
    return {'rows': rows}


def _pareto_verdict(row):
    return row['verdict'].replace('_', ' ') + ''.join(
        f", past the front's {'ITAE' if name == 'itae' else 'energy'} end"
        for name in row['beyond'])


def pareto_render(summary):
    """Return the Pareto block in short: per scenario and point, all arms and the strata."""
    rows = summary['rows']
    labels = list(dict.fromkeys(row['label'] for row in rows))
    scenarios = list(dict.fromkeys(row['scenario'] for row in rows))
    lines = [_paragraph(
        'Each point against the front of the fixed-weight LQR designs the search found, on '
        'the held-out arms (ITAE, control energy): the verdict on all arms, then how the '
        'payload strata split. "past the front\'s ... end": the point is better in that '
        'objective than every design of the front, where the front has none to compare it '
        'with.'), '', '| scenario | ' + ' | '.join(f'`{label}`' for label in labels) + ' |',
        '|---|' + '---|' * len(labels)]
    for scenario in scenarios:
        cells = []
        for label in labels:
            mine = [row for row in rows if row['scenario'] == scenario and row['label'] == label]
            whole = [row for row in mine if row['param'] is None]
            counts = {}
            for row in mine:
                if row['param'] is not None:
                    verdict = _pareto_verdict(row)
                    counts[verdict] = counts.get(verdict, 0) + 1
            strata = '; '.join(f'{counts[key]} {key}' for key in sorted(counts))
            cells.append((_pareto_verdict(whole[0]) if whole else 'n/a')
                         + (f' (strata: {strata})' if strata else ''))
        lines.append(f'| {scenario} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


def pareto_by_condition(summary):
    """Return the Pareto block in full: each point against the front, by condition."""
    lines = [_paragraph(
        'Each point against the front of the fixed-weight LQR designs the search found, on '
        'the held-out arms (ITAE, control energy); the hypervolume only the front covers, '
        'and only the point covers. "past the front\'s ITAE end": the point has a lower '
        'ITAE than every design of the front, where the front has no design to compare '
        'it with.'), '',
             '| scenario | condition | point | ITAE | energy | verdict | front only | '
             'point only |', '|---|---|---|---|---|---|---|---|']
    counts = {}
    for row in summary['rows']:
        verdict = _pareto_verdict(row)
        counts[verdict] = counts.get(verdict, 0) + 1
        lines.append(f'| {row["scenario"]} | {_condition(row)} | `{row["label"]}` | '
                     f'{_number(row["itae"])} | {_number(row["control_energy"])} | '
                     f'{verdict} | {_number(row["hv_front_only"])} | '
                     f'{_number(row["hv_point_only"])} |')
    lines += ['', f'Of {len(summary["rows"])} points: ' + ', '.join(
        f'{counts[key]} {key}' for key in sorted(counts)) + '.']
    return '\n'.join(lines) + '\n'


# ------------------------------------------------------------------------------ score


def score_summary(data, source='score results.json'):
    """Return the score summary: the settings the leaderboard names, and every score."""
    settings = _need(data, 'score', source)
    scores = _need(data, 'scores', source)
    return {'scenario': settings['scenario'], 'seed': settings['seed'],
            'references': list(settings['references']), 'success': settings['success'],
            'categories': list(settings['categories']), 'scores': scores}


def score_render(summary):
    """Return the score block: the leaderboard, best overall first."""
    # Imported here: the other headlines need none of the score's modules.
    from lqrfl_ros.analysis.score.scores import leaderboard
    success = summary['success']
    lines = [_paragraph(
        f'On the `{summary["scenario"]}` arm (seed {summary["seed"]}), references '
        f'{", ".join(summary["references"])}: per category the share of its levels passed (a '
        'level passes if more than half of its repetitions succeed: final error within '
        f'{success["final_error_deg"]:g} deg, torque at the limit at most '
        f'{success["max_saturation_pct"]:g} % of the time, no divergence, on every '
        'reference), overall their mean:'), '']
    return '\n'.join(lines + leaderboard(summary['categories'], summary['scores'])) + '\n'


@dataclass(frozen=True)
class Headline:
    """One headline: what it is made from, and its blocks (name: render of the summary)."""

    name: str
    source: str
    summary: object
    renders: dict


#: Every headline, by the name of its summary in doc/results/; each block is a Markdown
#: file there, of the block's name.
HEADLINES = {h.name: h for h in (
    Headline('table4', 'lqrfl reproduce --json FILE', table4_summary,
             {'table4': table4_render}),
    Headline('robustness', 'lqrfl robustness (results.json)', robustness_summary,
             {'robustness': robustness_render,
              'robustness_by_condition': robustness_by_condition}),
    Headline('tuning', 'lqrfl tune (results.json)', tuning_summary,
             {'tuning': tuning_render, 'tuning_by_condition': tuning_by_condition}),
    Headline('tuning_real', 'lqrfl tune --config config/tuning/real_arm.yaml (results.json)',
             tuning_summary, {'tuning_real': tuning_render,
                              'tuning_real_by_condition': tuning_by_condition}),
    Headline('pareto', 'lqrfl tune --objectives (results.json)', pareto_summary,
             {'pareto': pareto_render, 'pareto_by_condition': pareto_by_condition}),
    Headline('score', 'lqrfl score (results.json)', score_summary, {'score': score_render}),
)}


def blocks(text):
    """Return ``{name: body}`` of the results blocks in ``text``."""
    return {match['name']: match['body'] for match in _BLOCK.finditer(text)}


def splice(text, name, body):
    """Return ``text`` with the body of block ``name`` replaced by ``body``."""
    begin = BEGIN.format(name=name)
    if begin not in text:
        raise HeadlineError(f'no {begin} in the file: add the block where it belongs')
    return _BLOCK.sub(lambda m: (m.group(0) if m['name'] != name else
                                 f'{begin}\n{body}{END}'), text)


def summary_path(root, name):
    """Return the committed summary of headline ``name`` under the source tree ``root``."""
    return Path(root) / RESULTS_DIR / f'{name}.json'


def write_summary(root, name, data):
    """Distill ``data`` (the output of the headline's command) into its summary file."""
    headline = HEADLINES[name]
    path = summary_path(root, name)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(headline.summary(data, headline.source), indent=1) + '\n')
    return path


def generated_files(root):
    """
    Return ``{path: text}``: what every generated file under ``root`` must hold.

    That is each summary's Markdown (beside its JSON in ``doc/results/``) and every README.md or
    doc/*.md that has a results block, with its blocks rendered from the summaries.
    """
    root = Path(root)
    bodies = {}
    for path in sorted((root / RESULTS_DIR).glob('*.json')):
        if path.stem not in HEADLINES:
            raise HeadlineError(f'{path}: no headline of that name; one of '
                                f'{", ".join(HEADLINES)}')
        summary = json.loads(path.read_text())
        for block, render in HEADLINES[path.stem].renders.items():
            bodies[block] = render(summary)
    files = {root / RESULTS_DIR / f'{name}.md': body for name, body in bodies.items()}
    for page in [root / 'README.md'] + sorted((root / 'doc').glob('*.md')):
        if not page.is_file():
            continue
        text = new = page.read_text()
        for name in blocks(text):
            if name not in bodies:
                raise HeadlineError(f'{page}: block {name!r} has no summary in {RESULTS_DIR}'
                                    ': run lqrfl results with its source')
            new = splice(new, name, bodies[name])
        if new != text or blocks(text):
            files[page] = new
    return files
