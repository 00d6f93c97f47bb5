"""Transfer-function presets as JSON (shared with the web client)."""
