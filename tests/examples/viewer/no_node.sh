# Stands in for node when CMake found none (tests/examples/viewer.cmake).
if [ "${SB_REQUIRE_BROWSER:-}" = "1" ]; then
    echo "viewer tests: node is not installed (run .ci/install, then .ci/build)" >&2
    exit 1
fi
echo "viewer tests skipped: node is not installed (run .ci/install, then .ci/build)"
exit 77
