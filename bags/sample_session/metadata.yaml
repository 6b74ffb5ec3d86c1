rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    recorder: lirl_ros.nodes.recorder
    topics: /objectworld/world /objectworld/true_reward /demonstrations 
      /lirl/reward /lirl/status
  duration:
    nanoseconds: 10519646353
  files:
  - duration:
      nanoseconds: 10519646353
    message_count: 113
    path: sample_session.mcap
    starting_time:
      nanoseconds_since_epoch: 1797089591916062623
  message_count: 113
  relative_file_paths:
  - sample_session.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1797089591916062623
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
        RIHS01_ea107cb52fb3fb4451f15912750c48696db4b069a3e964fef01bd4974d6f12bb
  - message_count: 21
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
        RIHS01_1283b94c243126203916ba485e1deee3d44d868c0f9240dc4c445b353f4959ee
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
        RIHS01_585c202bd53b037eb331d853e585136d240930fdd909424fe128085ace518b12
  - message_count: 10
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
        RIHS01_ea107cb52fb3fb4451f15912750c48696db4b069a3e964fef01bd4974d6f12bb
  version: 9
