"""The results as data: one frozen dataclass per kind of result file, with its provenance.

What a workflow returns, what :mod:`securetrack_cli.store` writes and reads back, what the
tables and figures show: the same objects (numpy arrays and plain values, no I/O).
"""
