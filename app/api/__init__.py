"""The REST API: app factory (`app.api.main:create_app`), dependencies and routers."""
