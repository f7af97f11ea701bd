# One executed phase of a handoff (handoff_core.execution.records.PhaseRecord). SI units.
string phase                        # hander_grasp, carry, receiver_grasp, release_retreat, place
bool success
string message
float64 wall_time                   # [s], planning included
float64 sim_time                    # simulated time of the phase [s]
float64 min_robot_distance          # smallest distance between the two arms [m]; inf: beyond the horizon
float64 object_displacement         # largest slip of the object in the holding palm [m]
float64 object_rotation             # the same as an angle [rad]
uint32 robot_contact_steps          # physics steps with an arm-arm contact
string[] robot_contacts             # "hander/<link> vs receiver/<link>" pairs
uint32 support_contact_steps        # steps with the object on the table/floor while airborne
string[] number_names               # phase-specific figures (lift, planning_time, ...)
float64[] number_values
