"""Compensator designs: the design record and its checks, the FIR problem of Eqs. 6-14."""
