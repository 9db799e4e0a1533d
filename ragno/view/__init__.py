"""The live Rerun view: what it draws and the geometry behind it."""
