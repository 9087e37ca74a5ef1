"""The MCP server: wires ltmem.tools into the official MCP SDK (stdio and streamable HTTP)."""
