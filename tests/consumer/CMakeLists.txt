# The downstream-consumer test: installs geoloc into a temporary prefix, then builds and runs a tiny project
# that uses it through find_package(geoloc) (label `integration`).
add_test(NAME integration.find_package_consumer
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/run.sh ${PROJECT_BINARY_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/project)
set_tests_properties(integration.find_package_consumer PROPERTIES LABELS "integration" TIMEOUT 600)
