"""The app's OpenAPI 3.1 document restated as OpenAPI 3.0.3, for the self-hosted Swagger UI.

The Swagger UI that ``swagger-ui-bundle`` ships (4.15) reads only ``openapi: 3.0.n`` documents;
FastAPI writes 3.1 (JSON Schema 2020-12). ``/openapi.json`` stays the 3.1 document (the
contract, what schemathesis tests); ``/docs`` reads this one, which differs only where 3.0
spells the same thing differently:

* ``anyOf``/``oneOf`` with ``{"type": "null"}`` and ``type: [T, "null"]`` -> ``nullable: true``
  (a lone ``$ref`` goes under ``allOf``: 3.0 ignores siblings of ``$ref``);
* ``const`` -> a one-value ``enum``; a schema's ``examples`` list -> ``example`` (its first);
* numeric ``exclusiveMinimum``/``exclusiveMaximum`` -> ``minimum``/``maximum`` plus the flag;
* ``contentMediaType`` (file uploads) is dropped next to ``format: binary``;
* the 3.1-only top-level keys (``webhooks``, ``jsonSchemaDialect``) are dropped.
"""

from __future__ import annotations

import copy
from typing import Any

_SUBSCHEMA_LISTS = ("allOf", "anyOf", "oneOf", "prefixItems")
_SUBSCHEMA = ("items", "not", "additionalProperties", "contains")
_SUBSCHEMA_MAPS = ("properties", "patternProperties", "$defs", "definitions")


def schema(node: Any) -> Any:
    """One JSON Schema 2020-12 schema as an OpenAPI 3.0 schema object (recursively)."""
    if not isinstance(node, dict):
        return node
    out = {}
    for key, value in node.items():
        if key in _SUBSCHEMA_LISTS and isinstance(value, list):
            out[key] = [schema(v) for v in value]
        elif key in _SUBSCHEMA:
            out[key] = schema(value)
        elif key in _SUBSCHEMA_MAPS and isinstance(value, dict):
            out[key] = {name: schema(v) for name, v in value.items()}
        else:
            out[key] = value
    for key in ("anyOf", "oneOf"):
        options = out.get(key)
        if isinstance(options, list) and {"type": "null"} in options:
            rest = [o for o in options if o != {"type": "null"}]
            del out[key]
            out["nullable"] = True
            if len(rest) == 1 and "$ref" in rest[0]:
                out["allOf"] = rest
            elif len(rest) == 1:
                out.update({k: v for k, v in rest[0].items() if k not in out})
            elif rest:
                out[key] = rest
    if isinstance(out.get("type"), list):
        types = [t for t in out["type"] if t != "null"]
        if len(types) < len(out["type"]):
            out["nullable"] = True
        if len(types) == 1:
            out["type"] = types[0]
        else:
            del out["type"]
            if types:
                out["anyOf"] = [{"type": t} for t in types]
    if "const" in out:
        out["enum"] = [out.pop("const")]
    if isinstance(out.get("examples"), list):
        examples = out.pop("examples")
        if examples and "example" not in out:
            out["example"] = examples[0]
    for bound, plain in (("exclusiveMinimum", "minimum"), ("exclusiveMaximum", "maximum")):
        if isinstance(out.get(bound), (int, float)) and not isinstance(out[bound], bool):
            out[plain], out[bound] = out[bound], True
    if out.get("format") == "binary":
        out.pop("contentMediaType", None)
    return out


def _content(content: dict) -> dict:
    return {media: {**body, **({"schema": schema(body["schema"])} if "schema" in body else {})}
            for media, body in content.items()}


def _with_schema(item: dict) -> dict:
    """A parameter or header: its schema converted."""
    return {**item, **({"schema": schema(item["schema"])} if "schema" in item else {})}


def _operation(operation: dict) -> dict:
    out = dict(operation)
    if "parameters" in out:
        out["parameters"] = [_with_schema(p) for p in out["parameters"]]
    if "requestBody" in out and "content" in out["requestBody"]:
        out["requestBody"] = {**out["requestBody"], "content": _content(out["requestBody"]["content"])}
    responses = {}
    for status, response in out.get("responses", {}).items():
        response = dict(response)
        if "content" in response:
            response["content"] = _content(response["content"])
        if "headers" in response:
            response["headers"] = {name: _with_schema(h) for name, h in response["headers"].items()}
        responses[status] = response
    if "responses" in out:
        out["responses"] = responses
    return out


def downgrade(document: dict) -> dict:
    """The whole document as OpenAPI 3.0.3 (the input is not changed)."""
    doc = copy.deepcopy(document)
    doc["openapi"] = "3.0.3"
    for key in ("webhooks", "jsonSchemaDialect"):
        doc.pop(key, None)
    doc["paths"] = {path: {method: (_operation(op) if isinstance(op, dict) and "responses" in op else op)
                           for method, op in item.items()}
                    for path, item in doc.get("paths", {}).items()}
    components = doc.get("components", {})
    if "schemas" in components:
        components["schemas"] = {name: schema(s) for name, s in components["schemas"].items()}
    return doc
