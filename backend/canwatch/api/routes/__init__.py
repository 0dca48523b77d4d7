"""One router per resource; :func:`canwatch.api.app.create_app` mounts them all."""
