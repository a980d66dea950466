"""Language goals: MiniLM features, the goal head aligned to structured goals, and DMLoco-lang."""
