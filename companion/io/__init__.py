"""The I/O edge: asyncio UDP endpoints that shuttle datagrams to the sans-I/O session."""
