"""Bag I/O on rosbags: the recorder core that writes a run and the type store that reads it."""
