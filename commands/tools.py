"""`ltmem tools`: the query tools with their input schemas (and, with --json, the output schemas the MCP server
publishes)."""

from __future__ import annotations

import argparse
import json

HELP = "list the query tools with their input schemas"


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON document (name, description, schemas)")


def run(args: argparse.Namespace) -> int:
    from ..tools.registry import TOOLS

    if args.json:
        doc = [
            {
                "name": t.name,
                "description": t.description,
                "input_schema": t.input_schema,
                "output_schema": t.output_schema,  # as the MCP server publishes it
            }
            for t in TOOLS
        ]
        print(json.dumps(doc, indent=2))
        return 0
    for t in TOOLS:
        props = t.input_schema.get("properties", {})
        required = set(t.input_schema.get("required", []))
        params = ", ".join(
            f"{name}{'' if name in required else '?'}: {_type(schema)}" for name, schema in props.items()
        )
        print(f"{t.name}({params})")
        print(f"    {t.description}")
    return 0


def _type(schema: dict[str, object]) -> str:
    variants = schema.get("anyOf")
    if isinstance(variants, list):
        return " | ".join(_type(s) for s in variants if isinstance(s, dict) and s.get("type") != "null")
    if "enum" in schema:
        return "|".join(str(v) for v in schema["enum"])  # type: ignore[attr-defined]
    if schema.get("type") == "array":
        items = schema.get("items")
        return f"list[{_type(items) if isinstance(items, dict) else 'any'}]"
    if "$ref" in schema:
        return str(schema["$ref"]).rsplit("/", 1)[-1]
    return str(schema.get("type", "any"))
