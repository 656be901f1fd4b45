"""The realised loop: Oustaloup channel filters, the modal-coordinate plant, the
closed-loop index ``J`` and its LQR bound, realised-loop responses, python-control interop.

Used by every design method to score a design (docs/architecture.md).
"""
