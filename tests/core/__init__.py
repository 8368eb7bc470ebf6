"""Tests of companiond.core."""
