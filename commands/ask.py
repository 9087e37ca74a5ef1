"""`ltmem ask "question"`: question -> tool calls -> a typed answer (deterministic router or an LLM agent)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from ._common import add_environment, add_memory

HELP = "answer a question from the memory (deterministic router, or an LLM agent with --llm openai)"
EXIT_UNSUPPORTED = 2
"""Exit code of a question the memory cannot answer ("cannot answer from memory: ..."): not an error."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("question", help='e.g. "When did the scissors first appear?"')
    add_memory(parser)
    add_environment(parser)
    parser.add_argument("--json", action="store_true", help="print question, type, answer, text, tool_calls, tokens")
    parser.add_argument(
        "--llm",
        choices=("none", "openai"),
        default="none",
        help="none: deterministic router (default); openai: agent loop against an OpenAI-compatible endpoint "
        "($LTMEM_LLM_BASE_URL, $LTMEM_LLM_MODEL, $LTMEM_LLM_API_KEY)",
    )


def run(args: argparse.Namespace) -> int:
    from ..errors import LtMemError
    from ..store.opening import open_store
    from ..tools.ask import ask
    from ..tools.memory import Memory
    from ._common import check_memory_opens

    check_memory_opens(args.memory)
    store = open_store(args.memory, read_only=True)
    try:
        try:
            result = ask(Memory(store), args.question, environment=args.environment, llm=args.llm)
        except LtMemError as exc:
            if not args.json:
                raise
            doc: dict[str, Any] = {
                "question": args.question,
                "type": None,
                "answer": None,
                "text": f"error: {exc}",
                "tool_calls": [],
                "tokens": {"prompt": 0, "completion": 0, "tool_output": 0},
            }
            print(json.dumps(doc, ensure_ascii=False))
            print(f"ltmem ask: error: {exc}", file=sys.stderr)
            return 1
    finally:
        close = getattr(store, "close", None)
        if callable(close):
            close()
    if args.json:
        print(json.dumps(result.document(), ensure_ascii=False))
    else:
        print(result.text)
    if result.type == "unsupported":
        return EXIT_UNSUPPORTED
    return 0 if result.answered else 1
