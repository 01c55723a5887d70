#!/usr/bin/env python3
"""Opens a run.mcap with PyPI's `mcap` reader, counts messages per topic and checks
every schema against the rules of Foxglove's JSON-schema reader (no $ref; objects
have type and properties; arrays have typed items; enums are oneOf numeric consts).

    python3 -m venv .venv && .venv/bin/pip install mcap
    .venv/bin/python tools/check_mcap.py runs/<run>/run.mcap
"""
import collections
import json
import sys

from mcap.reader import make_reader


def check(schema, path):
    if schema.get("type") != "object" or not isinstance(schema.get("properties"), dict):
        raise ValueError(f"{path}: an object needs type and properties")
    for key, field in schema["properties"].items():
        where = f"{path}.{key}"
        if "oneOf" in field:
            if not all(isinstance(a.get("const"), (int, float)) for a in field["oneOf"]):
                raise ValueError(f"{where}: enum values must be numeric consts")
            continue
        kind = field.get("type")
        if kind not in ("boolean", "string", "number", "integer", "object", "array"):
            raise ValueError(f"{where}: type {kind!r}")
        if kind == "object":
            check(field, where)
        if kind == "array":
            items = field.get("items", {})
            if items.get("type") not in ("boolean", "string", "number", "integer", "object"):
                raise ValueError(f"{where}: array items need a type")
            if items["type"] == "object":
                check(items, where + "[]")


def main(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for schema in summary.schemas.values():
            check(json.loads(schema.data), schema.name)
            print(f"schema {schema.name}: ok")
        counts = collections.Counter()
        for schema, channel, message in reader.iter_messages():
            json.loads(message.data)
            counts[channel.topic] += 1
    for topic, count in sorted(counts.items()):
        print(f"{topic}: {count} messages")


if __name__ == "__main__":
    main(sys.argv[1])
