"""config/foxglove_layout.json: valid, and every path it plots exists in the sim's messages."""
import json
import os

import pytest

pytest.importorskip('rclpy')

from recording_samples import topic_types  # noqa: E402

LAYOUT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'config',
                      'foxglove_layout.json')


def _panel_ids(node):
    if isinstance(node, str):
        return [node]
    return _panel_ids(node['first']) + _panel_ids(node['second'])


def _field_exists(msg_type, dotted):
    value = msg_type()
    for name in dotted.split('.'):
        if name not in type(value).get_fields_and_field_types():
            return False
        value = getattr(value, name)
    return isinstance(value, (float, int))


def test_layout_panels_and_plotted_paths_exist():
    with open(LAYOUT) as f:
        layout = json.load(f)
    panels = layout['configById']
    assert sorted(_panel_ids(layout['layout'])) == sorted(panels)
    types = dict(topic_types())
    from geometry_msgs.msg import PointStamped
    types['/catenary/support_uplift'] = PointStamped
    plotted = []
    for panel_id, config in panels.items():
        for path in config.get('paths', []):
            topic, _, field = path['value'].partition('.')
            assert topic in types, f'{panel_id}: unknown topic {topic}'
            assert _field_exists(types[topic], field), f'{panel_id}: {path["value"]}'
            plotted.append(topic)
    assert {'/contact/force', '/pantograph/panhead_height', '/catenary/uplift'} <= set(plotted)
    scene = next(c for k, c in panels.items() if k.startswith('3D!'))
    assert scene['topics']['/catenary/wire_profile']['visible'] is True
    assert types['/catenary/wire_profile'].__name__ == 'MarkerArray'
