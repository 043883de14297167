"""Protocol and persistence: what the routes call; they hold no HTTP knowledge."""
