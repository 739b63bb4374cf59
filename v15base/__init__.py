"""Ground of the tree: errors, TOML fields, text and JSON files, child processes, logging."""
