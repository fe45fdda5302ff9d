"""`flipbench schema`: print the JSON Schema of case files (cases/schema.json)."""

from __future__ import annotations

import json

from ..schema import Case


def json_schema() -> dict:
    schema = Case.model_json_schema(by_alias=True)
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "flipbench case, schema version 1"
    return schema


def schema_text() -> str:
    return json.dumps(json_schema(), indent=2, sort_keys=True) + "\n"


def register(sub) -> None:
    p = sub.add_parser("schema", help="print the case JSON Schema", description=__doc__)
    p.set_defaults(handler=run)


def run(args) -> int:
    print(schema_text(), end="")
    return 0
