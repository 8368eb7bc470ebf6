"""Tests of companiond.core.control."""
