# One Stage II call's outcome, published when it is answered or fails.
std_msgs/Header header

uint8 ANSWERED=0
uint8 FAILED=1

string event_id
int32 track_id
uint8 status
# the failure, empty when answered
string error
float32 latency_s
