<?xml version="1.0"?>
<robot name="toy_arm">
<material name="arm_gray">
<color rgba="0.62 0.64 0.68 1"/>
</material>
<material name="gripper_magenta">
<color rgba="0.85 0.15 0.75 1"/>
</material>
<link name="world">
</link>
<link name="base_link">
<visual>
<origin xyz="0 0 0.03" rpy="0 0 0"/>
<geometry>
<cylinder radius="0.0500" length="0.0600"/>
</geometry>
<material name="arm_gray"/>
</visual>
</link>
<link name="turret">
<visual>
<origin xyz="0 0 0.05" rpy="0 0 0"/>
<geometry>
<cylinder radius="0.0350" length="0.1000"/>
</geometry>
<material name="arm_gray"/>
</visual>
</link>
<link name="upper_arm">
<visual>
<origin xyz="0.15 0 0" rpy="0 0 0"/>
<geometry>
<box size="0.3 0.044 0.044"/>
</geometry>
<material name="arm_gray"/>
</visual>
</link>
<link name="forearm">
<visual>
<origin xyz="0.05 0 0" rpy="0 0 0"/>
<geometry>
<box size="0.1 0.0396 0.0396"/>
</geometry>
<material name="arm_gray"/>
</visual>
</link>
<link name="wrist_link">
<visual>
<origin xyz="0.09 0 0" rpy="0 0 0"/>
<geometry>
<box size="0.18 0.0352 0.0352"/>
</geometry>
<material name="arm_gray"/>
</visual>
</link>
<link name="wrist_pitch_link">
<visual>
<origin xyz="0.025 0 0" rpy="0 1.5708 0"/>
<geometry>
<cylinder radius="0.0198" length="0.0500"/>
</geometry>
<material name="arm_gray"/>
</visual>
</link>
<link name="hand">
<visual>
<origin xyz="0.01 0 0" rpy="0 0 0"/>
<geometry>
<box size="0.02 0.114 0.035"/>
</geometry>
<material name="gripper_magenta"/>
</visual>
</link>
<link name="left_finger_link">
<visual>
<origin xyz="0.025 0.006 0" rpy="0 0 0"/>
<geometry>
<box size="0.05 0.012 0.02"/>
</geometry>
<material name="gripper_magenta"/>
</visual>
</link>
<link name="right_finger_link">
<visual>
<origin xyz="0.025 -0.006 0" rpy="0 0 0"/>
<geometry>
<box size="0.05 0.012 0.02"/>
</geometry>
<material name="gripper_magenta"/>
</visual>
</link>
<link name="ee_link">
</link>
<joint name="world_to_base" type="fixed">
<parent link="world"/>
<child link="base_link"/>
<origin xyz="0 0.34 0" rpy="0 0 -1.5708"/>
</joint>
<joint name="base_yaw" type="revolute">
<parent link="base_link"/>
<child link="turret"/>
<origin xyz="0 0 0.06" rpy="0 0 0"/>
<axis xyz="0 0 1"/>
<limit lower="-2.8000" upper="2.8000" effort="10" velocity="3"/>
</joint>
<joint name="shoulder_pitch" type="revolute">
<parent link="turret"/>
<child link="upper_arm"/>
<origin xyz="0 0 0.1" rpy="0 0 0"/>
<axis xyz="0 1 0"/>
<limit lower="-1.7000" upper="1.7000" effort="10" velocity="3"/>
</joint>
<joint name="elbow_pitch" type="revolute">
<parent link="upper_arm"/>
<child link="forearm"/>
<origin xyz="0.3 0 0" rpy="0 0 0"/>
<axis xyz="0 1 0"/>
<limit lower="-2.7000" upper="2.7000" effort="10" velocity="3"/>
</joint>
<joint name="forearm_roll" type="revolute">
<parent link="forearm"/>
<child link="wrist_link"/>
<origin xyz="0.1 0 0" rpy="0 0 0"/>
<axis xyz="1 0 0"/>
<limit lower="-3.1000" upper="3.1000" effort="10" velocity="3"/>
</joint>
<joint name="wrist_pitch" type="revolute">
<parent link="wrist_link"/>
<child link="wrist_pitch_link"/>
<origin xyz="0.18 0 0" rpy="0 0 0"/>
<axis xyz="0 1 0"/>
<limit lower="-2.4000" upper="2.4000" effort="10" velocity="3"/>
</joint>
<joint name="wrist_roll" type="revolute">
<parent link="wrist_pitch_link"/>
<child link="hand"/>
<origin xyz="0.05 0 0" rpy="0 0 0"/>
<axis xyz="1 0 0"/>
<limit lower="-3.1000" upper="3.1000" effort="10" velocity="3"/>
</joint>
<joint name="left_finger" type="prismatic">
<parent link="hand"/>
<child link="left_finger_link"/>
<origin xyz="0.02 0 0" rpy="0 0 0"/>
<axis xyz="0 1 0"/>
<limit lower="0.0000" upper="0.0400" effort="10" velocity="3"/>
</joint>
<joint name="right_finger" type="prismatic">
<parent link="hand"/>
<child link="right_finger_link"/>
<origin xyz="0.02 0 0" rpy="0 0 0"/>
<axis xyz="0 -1 0"/>
<limit lower="0.0000" upper="0.0400" effort="10" velocity="3"/>
</joint>
<joint name="hand_to_ee" type="fixed">
<parent link="hand"/>
<child link="ee_link"/>
<origin xyz="0.06 0 0" rpy="0 1.5708 0"/>
</joint>
</robot>
