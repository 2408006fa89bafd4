# tf2_msgs for the PyPI venv: only msg/TFMessage.msg, generated with the rosidl wheels
# (C, C++, Python, the Fast DDS and introspection type supports, the type description and
# its RIHS01 hash), installed into the venv prefix. Built by tools/build_tf2_msgs.sh.
cmake_minimum_required(VERSION 3.16)
project(tf2_msgs C CXX)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

# The message wheels were built in a manylinux container: their Python extension targets
# (<pkg>::<pkg>__rosidl_generator_py) name that machine's Python and numpy include folders
# (/opt/python/cp3XX-cp3XX/...), which do not exist here and make CMake refuse the targets.
# Repoint them at this venv's interpreter (found by rosidl_generator_py through FindPython3).
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
foreach(_pkg geometry_msgs std_msgs builtin_interfaces)
  set(_target "${_pkg}::${_pkg}__rosidl_generator_py")
  if(TARGET "${_target}")
    set_target_properties("${_target}" PROPERTIES INTERFACE_INCLUDE_DIRECTORIES
      "${Python3_INCLUDE_DIRS};${Python3_NumPy_INCLUDE_DIRS}")
  endif()
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
