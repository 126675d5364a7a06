"""Closed-loop simulation of the milling task (Section 4)."""
