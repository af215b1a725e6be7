# What the robot does about one person, and why (readtheroom.records.Decision).
# header.stamp is the decision time on the camera's clock (first frame's stamp + t_s).
std_msgs/Header header

uint8 PROBE=0
uint8 APPROACH=1
uint8 LEAVE=2

uint8 INTENT_NONE=0
uint8 INTENT_INTERACT=1
uint8 INTENT_NO_INTENT=2
uint8 INTENT_INCONCLUSIVE=3

int32 track_id
uint8 action
# the Stage II answer's intent; INTENT_NONE for the default Probe or a failed call
uint8 intent
# the answer's uncertainty (u_SC for self-consistency) in [0, 1]; NaN when none
float32 uncertainty
# why (the VLM's justification, the default, or the failure that fell back to Probe)
string justification
# the Stage I event behind it; empty for the default Probe of a new person
string event_id
# seconds from the end of the clip to the answer; NaN when no call was made
float32 latency_s
