# Every bubble of the registry (topic /bubbles): on change and at 1 Hz.
std_msgs/Header header
perpetua_msgs/Bubble[] bubbles
