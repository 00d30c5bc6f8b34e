"""Model variants for parameter studies (catenary_ros/core/variants.py, `catenary run --set`)."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from catenary_ros.core.config import ConfigError, load_model_config
from catenary_ros.core.variants import model_variants, parse_assignment, set_key

SEED = Path(__file__).resolve().parents[1] / 'config' / 'seed_ktx.yaml'


def test_assignments_are_a_key_and_yaml_values():
    assert parse_assignment('contact_wire.tension_n=20000,22000.5') == ('contact_wire.tension_n', [20000, 22000.5])
    assert parse_assignment('numerics.method=modal, direct') == ('numerics.method', ['modal', 'direct'])
    assert parse_assignment('line.dropper_positions_m=[1, 2],[3, 4]') == ('line.dropper_positions_m', [[1, 2], [3, 4]])
    for bad in ('contact_wire.tension_n', '=5', 'contact_wire.tension_n=', 'contact wire.tension_n=5',
                'a..b=1', 'x=1,,2', 'x=[1'):
        with pytest.raises(ValueError):
            parse_assignment(bad)


def test_set_key_walks_mappings_and_lists():
    data = {'a': {'b': [{'c': 1}, {'c': 2}]}}
    set_key(data, 'a.b[1].c', 5)
    set_key(data, 'x.y', 'new')   # a missing mapping on the way is made (the parser then judges the key)
    assert data == {'a': {'b': [{'c': 1}, {'c': 5}]}, 'x': {'y': 'new'}}
    with pytest.raises(ValueError, match='no item 2'):
        set_key(data, 'a.b[2].c', 1)
    with pytest.raises(ValueError, match='not inside a mapping'):
        set_key(data, 'a.b.c', 1)


def test_variants_are_every_combination_parsed_like_the_file(tmp_path):
    variants = model_variants(SEED, ['contact_wire.tension_n=18000,22000', 'pantograph.masses[2].mass_kg=7.12,9'])
    assert [v.values for v in variants] == [
        {'contact_wire.tension_n': 18000, 'pantograph.masses[2].mass_kg': 7.12},
        {'contact_wire.tension_n': 18000, 'pantograph.masses[2].mass_kg': 9},
        {'contact_wire.tension_n': 22000, 'pantograph.masses[2].mass_kg': 7.12},
        {'contact_wire.tension_n': 22000, 'pantograph.masses[2].mass_kg': 9}]
    # the same model as a file edited by hand (the source text aside)
    data = yaml.safe_load(SEED.read_text())
    data['contact_wire']['tension_n'] = 22000
    data['pantograph']['masses'][2]['mass_kg'] = 9
    edited = tmp_path / 'edited.yaml'
    edited.write_text(yaml.safe_dump(data, sort_keys=False))
    by_hand = load_model_config(edited)
    assert variants[3].cfg.contact_wire == by_hand.contact_wire
    assert variants[3].cfg.pantographs == by_hand.pantographs
    assert variants[0].cfg.contact_wire.tension_n == 18000.0
    assert variants[3].label == 'contact_wire.tension_n=22000 pantograph.masses[2].mass_kg=9'
    assert [v.values for v in model_variants(SEED, [])] == [{}]


def test_a_bad_value_names_the_file_the_key_and_the_variant():
    with pytest.raises(ConfigError) as e:
        model_variants(SEED, ['contact_wire.tension_n=20000,-5'])
    assert str(SEED) in str(e.value) and 'contact_wire.tension_n' in str(e.value) and '-5' in str(e.value)
    with pytest.raises(ConfigError, match='unknown key'):
        model_variants(SEED, ['contact_wire.colour=red'])
    with pytest.raises(ValueError, match='once'):
        model_variants(SEED, ['contact_wire.tension_n=1', 'contact_wire.tension_n=2'])
