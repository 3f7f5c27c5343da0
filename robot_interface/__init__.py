"""robot_interface package."""
