rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 8000000000
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 1490
  topics_with_message_count:
    - topic_metadata:
        name: /clock
        type: rosgraph_msgs/msg/Clock
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 10
            reliability: reliable
            durability: volatile
            deadline: {sec: 9223372036, nsec: 854775807}
            lifespan: {sec: 9223372036, nsec: 854775807}
            liveliness: automatic
            liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
      message_count: 401
    - topic_metadata:
        name: /markers
        type: visualization_msgs/msg/MarkerArray
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 1
            reliability: reliable
            durability: transient_local
            deadline: {sec: 9223372036, nsec: 854775807}
            lifespan: {sec: 9223372036, nsec: 854775807}
            liveliness: automatic
            liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf
      message_count: 81
    - topic_metadata:
        name: /bubbles
        type: perpetua_msgs/msg/Bubbles
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 1
            reliability: reliable
            durability: transient_local
            deadline: {sec: 9223372036, nsec: 854775807}
            lifespan: {sec: 9223372036, nsec: 854775807}
            liveliness: automatic
            liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_400fe349b10ab9394ccb74aa107711e8578f04cda11da75fa84e78614239393b
      message_count: 12
    - topic_metadata:
        name: /uav_0/pose
        type: geometry_msgs/msg/PoseStamped
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 10
            reliability: reliable
            durability: volatile
            deadline: {sec: 9223372036, nsec: 854775807}
            lifespan: {sec: 9223372036, nsec: 854775807}
            liveliness: automatic
            liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
      message_count: 401
    - topic_metadata:
        name: /uav_0/setpoint
        type: geometry_msgs/msg/PointStamped
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 1
            reliability: reliable
            durability: transient_local
            deadline: {sec: 9223372036, nsec: 854775807}
            lifespan: {sec: 9223372036, nsec: 854775807}
            liveliness: automatic
            liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897
      message_count: 4
    - topic_metadata:
        name: /uav_0
        type: perpetua_msgs/msg/UavState
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 1
            reliability: reliable
            durability: transient_local
            deadline: {sec: 9223372036, nsec: 854775807}
            lifespan: {sec: 9223372036, nsec: 854775807}
            liveliness: automatic
            liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_835db75a57d84e59c4e11622a14ff3dc0313841729ccb0b56aede2188694c69e
      message_count: 88
    - topic_metadata:
        name: /uav0_reward_collected
        type: perpetua_msgs/msg/RewardCollected
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 1000
            reliability: reliable
            durability: transient_local
            deadline: {sec: 9223372036, nsec: 854775807}
            lifespan: {sec: 9223372036, nsec: 854775807}
            liveliness: automatic
            liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_57fbd987a13d211117377ce4c8085d84ed40077a81c4c3efdebd47581346d7d2
      message_count: 2
    - topic_metadata:
        name: /uav_0/telemetry
        type: perpetua_msgs/msg/LearningTelemetry
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 1000
            reliability: reliable
            durability: transient_local
            deadline: {sec: 9223372036, nsec: 854775807}
            lifespan: {sec: 9223372036, nsec: 854775807}
            liveliness: automatic
            liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_38ae6f882a3149141939e33bb396704dd6b188dfa25e8dd09b2d4dc0a50578a9
      message_count: 4
    - topic_metadata:
        name: /uav_1/pose
        type: geometry_msgs/msg/PoseStamped
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 10
            reliability: reliable
            durability: volatile
            deadline: {sec: 9223372036, nsec: 854775807}
            lifespan: {sec: 9223372036, nsec: 854775807}
            liveliness: automatic
            liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
      message_count: 401
    - topic_metadata:
        name: /uav_1/setpoint
        type: geometry_msgs/msg/PointStamped
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 1
            reliability: reliable
            durability: transient_local
            deadline: {sec: 9223372036, nsec: 854775807}
            lifespan: {sec: 9223372036, nsec: 854775807}
            liveliness: automatic
            liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897
      message_count: 4
    - topic_metadata:
        name: /uav_1
        type: perpetua_msgs/msg/UavState
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 1
            reliability: reliable
            durability: transient_local
            deadline: {sec: 9223372036, nsec: 854775807}
            lifespan: {sec: 9223372036, nsec: 854775807}
            liveliness: automatic
            liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_835db75a57d84e59c4e11622a14ff3dc0313841729ccb0b56aede2188694c69e
      message_count: 87
    - topic_metadata:
        name: /uav1_reward_collected
        type: perpetua_msgs/msg/RewardCollected
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 1000
            reliability: reliable
            durability: transient_local
            deadline: {sec: 9223372036, nsec: 854775807}
            lifespan: {sec: 9223372036, nsec: 854775807}
            liveliness: automatic
            liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_57fbd987a13d211117377ce4c8085d84ed40077a81c4c3efdebd47581346d7d2
      message_count: 1
    - topic_metadata:
        name: /uav_1/telemetry
        type: perpetua_msgs/msg/LearningTelemetry
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 1000
            reliability: reliable
            durability: transient_local
            deadline: {sec: 9223372036, nsec: 854775807}
            lifespan: {sec: 9223372036, nsec: 854775807}
            liveliness: automatic
            liveliness_lease_duration: {sec: 9223372036, nsec: 854775807}
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_38ae6f882a3149141939e33bb396704dd6b188dfa25e8dd09b2d4dc0a50578a9
      message_count: 4
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - q_htn_00_0.mcap
  files:
    - path: q_htn_00_0.mcap
      starting_time:
        nanoseconds_since_epoch: 0
      duration:
        nanoseconds: 8000000000
      message_count: 1490
  custom_data: ~
  ros_distro: jazzy
