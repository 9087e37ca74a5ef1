"""Prompts shipped with LT-Mem (agent system prompt, judge prompt), read as package data."""
