"""Test support shared by the query-side tests (scripted OpenAI-compatible server, memory fixtures)."""
