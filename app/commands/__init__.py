"""Sub-commands of the `tubes` CLI, one module per area; `app.cli` registers them."""
