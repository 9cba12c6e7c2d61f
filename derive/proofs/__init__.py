"""sympy proofs of the papers' closed-loop claims; each is run as a test (tests/test_proofs.py)."""
