"""Figures (PNG).  Figure code only consumes result dataclasses; it computes no physics."""
