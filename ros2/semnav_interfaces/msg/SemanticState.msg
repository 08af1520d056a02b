# What the semnav navigator made of one scan (semnav_ros navigator node, issue 18).
# Stamped with the scan's header stamp; frame_id is the node's base_frame.

uint8 STATUS_IDLE=0      # no plan: waiting for a navigate_plan goal (commands are stops)
uint8 STATUS_WAITING=1   # a plan, but no odometry within odom_timeout of the scan (commands are stops)
uint8 STATUS_RUNNING=2   # executing the plan
uint8 STATUS_DONE=3      # in the plan's final behaviour and stopped
uint8 STATUS_FAILED=4    # gave up: see reason

std_msgs/Header header
string behaviour         # smoothed behaviour the navigator acts on (vocabulary name, or "unknown")
string raw_behaviour     # this scan's classification
float32 confidence       # HDBSCAN membership probability in [0, 1] (0 for a noise scan)
bool noise               # the classifier called this scan noise (behaviour from the nearest cluster)
int32 cluster            # HDBSCAN cluster id, -1 none
uint32 plan_step         # index of the active plan step (0-based)
uint32 plan_length       # steps in the plan (0: no plan)
string start             # C_s of the active step
string goal              # C_g of the active step
float32 bearing          # rad, world frame (ENU, counter-clockwise from east): the step's coarse bearing
string policy            # landmark policy in use (bridge, building, intersection, connector)
uint8 status             # one of STATUS_*
string reason            # why it failed or waits ("" otherwise)
