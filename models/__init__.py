"""Robot and cell models shipped with drake_collab (ROS package `drake_collab_models`)."""
