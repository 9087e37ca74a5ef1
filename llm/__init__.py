"""LLM adapters shared by both sides: the OpenAI-compatible client (`client`), used by the write side's
constrained judge (`judge`) and by the query side's agent (`ltmem.tools.agent`). Nothing here imports the
reasoning layer's internals beyond the judge protocol, so either side may import it."""
