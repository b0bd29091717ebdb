"""The count and seed checks shared by the campaign and the tuning files."""

from lqrfl_ros.analysis.robustness.campaign import campaign_from_dict
from lqrfl_ros.analysis.robustness.errors import RobustnessError
from lqrfl_ros.core.config_paths import config_path
from lqrfl_ros.core.validation import as_count, as_positive_int
from lqrfl_ros.tuning.config import tuning_from_dict, TuningError
import pytest
import yaml


class OwnError(ValueError):
    pass


@pytest.mark.parametrize('value', [0, -1, 1.0, '3', True, None])
def test_a_positive_int_is_an_int_of_at_least_one(value):
    with pytest.raises(OwnError, match=f'^n must be a positive integer, got {value!r}$'):
        as_positive_int(value, 'n', OwnError)


@pytest.mark.parametrize('value, minimum, message', [
    (-1, 0, 'a non-negative integer'), (2.0, 0, 'a non-negative integer'),
    (False, 0, 'a non-negative integer'), (1, 2, 'an integer >= 2')])
def test_a_count_is_an_int_of_at_least_its_minimum(value, minimum, message):
    with pytest.raises(OwnError, match=f'^k must be {message}, got {value!r}$'):
        as_count(value, 'k', OwnError, minimum)


def test_counts_that_pass_are_returned_unchanged():
    assert as_count(0, 'k') == 0 and as_count(7, 'k', minimum=2) == 7
    assert as_positive_int(1, 'n') == 1


@pytest.mark.parametrize('key, value, message', [
    ('samples', 0, 'samples must be a positive integer, got 0'),
    ('chunk_size', 2.5, 'chunk_size must be a positive integer, got 2.5'),
    ('seed', -2, 'seed must be a non-negative integer, got -2'),
    ('overlay_samples', True, 'overlay_samples must be a non-negative integer, got True'),
])
def test_a_campaign_file_refuses_bad_counts_with_its_own_error(key, value, message):
    data = yaml.safe_load(config_path('robustness/default.yaml').read_text())
    data[key] = value
    with pytest.raises(RobustnessError, match=f'^{message}$'):
        campaign_from_dict(data)


@pytest.mark.parametrize('key, value, message', [
    ('trials', 0, 'trials must be a positive integer, got 0'),
    ('batch', '4', "batch must be a positive integer, got '4'"),
    ('seeds', [0, -1], 'a seed must be a non-negative integer, got -1'),
])
def test_a_tuning_file_refuses_bad_counts_with_its_own_error(key, value, message):
    data = yaml.safe_load(config_path('tuning/default.yaml').read_text())
    data['campaign'] = str(config_path('robustness/default.yaml'))
    data[key] = value
    with pytest.raises(TuningError, match=f'^{message}$'):
        tuning_from_dict(data)
