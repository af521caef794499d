"""Config: the schema (pydantic models) and the YAML loader with located errors."""
