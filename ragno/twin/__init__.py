"""The MuJoCo robot: model, servos, sensors, terrain, the engine sim and hil step, the settings."""
