# Stereolabs zed-ros2-interfaces layout (readtheroom.recordings.typestore).
float32[2] kp
