"""An experiment file checked before anything runs, and its in-process (no DDS) lock-step run."""
