"""Data files of the shipped ``frame`` problem (written by ``scripts/make_frame.py``)."""
