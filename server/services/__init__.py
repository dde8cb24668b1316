"""Business rules shared by the REST API, the web pages, the CLI and the workers."""
