"""Nested dicts <-> MCAP metadata records (which hold only str -> str).

Keys are flattened with dots and values JSON-encoded, so a record stays readable in
Foxglove / `mcap info` ("line.span_length_m": "65.0") and decodes back exactly. Records
written differently (a single "json" or "yaml" key, or plain strings) decode too.
"""
import json
from typing import Any, Dict

import yaml

CONFIG_RECORD = 'catenary_ros.config'          # the validated model config (cfg.to_dict())
PARAMETERS_RECORD = 'catenary_ros.parameters'  # the node's parameters at start


def encode_dict(data: Dict[str, Any]) -> Dict[str, str]:
    flat: Dict[str, str] = {}

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, dict) and value:
            for key, item in value.items():
                walk(f'{prefix}.{key}' if prefix else str(key), item)
        else:
            flat[prefix] = json.dumps(value, default=_jsonable)
    walk('', data)
    return flat


def _jsonable(value):
    if hasattr(value, 'tolist'):   # numpy arrays / scalars
        return value.tolist()
    if isinstance(value, (set, frozenset, tuple)):
        return list(value)
    return str(value)


def decode_dict(data: Dict[str, str], nested: bool = True) -> Dict[str, Any]:
    """Inverse of encode_dict (and of the sim node's flatten). nested=False keeps dotted keys
    as they are (ROS parameter names may contain dots)."""
    if set(data) == {'json'}:
        return json.loads(data['json'])
    if set(data) == {'yaml'}:
        return yaml.safe_load(data['yaml']) or {}
    out: Dict[str, Any] = {}
    for key, text in data.items():
        try:
            value = json.loads(text)
        except ValueError:
            value = text
        if not nested:
            out[key] = value
            continue
        node = out
        parts = key.split('.')
        for part in parts[:-1]:
            child = node.get(part)
            if not isinstance(child, dict):
                child = node[part] = {} if child is None else {'': child}
            node = child
        node[parts[-1]] = value
    return out
