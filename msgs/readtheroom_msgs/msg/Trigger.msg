# A Stage I trigger (readtheroom.records.PreambleEvent): the moment a person becomes
# worth a VLM call. header.stamp is the trigger time on the camera's clock.
std_msgs/Header header

string KIND_GAZE='gaze'
string KIND_PROXEMIC='proxemic'

string event_id
int32 track_id
string kind
# the 2 s window that fired, on the camera's clock
builtin_interfaces/Time window_start
builtin_interfaces/Time window_end
# detector probability (1.0 for a proxemic entry)
float32 score
# median distance over the window; NaN when depth is missing
float32 distance_m
