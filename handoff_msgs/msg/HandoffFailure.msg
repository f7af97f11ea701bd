# Why an executed handoff failed (handoff_core.execution.codes.HandoffFailure; a test
# keeps the two equal). The thesis' four reasons (§5.3.3) and ours.
uint8 NONE=0
uint8 HANDER_GRASP_FAILED=1          # object not lifted, or not held during the carry
uint8 RECEIVER_GRASP_FAILED=2        # not held by the receiver once the hander lets go
uint8 RECEIVER_APPROACH_COLLISION=3  # the receiver's approach or closing touched the hander
uint8 HANDER_RETREAT_COLLISION=4     # the hander's release or retreat touched the receiver
uint8 NO_HANDER_MOTION=5             # no IK solution or path for any hander candidate
uint8 NO_RECEIVER_MOTION=6           # the same for the receiver
uint8 OBJECT_DROPPED=7               # the object touched the table/floor between lift and place
uint8 PLACE_FAILED=8                 # the object did not end at the final pose
uint8 code
