"""The node graph as processes: the launcher of ``rths run`` (start, watch, stop, collect)."""
