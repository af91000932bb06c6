"""Mission storage: the uploaded mission, validated, in local NED about home."""
