"""``companiond review``: post-flight review of a companiond log (docs/review.md)."""
