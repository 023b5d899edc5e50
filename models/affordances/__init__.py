"""The hand-checked transition clauses and the learned affordance programs (DC dialect)."""
