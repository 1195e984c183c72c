"""The model's subcommands (`simulate`, `analyze`, `lqr`, `figures`) and their shared options."""
