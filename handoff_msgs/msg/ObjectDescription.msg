# An object to grasp and its pose.
# Exactly one source is used, chosen by `source`.
uint8 SOURCE_KNOWN_ID=0     # one of the planner's known objects (e.g. "cube"), field `id`
uint8 SOURCE_MESH_FILE=1    # an STL/OBJ/PLY file readable by the planner, field `mesh_path`
uint8 SOURCE_INLINE_MESH=2  # the triangles in field `mesh`

uint8 source
string id                   # known id, or a name for a mesh object
string mesh_path
float64 mesh_scale          # metres per mesh unit (0 means 1.0)
shape_msgs/Mesh mesh

# Pose of the object frame O in the frame F named by pose.header.frame_id (X_FO).
# Frame ids, the same for every pose of the graph (handoff_core.scene):
#   "world"                      the scene's world frame W
#   "<arm>" or "<arm>_base"      the base frame B of that scene arm ("hander", "hander_base")
#   ""                           the hander arm's base frame (X_BO)
# Any other frame id is refused with the list of accepted ones.
geometry_msgs/PoseStamped pose
