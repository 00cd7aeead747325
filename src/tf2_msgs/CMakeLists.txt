# tf2_msgs/msg/TFMessage from the Jazzy definition (the PyPI ROS wheels ship no tf2_msgs).
# Built into the venv by `make venv` (cmake, the venv's ament_cmake and rosidl wheels) and,
# like every package of src/, by `colcon build`.
cmake_minimum_required(VERSION 3.8)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

# The wheels' exported *__rosidl_generator_py targets carry the include directories of the
# machine that built them (/opt/python/cp311-cp311/...), which do not exist here and fail the
# generate step.  This package's own Python extension finds Python and numpy itself.
foreach(dep geometry_msgs std_msgs builtin_interfaces)
  if(TARGET ${dep}::${dep}__rosidl_generator_py)
    set_property(TARGET ${dep}::${dep}__rosidl_generator_py PROPERTY INTERFACE_INCLUDE_DIRECTORIES "")
  endif()
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
