#pragma once

#include <sys/types.h>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

// Helpers shared by tests: scratch directories and running the project's executables.
namespace sb::test {

// A fresh directory under the system temp dir, removed when the object goes away (unless the
// environment sets SB_KEEP_TEST_DIRS=1, for looking at what a failing test wrote).
class TempDir {
public:
    explicit TempDir(const std::string& prefix = "sbtest");
    ~TempDir();
    TempDir(const TempDir&) = delete;
    TempDir& operator=(const TempDir&) = delete;
    const std::filesystem::path& path() const { return path_; }
    std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

private:
    std::filesystem::path path_;
};

// Path of an executable built by this project: "site_trainer", "coordinator", "synth_motion"
// (example programs are found in their folder, build/examples/<dir>/<name>).
std::filesystem::path executable(const std::string& name);
// Directory of checked-in test data (tests/data).
std::filesystem::path data_dir();

// The BVH memory bomb of issue 26 (1.4 MB at the defaults): a ROOT with one channel above
// `joints` - 1 joints with CHANNELS 0, 'Frames: <frames>' (`declared`, when >= 0, replaces the
// count it declares), 'Frame Time: 0.0005', then `frames` lines of "0". Parsed without bounds it
// needs 32 bytes per joint and frame line (80 GB at the defaults).
std::string bvh_memory_bomb(int joints = 4096, int64_t frames = 600000, int64_t declared = -1);

struct ProcessResult {
    int exit_code = -1;  // exit status, or 128 + signal number
    std::string out;     // stdout
    std::string err;     // stderr
};
// Starts `argv` (argv[0] a path) with stdout and stderr written to the two files; returns its pid.
// `own_group`: the child leads a new process group (signal it as a terminal job with kill(-pid))
// and has SIGINT's default action, as a foreground job in a terminal would.
pid_t spawn_process(const std::vector<std::string>& argv, const std::filesystem::path& out_path,
                    const std::filesystem::path& err_path, bool own_group = false);
// Runs `argv` (argv[0] a path) to completion, capturing stdout and stderr.
ProcessResult run_process(const std::vector<std::string>& argv);

}  // namespace sb::test
