# What the physics did since the monitor's phase began (handoff_core.execution.monitor).
string phase
string holder                       # arm holding the object ("" nobody)
bool airborne                       # table/floor contacts count as support contacts
uint32 steps
uint32 robot_contact_steps
uint32 robot_contact_points
string[] robot_contact_links
float64 first_robot_contact_time    # [s] sim time; NaN: none
uint32 support_contact_steps
string[] support_contacts           # "table", "floor"
float64 first_support_contact_time  # [s]; NaN: none
float64 min_robot_distance          # [m]; inf: beyond the horizon
float64 max_object_displacement     # [m]
float64 max_object_rotation         # [rad]
