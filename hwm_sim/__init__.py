"""hwm_sim: suspension physics of the LG WD-8990TDS washing machine (no ROS import here)."""
