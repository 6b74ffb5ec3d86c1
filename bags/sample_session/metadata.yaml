rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    recorder: lirl_ros.nodes.recorder
    topics: /objectworld/world /objectworld/true_reward /demonstrations 
      /lirl/reward /lirl/status /lirl/reward_map /demonstrations/path 
      /objectworld/markers
  duration:
    nanoseconds: 10095231786
  files:
  - duration:
      nanoseconds: 10095231786
    message_count: 213
    path: sample_session.mcap
    starting_time:
      nanoseconds_since_epoch: 1798129971331247139
  message_count: 213
  relative_file_paths:
  - sample_session.mcap
  ros_distro: kilted
  starting_time:
    nanoseconds_since_epoch: 1798129971331247139
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 1
    topic_metadata:
      name: /objectworld/world
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: lirl_interfaces/msg/ObjectWorld
      type_description_hash: 
        RIHS01_ba8764c86caf95647de3e58006fbd84303ef69e5c0b54cfca9efaf56642e6de0
  - message_count: 1
    topic_metadata:
      name: /objectworld/true_reward
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: lirl_interfaces/msg/RewardGrid
      type_description_hash: 
        RIHS01_dacababcf0c542fc735c4df73a5363c1078717781f3db2fe1c16f8cc12711335
  - message_count: 24
    topic_metadata:
      name: /lirl/status
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: lirl_interfaces/msg/LearnerStatus
      type_description_hash: 
        RIHS01_c35eec11768af7b14bb19abe9fdc5da659647a6628af6c51a92e7dbba6a1adfc
  - message_count: 1
    topic_metadata:
      name: /objectworld/markers
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: visualization_msgs/msg/MarkerArray
      type_description_hash: 
        RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf
  - message_count: 80
    topic_metadata:
      name: /demonstrations
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1000
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1000
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: lirl_interfaces/msg/Demonstration
      type_description_hash: 
        RIHS01_4b39e9450d6ceae3d756b60004c90e7be8c59314509c1eb5944d71cb65cb7d87
  - message_count: 80
    topic_metadata:
      name: /demonstrations/path
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: nav_msgs/msg/Path
      type_description_hash: 
        RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b
  - message_count: 13
    topic_metadata:
      name: /lirl/reward
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: lirl_interfaces/msg/RewardGrid
      type_description_hash: 
        RIHS01_dacababcf0c542fc735c4df73a5363c1078717781f3db2fe1c16f8cc12711335
  - message_count: 13
    topic_metadata:
      name: /lirl/reward_map
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: nav_msgs/msg/OccupancyGrid
      type_description_hash: 
        RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7
  version: 9
