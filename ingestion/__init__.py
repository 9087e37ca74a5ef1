"""Ingestion: session files in, the reasoning layer run over them in index order, the outcome committed.

- `ltmem.ingestion.session_files` reads `ltmem.session/v1` files: strict JSON, the shipped schema, and the checks
  a schema cannot make (finite numbers, unique ids, image paths inside the session's folder).
- `ltmem.ingestion.ingestor` checks everything before the first write, then runs each session through
  `ltmem.memory` and commits it to a store (`ltmem.store`), one transaction per session.

This layer sits between the kernel (`ltmem.models`, `ltmem.config`, `ltmem.errors`), the reasoning core and the
store on one side and the entry points (`ltmem.commands`, the evaluation harness) on the other. It imports neither
perception nor the query side: the models it may need, an image embedder and a label-similarity function, are
handed to it by whoever composes the application.
"""
