<?xml version="1.0"?>
<!-- Allegro left hand (16 DoF). Written for respilot by tools/make_allegro_left.py as the mirror image of -->
<!-- allegro_right.urdf across the palm's x-z plane (thumb toward -y); the same q gives the mirror-image pose. -->
<!-- Primitive collision shapes, no meshes. Tip frames sit at the fingertip sphere centres. -->
<robot name="allegro_left">
  <link name="base_link">
    <inertial>
      <origin xyz="-0.0093 0 -0.0475" rpy="0 0 0"/>
      <mass value="0.4154"/>
      <inertia ixx="0.000754436" ixy="0" ixz="0" iyy="0.00037004" iyz="0" izz="0.000499645"/>
    </inertial>
    <collision>
      <origin xyz="-0.0093 0 -0.0475" rpy="0 0 0"/>
      <geometry><box size="0.0408 0.113 0.095"/></geometry>
    </collision>
  </link>
  <link name="link_0.0">
    <inertial>
      <origin xyz="0 0 0.0082" rpy="0 0 0"/>
      <mass value="0.00707168"/>
      <inertia ixx="6.04163e-07" ixy="0" ixz="0" iyy="3.84888e-07" iyz="0" izz="6.72051e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.0082" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.0164"/></geometry>
    </collision>
  </link>
  <joint name="joint_0.0" type="revolute">
    <parent link="base_link"/>
    <child link="link_0.0"/>
    <origin xyz="0 -0.0435 -0.001542" rpy="0.0872664687 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.47" upper="0.47" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_1.0">
    <inertial>
      <origin xyz="0 0 0.027" rpy="0 0 0"/>
      <mass value="0.0232848"/>
      <inertia ixx="7.12563e-06" ixy="0" ixz="0" iyy="6.40363e-06" iyz="0" izz="2.21285e-06"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.027" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.054"/></geometry>
    </collision>
  </link>
  <joint name="joint_1.0" type="revolute">
    <parent link="link_0.0"/>
    <child link="link_1.0"/>
    <origin xyz="0 0 0.0164" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.196" upper="1.61" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_2.0">
    <inertial>
      <origin xyz="0 0 0.0192" rpy="0 0 0"/>
      <mass value="0.0165581"/>
      <inertia ixx="3.07816e-06" ixy="0" ixz="0" iyy="2.56474e-06" iyz="0" izz="1.57358e-06"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.0192" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.0384"/></geometry>
    </collision>
  </link>
  <joint name="joint_2.0" type="revolute">
    <parent link="link_1.0"/>
    <child link="link_2.0"/>
    <origin xyz="0 0 0.054" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.174" upper="1.709" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_3.0">
    <inertial>
      <origin xyz="0 0 0.008" rpy="0 0 0"/>
      <mass value="0.0068992"/>
      <inertia ixx="5.81976e-07" ixy="0" ixz="0" iyy="3.68049e-07" iyz="0" izz="6.5566e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.008" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.016"/></geometry>
    </collision>
  </link>
  <joint name="joint_3.0" type="revolute">
    <parent link="link_2.0"/>
    <child link="link_3.0"/>
    <origin xyz="0 0 0.0384" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.227" upper="1.618" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_3.0_tip">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.00579058"/>
      <inertia ixx="3.33538e-07" ixy="0" ixz="0" iyy="3.33538e-07" iyz="0" izz="3.33538e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.012"/></geometry>
    </collision>
  </link>
  <joint name="link_3.0_tip_joint" type="fixed">
    <parent link="link_3.0"/>
    <child link="link_3.0_tip"/>
    <origin xyz="0 0 0.0267" rpy="0 0 0"/>
  </joint>
  <link name="link_4.0">
    <inertial>
      <origin xyz="0 0 0.0082" rpy="0 0 0"/>
      <mass value="0.00707168"/>
      <inertia ixx="6.04163e-07" ixy="0" ixz="0" iyy="3.84888e-07" iyz="0" izz="6.72051e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.0082" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.0164"/></geometry>
    </collision>
  </link>
  <joint name="joint_4.0" type="revolute">
    <parent link="base_link"/>
    <child link="link_4.0"/>
    <origin xyz="0 0 0.0007" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.47" upper="0.47" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_5.0">
    <inertial>
      <origin xyz="0 0 0.027" rpy="0 0 0"/>
      <mass value="0.0232848"/>
      <inertia ixx="7.12563e-06" ixy="0" ixz="0" iyy="6.40363e-06" iyz="0" izz="2.21285e-06"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.027" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.054"/></geometry>
    </collision>
  </link>
  <joint name="joint_5.0" type="revolute">
    <parent link="link_4.0"/>
    <child link="link_5.0"/>
    <origin xyz="0 0 0.0164" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.196" upper="1.61" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_6.0">
    <inertial>
      <origin xyz="0 0 0.0192" rpy="0 0 0"/>
      <mass value="0.0165581"/>
      <inertia ixx="3.07816e-06" ixy="0" ixz="0" iyy="2.56474e-06" iyz="0" izz="1.57358e-06"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.0192" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.0384"/></geometry>
    </collision>
  </link>
  <joint name="joint_6.0" type="revolute">
    <parent link="link_5.0"/>
    <child link="link_6.0"/>
    <origin xyz="0 0 0.054" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.174" upper="1.709" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_7.0">
    <inertial>
      <origin xyz="0 0 0.008" rpy="0 0 0"/>
      <mass value="0.0068992"/>
      <inertia ixx="5.81976e-07" ixy="0" ixz="0" iyy="3.68049e-07" iyz="0" izz="6.5566e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.008" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.016"/></geometry>
    </collision>
  </link>
  <joint name="joint_7.0" type="revolute">
    <parent link="link_6.0"/>
    <child link="link_7.0"/>
    <origin xyz="0 0 0.0384" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.227" upper="1.618" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_7.0_tip">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.00579058"/>
      <inertia ixx="3.33538e-07" ixy="0" ixz="0" iyy="3.33538e-07" iyz="0" izz="3.33538e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.012"/></geometry>
    </collision>
  </link>
  <joint name="link_7.0_tip_joint" type="fixed">
    <parent link="link_7.0"/>
    <child link="link_7.0_tip"/>
    <origin xyz="0 0 0.0267" rpy="0 0 0"/>
  </joint>
  <link name="link_8.0">
    <inertial>
      <origin xyz="0 0 0.0082" rpy="0 0 0"/>
      <mass value="0.00707168"/>
      <inertia ixx="6.04163e-07" ixy="0" ixz="0" iyy="3.84888e-07" iyz="0" izz="6.72051e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.0082" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.0164"/></geometry>
    </collision>
  </link>
  <joint name="joint_8.0" type="revolute">
    <parent link="base_link"/>
    <child link="link_8.0"/>
    <origin xyz="0 0.0435 -0.001542" rpy="-0.0872664687 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.47" upper="0.47" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_9.0">
    <inertial>
      <origin xyz="0 0 0.027" rpy="0 0 0"/>
      <mass value="0.0232848"/>
      <inertia ixx="7.12563e-06" ixy="0" ixz="0" iyy="6.40363e-06" iyz="0" izz="2.21285e-06"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.027" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.054"/></geometry>
    </collision>
  </link>
  <joint name="joint_9.0" type="revolute">
    <parent link="link_8.0"/>
    <child link="link_9.0"/>
    <origin xyz="0 0 0.0164" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.196" upper="1.61" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_10.0">
    <inertial>
      <origin xyz="0 0 0.0192" rpy="0 0 0"/>
      <mass value="0.0165581"/>
      <inertia ixx="3.07816e-06" ixy="0" ixz="0" iyy="2.56474e-06" iyz="0" izz="1.57358e-06"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.0192" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.0384"/></geometry>
    </collision>
  </link>
  <joint name="joint_10.0" type="revolute">
    <parent link="link_9.0"/>
    <child link="link_10.0"/>
    <origin xyz="0 0 0.054" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.174" upper="1.709" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_11.0">
    <inertial>
      <origin xyz="0 0 0.008" rpy="0 0 0"/>
      <mass value="0.0068992"/>
      <inertia ixx="5.81976e-07" ixy="0" ixz="0" iyy="3.68049e-07" iyz="0" izz="6.5566e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.008" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.016"/></geometry>
    </collision>
  </link>
  <joint name="joint_11.0" type="revolute">
    <parent link="link_10.0"/>
    <child link="link_11.0"/>
    <origin xyz="0 0 0.0384" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.227" upper="1.618" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_11.0_tip">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.00579058"/>
      <inertia ixx="3.33538e-07" ixy="0" ixz="0" iyy="3.33538e-07" iyz="0" izz="3.33538e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.012"/></geometry>
    </collision>
  </link>
  <joint name="link_11.0_tip_joint" type="fixed">
    <parent link="link_11.0"/>
    <child link="link_11.0_tip"/>
    <origin xyz="0 0 0.0267" rpy="0 0 0"/>
  </joint>
  <link name="link_12.0">
    <inertial>
      <origin xyz="-0.0179 -0.009 0.0145" rpy="0 0 0"/>
      <mass value="0.0443061"/>
      <inertia ixx="1.19119e-05" ixy="0" ixz="0" iyy="1.23758e-05" iyz="0" izz="9.00019e-06"/>
    </inertial>
    <collision>
      <origin xyz="-0.0179 -0.009 0.0145" rpy="0 0 0"/>
      <geometry><box size="0.0358 0.034 0.0455"/></geometry>
    </collision>
  </link>
  <joint name="joint_12.0" type="revolute">
    <parent link="base_link"/>
    <child link="link_12.0"/>
    <origin xyz="-0.0182 -0.019333 -0.045987" rpy="-3.14159265 -1.48352417 -1.57079186"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.263" upper="1.396" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_13.0">
    <inertial>
      <origin xyz="0 0 0.00885" rpy="0 0 0"/>
      <mass value="0.00763224"/>
      <inertia ixx="6.80249e-07" ixy="0" ixz="0" iyy="4.43592e-07" iyz="0" izz="7.25324e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.00885" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.0177"/></geometry>
    </collision>
  </link>
  <joint name="joint_13.0" type="revolute">
    <parent link="link_12.0"/>
    <child link="link_13.0"/>
    <origin xyz="-0.027 -0.005 0.0399" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.105" upper="1.163" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_14.0">
    <inertial>
      <origin xyz="0 0 0.0257" rpy="0 0 0"/>
      <mass value="0.0221637"/>
      <inertia ixx="6.2764e-06" ixy="0" ixz="0" iyy="5.58916e-06" iyz="0" izz="2.10631e-06"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.0257" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.0514"/></geometry>
    </collision>
  </link>
  <joint name="joint_14.0" type="revolute">
    <parent link="link_13.0"/>
    <child link="link_14.0"/>
    <origin xyz="0 0 0.0177" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.189" upper="1.644" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_15.0">
    <inertial>
      <origin xyz="0 0 0.0157" rpy="0 0 0"/>
      <mass value="0.0135397"/>
      <inertia ixx="1.96575e-06" ixy="0" ixz="0" iyy="1.54592e-06" iyz="0" izz="1.28673e-06"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.0157" rpy="0 0 0"/>
      <geometry><box size="0.0196 0.0275 0.0314"/></geometry>
    </collision>
  </link>
  <joint name="joint_15.0" type="revolute">
    <parent link="link_14.0"/>
    <child link="link_15.0"/>
    <origin xyz="0 0 0.0514" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.162" upper="1.719" effort="10" velocity="3.14"/>
  </joint>
  <link name="link_15.0_tip">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.00579058"/>
      <inertia ixx="3.33538e-07" ixy="0" ixz="0" iyy="3.33538e-07" iyz="0" izz="3.33538e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.012"/></geometry>
    </collision>
  </link>
  <joint name="link_15.0_tip_joint" type="fixed">
    <parent link="link_15.0"/>
    <child link="link_15.0_tip"/>
    <origin xyz="0 0 0.0423" rpy="0 0 0"/>
  </joint>
</robot>
