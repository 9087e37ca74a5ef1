"""The pure reasoning core: identity, change detection, volatility, update policy and queries.

Nothing in here touches files, the network, open3d or chromadb; storage and retrieval are passed in.
"""
