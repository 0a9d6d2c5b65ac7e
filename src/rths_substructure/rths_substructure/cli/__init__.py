"""The ``rths`` tool: argument parsing and printing only; the work is in the other subpackages."""
