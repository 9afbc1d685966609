"""Zoo-layout hyperparameter YAML, one file per SB3 algorithm (package data)."""
