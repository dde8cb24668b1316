"""REST API: thin FastAPI routes over ``server.services``."""
