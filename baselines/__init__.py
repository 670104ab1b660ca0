"""Policy heads and training (see issue: learning from demonstrations)."""
