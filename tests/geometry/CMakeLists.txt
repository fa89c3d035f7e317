hddnet_add_test(geometry_test
  absolute_pose_test.cc
  alignment_test.cc
  nerf_transforms_test.cc
  verification_test.cc
  LIBS hddnet_geometry hddnet_database)
