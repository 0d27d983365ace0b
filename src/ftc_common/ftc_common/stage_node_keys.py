"""/diagnostics keys of StageNode's run-time parameter changes (pure: reprocess reads them)."""
PARAMS_CHANGED_KEY = "parameters_changed"      # JSON object: parameter -> new value
APPLIED_FROM_KEY = "applied_from_ns"           # stamp [ns] of the first period computed with them
