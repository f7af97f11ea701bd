# A contact between the two robots began or ended (published by the simulator driver on
# /handoff/contact_events; a successful handoff has none).
std_msgs/Header header              # stamp: wall clock; frame_id: world
float64 sim_time                    # [s]
bool begin                          # true: contact began; false: it ended
string phase                        # the monitor's phase at that moment
string[] pairs                      # "hander/<link> vs receiver/<link>"
