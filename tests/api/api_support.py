"""Constants shared by the API tests and their conftest (a module of its own: `conftest` is ambiguous
when several test directories are collected together)."""

API_KEY = "api-test-key"
AUTH = {"Authorization": f"Bearer {API_KEY}"}
PG_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/test"
